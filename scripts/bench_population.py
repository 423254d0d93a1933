"""The bench's measures of populations, plugins and tuning (imported by ``bench.py``).

- :func:`population_in_process`: a population of ``runs`` x ``seconds`` stepped in this
  process on ``threads`` threads (:func:`wmr_mujoco.sim.simulate_population`, members built
  first and timed apart), against native ``mujoco.rollout`` on the same model and threads;
  the memory the members hold.
- :func:`plugin_against_builtin`: the per-step cost of the documented compiled plugin
  controller (``docs/examples/compiled_plugin``) against the built-in ``asmc``, both
  compiled, in this process.
- :func:`tune_rate`: a whole ``wmr tune`` command in a fresh process: trials per minute.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PLUGIN = ROOT / "docs" / "examples" / "compiled_plugin"


NO_PHYSICS_PRELUDE = """import sys, statistics
import numba
from numba import types as nbtypes
from wmr_mujoco import config, runner
from wmr_mujoco.sim import kernel

@numba.cfunc(nbtypes.void(nbtypes.intp, nbtypes.intp))
def no_step(model, data):
    pass

class NoStep(nbtypes.WrapperAddressProtocol):
    def __wrapper_address__(self):
        return no_step.address
    def signature(self):
        return nbtypes.void(nbtypes.intp, nbtypes.intp)

# This process only: the compiled loop calls a C function that does nothing where it calls
# MuJoCo's mj_step (the same loop, from the same cache: the step is an argument).
kernel.mj_step_function = lambda: NoStep()
"""
"""The start of a program whose compiled step loop calls a C function that does nothing
where it calls MuJoCo's ``mj_step``: bench row (b1) and ``scripts/loop_callgrind.py``."""

COMMAND_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
"""The environment of the fresh processes: ``PYTHONDONTWRITEBYTECODE`` dropped, so that a
command imports the package from cached bytecode as a user's installed copy does, instead
of compiling every module's source each time."""


def _rss_mib() -> float:
    with open("/proc/self/status") as f:
        line = next(x for x in f if x.startswith("VmRSS"))
    return int(line.split()[1]) / 1024


def population_scenarios(runs: int, seconds: float) -> list[Any]:
    """A sweep of ``robot.m_c`` x ``robot.I_c`` on ``paper-uncertain``, ``runs`` points."""
    from wmr_mujoco import config

    side = max(1, round(runs**0.5))
    return [
        config.load("paper-uncertain", [f"sim.duration={seconds}",
                                        f"robot.m_c={15 + 30 * (i % side) / max(side - 1, 1)}",
                                        f"robot.I_c={5.625 + 20 * (i // side) / max(side, 1)}"])
        for i in range(runs)
    ]  # fmt: skip


def rollout_rate(model: Any, runs: int, nstep: int, threads: int) -> float:
    """Native open-loop robot-steps per second with ``mujoco.rollout`` on ``threads``."""
    from mujoco import rollout

    datas = [mujoco.MjData(model) for _ in range(threads)]
    size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state0 = np.zeros((runs, size))
    for i in range(runs):
        mujoco.mj_getState(model, datas[0], state0[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    control = np.full((runs, nstep, model.nu), 1.0)
    with rollout.Rollout(nthread=threads) as r:
        r.rollout(model, datas, state0[:2], control[:2, :10])  # warm-up
        t0 = time.perf_counter()
        r.rollout(model, datas, state0, control)
        wall = time.perf_counter() - t0
    return runs * nstep / wall


def population_in_process(runs: int, seconds: float, threads: int, reps: int) -> dict[str, Any]:
    """(p) the population of ``runs`` x ``seconds`` on ``threads`` threads against rollout."""
    from wmr_mujoco import runner
    from wmr_mujoco.sim import Member, simulate_population

    def members(scns: list[Any]) -> list[Member]:
        out = []
        for scn in scns:
            p = runner.build(scn)
            out.append(Member(p.plant, p.controller, p.reference, p.disturbance, scn.sim,
                              compiled=True, keep_signals=False))  # fmt: skip
        return out

    simulate_population(members(population_scenarios(2, 0.1)), threads=threads)  # load
    scns = population_scenarios(runs, seconds)
    rates, builds, mems = [], [], []
    for _ in range(reps):
        before = _rss_mib()
        t0 = time.perf_counter()
        population = members(scns)
        builds.append((time.perf_counter() - t0) / runs)
        mems.append((_rss_mib() - before) / runs)
        t0 = time.perf_counter()
        results = simulate_population(population, threads=threads)
        rates.append(sum(r.steps for r in results) / (time.perf_counter() - t0))
        del population, results
    model = runner.build(scns[0]).plant.model  # type: ignore[attr-defined]
    natives = [rollout_rate(model, runs, round(seconds / 0.001), threads) for _ in range(reps)]
    rate, native = statistics.median(rates), statistics.median(natives)
    return {"runs": runs, "seconds": seconds, "threads": threads,
            "steps_per_s": rate, "native_rollout_steps_per_s": native, "ratio": rate / native,
            "build_ms_per_run": statistics.median(builds) * 1e3,
            "memory_mib_per_run": statistics.median(mems),
            "samples": {"steps_per_s": rates, "native_steps_per_s": natives}}  # fmt: skip


def plugin_against_builtin(seconds: float, reps: int) -> dict[str, Any]:
    """(b2) the compiled plugin's per-step cost over ``asmc``'s, both compiled, this process."""
    from wmr_mujoco import config, runner
    from wmr_mujoco.sim import simulate

    sys.path.insert(0, str(PLUGIN))
    import wmr_pd_plugin

    scn = config.load("paper-disturbance", [f"sim.duration={seconds}"])

    def per_step(make: Any) -> float:
        parts = runner.build(scn)
        controller = make(scn.controller) if make is not None else parts.controller
        result = simulate(parts.plant, controller, parts.reference, parts.disturbance, scn.sim,
                          compiled=True, keep_signals=False)  # fmt: skip
        return result.wall_time_s / result.steps

    per_step(None), per_step(wmr_pd_plugin.make)  # load (or compile) both
    builtin = statistics.median(per_step(None) for _ in range(reps))
    plugin = statistics.median(per_step(wmr_pd_plugin.make) for _ in range(reps))
    return {"asmc_us": builtin * 1e6, "plugin_us": plugin * 1e6, "ratio": plugin / builtin}


TUNE_ARGS = ["paper-uncertain", "--param", "controller.torque.K=loguniform(0.02,0.5)",
             "--over", "robot.m_c=20,40", "--set", "sim.duration=10", "--trials", "8",
             "--no-report"]  # fmt: skip


def tune_rate(workers: int) -> dict[str, Any]:
    """(t) a whole ``wmr tune`` of :data:`TUNE_ARGS` in a fresh process: trials a minute."""
    wmr = Path(sys.executable).parent / "wmr"
    with tempfile.TemporaryDirectory() as tmp:
        argv = [str(wmr), "tune", *TUNE_ARGS, "--workers", str(workers),
                "--out", str(Path(tmp) / "t")]  # fmt: skip
        t0 = time.perf_counter()
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=3600, cwd=tmp,
                              check=False, env=COMMAND_ENV)  # fmt: skip
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"wmr tune failed ({proc.returncode}): {proc.stderr[-2000:]}")
    trials = int(TUNE_ARGS[TUNE_ARGS.index("--trials") + 1])
    return {"trials": trials, "wall_s": wall, "trials_per_minute": trials / wall * 60}
