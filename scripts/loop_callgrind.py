"""The step loop's own work (bench row b1: ``mj_step`` a no-op) counted by callgrind: the
instructions a control step costs, and the calls a step makes to numba's reference
counting, the two runtime functions called tens of times a step for a few instructions
each.

    python scripts/loop_callgrind.py            # this checkout (needs valgrind)
    python scripts/loop_callgrind.py --steps 4000

A ``paper-disturbance`` run is stepped under ``valgrind --tool=callgrind`` with the
instrumentation switched on only around a second, measured run (the first one loads the
compiled loop). Instruction counts do not depend on the machine's load, so this states
the refcounting share where timing it could not: numba's increments and decrements are
tiny functions without symbols, told apart here by being called tens of times a step at
a few instructions a call. A reference count on a view with no owner (what
``kernel.borrowed`` makes) returns after its null check (3 instructions); one on an owned
array takes the atomic path.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_population import NO_PHYSICS_PRELUDE

_CHILD = (
    NO_PHYSICS_PRELUDE
    + """
import os, time
scn = config.load("paper-disturbance", [f"sim.duration={float(sys.argv[1]) / 1000}"])
runner.run(scn, compiled=True, log=False, progress=False)
if sys.argv[2] == "warm":
    sys.exit(0)
flags = sys.argv[2]
open(flags + ".ready", "w").close()
while not os.path.exists(flags + ".go"):
    time.sleep(0.05)
out = runner.run(scn, compiled=True, log=False, progress=False)
open(flags + ".done", "w").write(str(len(out.result)))
"""
)


def functions(path: Path) -> tuple[collections.Counter[str], collections.Counter[str]]:
    """Exclusive instructions and calls of each function of a callgrind output file."""
    names: dict[str, str] = {}
    ir: collections.Counter[str] = collections.Counter()
    calls: collections.Counter[str] = collections.Counter()
    current, callee, cost_of_call = None, None, False

    def name(token: str) -> str:
        m = re.match(r"\((\d+)\)(?: (.*))?", token)
        if not m:
            return token
        if m.group(2):
            names[m.group(1)] = m.group(2)
        return names.get(m.group(1), m.group(1))

    for line in path.read_text().splitlines():
        if line.startswith("fn="):
            current, cost_of_call = name(line[3:]), False
        elif line.startswith("cfn="):
            callee = name(line[4:])
        elif line.startswith("calls="):
            calls[callee or "?"] += int(line[6:].split()[0])
            cost_of_call = True
        elif line[:1].isdigit() or line[:1] in "+-*":
            if cost_of_call:  # the inclusive cost of the call just named: not this function's
                cost_of_call = False
                continue
            parts = line.split()
            if len(parts) >= 2 and current is not None and parts[1].isdigit():
                ir[current] += int(parts[1])
    return ir, calls


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2000, help="control steps measured")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "WMR_NUMBA_CACHE": str(Path(tmp) / "cache")}
        child = Path(tmp) / "child.py"
        child.write_text(_CHILD)
        flags, out = str(Path(tmp) / "cg"), Path(tmp) / "callgrind.out"
        subprocess.run([sys.executable, str(child), str(args.steps), "warm"], env=env,
                       check=True, capture_output=True)  # fmt: skip
        proc = subprocess.Popen(
            ["valgrind", "--tool=callgrind", "--instr-atstart=no",
             f"--callgrind-out-file={out}", sys.executable, str(child), str(args.steps), flags],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        while not os.path.exists(flags + ".ready"):
            if proc.poll() is not None:
                raise SystemExit("the run under valgrind ended before it was measured")
            time.sleep(0.2)
        subprocess.run(["callgrind_control", "-i", "on", str(proc.pid)], check=True,
                       capture_output=True)  # fmt: skip
        Path(flags + ".go").touch()
        while not os.path.exists(flags + ".done"):
            time.sleep(0.2)
        subprocess.run(["callgrind_control", "-i", "off", str(proc.pid)], check=True,
                       capture_output=True)  # fmt: skip
        proc.wait()
        steps = int(Path(flags + ".done").read_text())
        ir, calls = functions(out)
    total = sum(ir.values())
    print(f"{steps} control steps: {total / steps:.0f} instructions a step")
    # numba's refcounting: called 10+ times a step, under 6 instructions a call.
    counting = {f: ir[f] for f in ir if calls[f] >= 10 * steps and ir[f] < 6 * calls[f]}
    n = sum(calls[f] for f in counting)
    share = sum(counting.values())
    print(f"reference counting: {n / steps:.0f} calls a step, {share / steps:.0f} instructions "
          f"a step ({share / total:.1%}), {share / max(n, 1):.1f} a call")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
