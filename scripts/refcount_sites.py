"""Count numba's reference counting in the compiled step loop: the call sites of
``NRT_incref`` and ``NRT_decref`` in the optimised LLVM IR of the loop that steps a
``paper-disturbance`` run.

    python scripts/refcount_sites.py

numba's increments and decrements are small functions of the JIT module itself, with no
symbol that ``perf`` or ``callgrind`` could name, so this counts where they are called
instead of timing them. The loop is compiled afresh in a temporary cache (the IR of a loop
loaded from the cache cannot be inspected), which takes about half a minute. It works on
any checkout whose driver compiles through ``kernel.specialised``, so the same script
states the figure before and after a change of the loop's types.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from typing import Any


def count() -> None:
    from wmr_mujoco import config, runner
    from wmr_mujoco.sim import kernel

    seen: list[tuple[Any, tuple[Any, ...]]] = []
    original = kernel.specialised

    def spy(dispatcher: Any, *args: Any) -> Any:
        signature = tuple(dispatcher.typeof_pyval(a) for a in args)
        seen.append((dispatcher, signature))
        return original(dispatcher, *args)

    kernel.specialised = spy
    scn = config.load("paper-disturbance", ["sim.duration=0.01"])
    runner.run(scn, log=False, progress=False, compiled=True)
    dispatcher, signature = seen[0]
    ir = dispatcher.inspect_llvm(signature)
    print(f"compiled step loop {dispatcher.py_func.__name__}: {len(ir) / 1e6:.2f} MB of IR")
    for name in ("NRT_incref", "NRT_decref"):
        sites = len(re.findall(rf"call void @{name}\(", ir))
        print(f"  call sites of {name}: {sites}")


def main() -> int:
    if os.environ.get("_WMR_REFCOUNT_CHILD"):
        count()
        return 0
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "WMR_NUMBA_CACHE": cache, "_WMR_REFCOUNT_CHILD": "1"}
        return subprocess.run([sys.executable, __file__], env=env, check=False).returncode


if __name__ == "__main__":
    raise SystemExit(main())
