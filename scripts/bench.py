"""Measure the cost of every layer of the testbed against bare MuJoCo, in one run.

    python scripts/bench.py [--reps 5] [--duration 20] [--json bench.json] [--quick]
                            [--population-runs 256] [--small-batch-runs 32] [--batch-only]

Prints a table of rows and the targets they are held to, and (with --json) writes both
(``rows``: id, label, value, unit, ratio; ``targets``: statement, value, bound, met) with
the raw measures, from which ``docs/performance.md`` is rendered. The rows:

  (a) a bare ``mj_step`` loop on models/scene.xml with constant controls;
  (a2) the same loop compiled with numba, calling MuJoCo's C ``mj_step`` directly (what the
      compiled step loop pays for the physics; the difference to (a) is the Python binding);
  (b) the paper-disturbance closed loop on MuJoCo, no logging (the runner's default,
      compiled step loop), and (b0) the same on the plain Python step loop (a Python
      plugin's path); (b1) (b) with ``mj_step`` replaced by a C function that does nothing,
      in a fresh process: the step loop's own work (controller, sensor, reference,
      disturbance, row, checks, metrics, chunking); (b2) (b) with the documented compiled
      plugin controller (``docs/examples/compiled_plugin``), its ratio to ``asmc``'s;
  (c) the same with the full MCAP log (until the log is closed and indexed), and (c0) on
      the plain loop; (c') its steady-state cost per step, from runs of ``--duration`` and
      three times that (the writer process's start and the log's close cancel); (c60) the
      whole-run figure of (c) for a 60 s run (the paper's duration); (c1) as (c') with the
      log written in the simulating process (no writer process); (c60f) the same
      in a fresh process, as ``wmr run`` does it;
  (d) the same on the analytic plant;
  (p) a population of ``--population-runs`` runs x 20 s (a grid of ``robot.m_c`` x
      ``robot.I_c`` on ``paper-uncertain``) stepped in this process on a thread per core
      (members built first and timed apart: (p_build), (p_memory)), against native
      ``mujoco.rollout`` on the same model and threads;
  (e), (e32) whole ``wmr batch`` commands of ``--population-runs`` and
      ``--small-batch-runs`` runs x 20 s in a fresh process (start-up, planning, runs, store,
      CSV, summary and heat maps included), robot-steps per second against native rollout;
      (e_loops) the runs' own step loops spread over the workers;
  (e2) the wall time of a whole ``wmr batch`` command of 2 runs of 0.1 s (what a small
      sweep costs beyond its runs);
  (t) a whole ``wmr tune`` command: trials per minute;
  (f) peak memory of a logged 60 s run and a 600 s run;
  (g) the log of the 60 s run: its size, a lossless floor of it (:func:`log_floors`), and
      the time of ``recording.load`` reading it back.

Every time is the median of ``--reps`` repetitions (whole commands of half as many). Times
are per physics step (here one control step = one physics step). Nothing here asserts a
time: this script reports. The fresh processes and whole commands run as an installed
package does, with their bytecode cached (:data:`COMMAND_ENV`: an untimed first command
writes it, where the environment would otherwise forbid it).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from bench_population import (
    COMMAND_ENV,
    NO_PHYSICS_PRELUDE,
    plugin_against_builtin,
    population_in_process,
    rollout_rate,
    tune_rate,
)

from wmr_mujoco.interrupts import usable_cpus

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "models" / "scene.xml"


def median_of(reps: int, fn: Callable[[], float]) -> tuple[float, list[float]]:
    values = [fn() for _ in range(reps)]
    return statistics.median(values), values


def bare_mj_step(n: int) -> float:
    """(a) seconds per step of a Python loop of mj_step with constant controls."""
    model = mujoco.MjModel.from_xml_path(str(SCENE))
    data = mujoco.MjData(model)
    data.ctrl[:] = 1.0
    for _ in range(100):
        mujoco.mj_step(model, data)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - t0) / n


def bare_mj_step_compiled(n: int) -> float:
    """(a2) seconds per step of the loop of (a) compiled, calling the C ``mj_step`` directly."""
    import numba

    from wmr_mujoco.sim import kernel

    model = mujoco.MjModel.from_xml_path(str(SCENE))
    data = mujoco.MjData(model)
    data.ctrl[:] = 1.0
    step = kernel.mj_step_function()

    @numba.njit
    def loop(fn: Any, m: int, d: int, n: int) -> None:
        for _ in range(n):
            fn(m, d)

    loop(step, model._address, data._address, 100)  # compile and warm up
    t0 = time.perf_counter()
    loop(step, model._address, data._address, n)
    return (time.perf_counter() - t0) / n


def closed_loop(duration: float, *, plant: str, log: bool, compiled: bool = True) -> float:
    """(b), (c), (d): seconds per step of a whole run (setup excluded, log close included)."""
    from wmr_mujoco import config, runner

    scn = config.load("paper-disturbance", [f"sim.duration={duration}"])
    loop = None if compiled else False
    with tempfile.TemporaryDirectory() as tmp:
        if not log:
            outcome = runner.run(scn, plant=plant, compiled=loop)
            return outcome.result.wall_time_s / len(outcome.result)
        t0 = time.perf_counter()
        outcome = runner.run(scn, Path(tmp) / "run", plant=plant, log=True, compiled=loop)
        total = time.perf_counter() - t0
        # The run's own setup (model compile, reference, loading the compiled loop) is in
        # ``total`` but not in the unlogged figure: remove it, measured on an unlogged run
        # of one step.
        setup = _setup_time(scn, plant, loop)
        return (total - setup) / len(outcome.result)


_NO_PHYSICS = (
    NO_PHYSICS_PRELUDE
    + """
scn = config.load("paper-disturbance", [f"sim.duration={sys.argv[1]}"])
runner.run(scn, compiled=True)
walls = []
for _ in range(int(sys.argv[2])):
    out = runner.run(scn, compiled=True)
    walls.append(out.result.wall_time_s / len(out.result))
print(statistics.median(walls))
"""
)


def loop_without_physics(duration: float, reps: int) -> float:
    """(b1) seconds per step of (b) with MuJoCo's ``mj_step`` replaced by a C function that
    does nothing (in a fresh process): what the step loop costs beyond the physics, the
    controller, sensor, row, divergence check, metrics and chunking. The plant never moves,
    so the controller sees a constant state; its arithmetic does not depend on it."""
    args = [sys.executable, "-c", _NO_PHYSICS, str(duration), str(reps)]
    out = subprocess.run(args, capture_output=True, text=True, check=True, timeout=600,
                         env=COMMAND_ENV)  # fmt: skip
    return float(out.stdout.split()[-1])


def logged_in_process(duration: float) -> float:
    """(c1) seconds per step of the logged loop in steady state (as (c')) with the log written
    in the simulating process: an in-process ``McapRecorder`` handed to the run, no writer
    process. Whether the writer process pays depends on a free core for it."""
    from wmr_mujoco import config, runner
    from wmr_mujoco.recording import McapRecorder

    def whole(d: float) -> tuple[float, int]:
        scn = config.load("paper-disturbance", [f"sim.duration={d}"])
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            parts = runner.build(scn)
            model = getattr(parts.plant, "model", None) if parts.plant.name == "mujoco" else None
            path = Path(tmp) / "run.mcap"
            with McapRecorder(path, model_xml=parts.model_xml, model=model,
                              reference_path=parts.reference.path(d)) as rec:  # fmt: skip
                out = runner.run(scn, log=False, extra_recorders=[rec])
            return time.perf_counter() - t0, len(out.result)

    t1, n1 = whole(duration)
    t2, n2 = whole(3 * duration)
    return (t2 - t1) / (n2 - n1)


def logged_marginal(duration: float, compiled: bool = True) -> float:
    """(c') seconds per step of the logged loop in steady state: runs of ``duration`` and
    three times that.

    The difference of the two whole runs (setup, writer start, log close included in
    both) over the extra steps: every fixed cost cancels.
    """
    from wmr_mujoco import config, runner

    def whole(d: float) -> tuple[float, int]:
        scn = config.load("paper-disturbance", [f"sim.duration={d}"])
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            out = runner.run(scn, Path(tmp) / "run", log=True,
                             compiled=None if compiled else False)  # fmt: skip
            return time.perf_counter() - t0, len(out.result)

    t1, n1 = whole(duration)
    t2, n2 = whole(3 * duration)
    return (t2 - t1) / (n2 - n1)


_FRESH_RUN = """
import sys, tempfile, time, pathlib
from wmr_mujoco import config, recording, runner
duration, log = float(sys.argv[1]), sys.argv[2] == "1"
with tempfile.TemporaryDirectory() as tmp:
    t0 = time.perf_counter()
    # As `wmr run`: the writer starts, then the scenario is loaded, then the run adopts it.
    writer = recording.start_writer_process() if log else None
    scn = config.load("paper-disturbance", [f"sim.duration={duration}"])
    # compiled=True: the run of one step loads the compiled loop too (by default it would
    # step interpreted), so that the difference is the 60 s run's steps and log.
    runner.run(scn, pathlib.Path(tmp) / "run" if log else None, log=log, compiled=True,
               writer=writer)
    print(time.perf_counter() - t0)
"""


def fresh_process_logged(duration: float) -> float:
    """(c60f) seconds per step of a whole logged run in a fresh process, as ``wmr run`` does
    it (the writer started before the scenario is loaded): the time from there to the end
    of the run (imports excluded) less that of an unlogged run of one step there."""

    def run(d: float, log: bool) -> float:
        args = [sys.executable, "-c", _FRESH_RUN, str(d), "1" if log else "0"]
        out = subprocess.run(args, capture_output=True, text=True, check=True, timeout=600,
                             env=COMMAND_ENV)  # fmt: skip
        return float(out.stdout.split()[-1])

    return (run(duration, True) - run(0.001, False)) / round(duration * 1000)


def log_size_and_load(duration: float, reps: int) -> dict[str, float]:
    """(g) the log of a whole logged run of ``duration``: its size (MB, and MB per simulated
    second) and the median time of ``recording.load`` over ``reps`` reads (warm cache)."""
    from wmr_mujoco import config, recording, runner

    scn = config.load("paper-disturbance", [f"sim.duration={duration}"])
    with tempfile.TemporaryDirectory() as tmp:
        runner.run(scn, Path(tmp) / "run", log=True)
        path = Path(tmp) / "run" / "run.mcap"
        mb = path.stat().st_size / 1e6

        rows: list[Any] = []  # the rows the reads gave, for the floors

        def read() -> float:
            t0 = time.perf_counter()
            log = recording.load(path)
            elapsed = time.perf_counter() - t0
            assert len(log.rows) == round(duration * 1000)
            rows[:] = [log.rows]
            return elapsed

        load_s, samples = median_of(reps, read)
    floors = log_floors(rows[0])
    return {"mb": mb, "mb_per_sim_s": mb / duration, "load_s": load_s, "load_samples_s": samples,
            **floors}  # fmt: skip


def log_floors(rows: Any) -> dict[str, float]:
    """(g) what a lossless log of these rows could weigh (MB), bit-exact:

    - ``per_step_mb``: one message a step holding only the columns that are neither
      constant nor a copy of another column (what Foxglove can plot at the control rate),
      zstd level 19 over 1 MiB of messages at a time (the MCAP chunks);
    - ``columnar_mb``: the same columns each stored alone as the XOR of consecutive values,
      byte planes apart (the best-known lossless layout for smooth float64 series, which no
      Foxglove decoder reads), zstd level 19. The message framing, index and 3D scene
      are not counted in either.
    """
    import zstandard

    zstd = zstandard.ZstdCompressor(level=19)
    bits = np.ascontiguousarray(rows).view(np.uint64)
    keep, seen = [], set()
    for j in range(bits.shape[1]):
        col = bits[:, j].tobytes()
        if col not in seen and (bits[:, j] != bits[0, j]).any():
            keep.append(j)
        seen.add(col)
    msgs = np.ascontiguousarray(bits[:, keep]).tobytes()
    step = 1 << 20
    per_step = sum(len(zstd.compress(msgs[i : i + step])) for i in range(0, len(msgs), step))
    columnar = 0
    for j in keep:
        u = bits[:, j]
        x = np.concatenate([u[:1], u[1:] ^ u[:-1]])
        columnar += len(zstd.compress(x.view(np.uint8).reshape(-1, 8).T.tobytes()))
    return {"columns_varying": len(keep), "columns": int(bits.shape[1]),
            "per_step_mb": per_step / 1e6, "columnar_mb": columnar / 1e6}  # fmt: skip


def _setup_time(scn: Any, plant: str, compiled: bool | None) -> float:
    from wmr_mujoco import runner

    t0 = time.perf_counter()
    runner.run(
        scn.with_overrides({"sim.duration": scn.sim.control_dt}), plant=plant, compiled=compiled
    )
    return time.perf_counter() - t0


def native_rollout(nbatch: int, nstep: int, nthread: int, xml: str | None = None) -> float:
    """Native open-loop robot-steps per second with mujoco.rollout on ``nthread`` threads,
    on ``xml`` (default: models/scene.xml): :func:`bench_population.rollout_rate`."""
    if xml is None:
        model = mujoco.MjModel.from_xml_path(str(SCENE))
    else:
        model = mujoco.MjModel.from_xml_string(xml)
    return rollout_rate(model, nbatch, nstep, nthread)


BATCH_SCENARIO = "paper-uncertain"


def batch_grid(runs: int) -> list[str]:
    """``--vary`` arguments of a ``robot.m_c`` x ``robot.I_c`` grid of ``runs`` points
    (a multiple of 4), the paper's case ii corners included."""
    return ["--vary", f"robot.m_c=15:45:{runs // 4}", "--vary", "robot.I_c=5.625:25.625:4"]


def whole_batch(vary: list[str], duration: float, workers: int) -> tuple[float, float, float]:
    """A whole ``wmr batch`` command in a fresh process, as a user types it: its wall time
    (s), the time its own summary line gives to the runs alone, and the sum of the runs'
    own step-loop times (``wall_time_s`` of ``results.csv``)."""
    import csv

    wmr = Path(sys.executable).parent / "wmr"
    with tempfile.TemporaryDirectory() as tmp:
        argv = [str(wmr), "batch", BATCH_SCENARIO, *vary, "--set", f"sim.duration={duration}",
                "--workers", str(workers), "--out", str(Path(tmp) / "b")]  # fmt: skip
        t0 = time.perf_counter()
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=3600, cwd=tmp,
                              check=False, env=COMMAND_ENV)  # fmt: skip
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"wmr batch failed ({proc.returncode}): {proc.stderr}")
        with open(Path(tmp) / "b" / "results.csv", newline="") as f:
            loops = sum(float(r["wall_time_s"]) for r in csv.DictReader(f))
    # "wmr batch: 32/32 runs recorded (...); ran 32 in 4.1 s; outputs in ..."
    ran = float(proc.stdout.rsplit("; ran ", 1)[1].split(" in ", 1)[1].split(" s;", 1)[0])
    return wall, ran, loops


def batch_model_xml() -> str:
    """The MJCF of the batch's scenario (what its runs step)."""
    from wmr_mujoco import config, runner

    return runner.build(config.load(BATCH_SCENARIO)).model_xml


def peak_memory_mb(duration: float) -> dict[str, float]:
    """(f) peak RSS (MiB) of a logged run in a fresh process, and of its writer process."""
    code = f"""
import resource, sys, tempfile, pathlib
from wmr_mujoco import config, runner
scn = config.load("paper-disturbance", ["sim.duration={duration}"])
with tempfile.TemporaryDirectory() as tmp:
    runner.run(scn, pathlib.Path(tmp) / "run", log=True)
# VmHWM, not ru_maxrss: ru_maxrss survives exec, so it would report the parent's peak.
hwm = next(l for l in open("/proc/self/status") if l.startswith("VmHWM")).split()[1]
print(hwm, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=3600, env=COMMAND_ENV).stdout.split()  # fmt: skip
    return {"run_mib": int(out[-2]) / 1024, "writer_mib": int(out[-1]) / 1024}


def bench_batch(reps: int, runs: int, workers: int) -> dict[str, Any]:
    """(e) whole ``wmr batch`` commands of ``runs`` x 20 s and native rollout, medians of
    ``reps``."""
    duration = 20.0
    vary = batch_grid(runs)
    steps = runs * round(duration / 0.001)
    xml = batch_model_xml()
    walls = [whole_batch(vary, duration, workers) for _ in range(reps)]
    natives = [native_rollout(runs, round(duration / 0.001), workers, xml) for _ in range(reps)]
    wall = statistics.median(w for w, _, _ in walls)
    native = statistics.median(natives)
    e = steps / wall
    # The runs' own step loops spread over the workers: what the command would reach if it
    # cost nothing else (no start-up, no model builds, no pool, no outputs).
    loops = statistics.median(s for _, _, s in walls) / workers
    return {
        "runs": runs,
        "steps": steps,
        "workers": workers,
        "whole_batch_steps_per_s": e,
        "whole_batch_wall_s": wall,
        "runs_only_s": statistics.median(r for _, r, _ in walls),
        "step_loops_s": loops,
        "step_loops/native": steps / loops / native,
        "native_rollout_steps_per_s": native,
        "whole/native": e / native,
        "samples": {"wall_s": [w for w, _, _ in walls],
                    "runs_only_s": [r for _, r, _ in walls],
                    "step_loops_s": [s / workers for _, _, s in walls],
                    "native_steps_per_s": natives},
    }  # fmt: skip


def small_batch(reps: int, workers: int) -> float:
    """(e2) the wall time (s) of a whole ``wmr batch`` of 2 runs of 0.1 s, median of ``reps``."""
    return statistics.median(
        whole_batch(["--vary", "robot.m_c=20,40"], 0.1, workers)[0] for _ in range(reps)
    )


def row(
    rid: str, label: str, value: float, unit: str, ratio: float | None = None
) -> dict[str, Any]:
    """A row of the bench: what it measures, its value and, where there is one, its ratio."""
    return {"id": rid, "label": label, "value": value, "unit": unit, "ratio": ratio}


def target(
    statement: str, value: float, bound: float, *, at_most: bool, note: str = ""
) -> dict[str, Any]:
    """A target of the bench: its statement, the measured value, the bound, met or not."""
    met = value <= bound if at_most else value >= bound
    return {"statement": statement, "value": value, "bound": bound,
            "at_most": at_most, "met": met, "note": note}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--duration", type=float, default=20.0, help="simulated s of (b)-(d)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="fewer reps and shorter runs")
    ap.add_argument("--no-memory", action="store_true", help="skip (f)")
    ap.add_argument("--population-runs", type=int, default=256, help="runs of (p) and (e)")
    ap.add_argument("--small-batch-runs", type=int, default=32, help="runs of (e32)")
    ap.add_argument("--batch-only", action="store_true", help="only (p), (e), (e32), (e2), (t)")
    args = ap.parse_args()
    reps, duration = (3, 5.0) if args.quick else (args.reps, args.duration)
    big, small = args.population_runs, args.small_batch_runs
    if args.quick:
        big, small = min(big, 32), min(small, 8)
    cores = usable_cpus()
    n = round(duration * 1000)
    machine = {"cpu": platform.processor() or platform.machine(), "cores": cores,
               "python": platform.python_version(), "mujoco": mujoco.__version__,
               "numpy": np.__version__, "load_average": os.getloadavg()}  # fmt: skip
    rows: list[dict[str, Any]] = []
    targets: list[dict[str, Any]] = []
    res: dict[str, Any] = {"machine": machine, "rows": rows, "targets": targets}
    # numba's cache is warm, as for a user (5 s: a shorter run would step interpreted).
    whole_batch(["--vary", "robot.m_c=20"], 5.0, 1)
    bench_reps = max(1, reps // 2)
    pop = population_in_process(big, 20.0, cores, bench_reps)
    e = bench_batch(bench_reps, big, cores)
    e32 = bench_batch(bench_reps, small, cores)
    e2 = small_batch(reps, cores)
    tune = tune_rate(cores)
    res["population"], res["batch"], res["batch_small"], res["tune"] = pop, e, e32, tune
    res["small_batch_wall_s"] = e2
    batch_rows = [
        row("p", f"a population of {big} runs x 20 s in process, {cores} threads",
            pop["steps_per_s"], "steps/s", pop["ratio"]),
        row("p_build", "    building each run of it (MJCF, model, reference)",
            pop["build_ms_per_run"], "ms/run"),
        row("p_memory", "    memory each run of it holds (no rows kept)",
            pop["memory_mib_per_run"], "MiB/run"),
        row("e", f"whole `wmr batch`, {big} runs x 20 s, {cores} workers",
            e["whole_batch_steps_per_s"], "steps/s", e["whole/native"]),
        row("e_loops", "    its runs' own step loops, spread over the workers",
            e["step_loops_s"], "s", e["step_loops/native"]),
        row("e32", f"whole `wmr batch`, {small} runs x 20 s, {cores} workers",
            e32["whole_batch_steps_per_s"], "steps/s", e32["whole/native"]),
        row("native", f"native rollout, {cores} threads, same model",
            e["native_rollout_steps_per_s"], "steps/s", 1.0),
        row("e2", "whole `wmr batch`, 2 runs x 0.1 s", e2, "s"),
        row("t", "whole `wmr tune`, 8 trials x 2 plants x 10 s", tune["trials_per_minute"],
            "trials/min"),
    ]  # fmt: skip
    batch_targets = [
        target(f"a population of {big} runs x 20 s in process >= 0.85 x native rollout",
               pop["ratio"], 0.85, at_most=False),
        target(f"a whole `wmr batch` of {big} runs x 20 s >= 0.75 x native rollout",
               e["whole/native"], 0.75, at_most=False),
        target(f"a whole `wmr batch` of {small} runs x 20 s >= 0.5 x native rollout",
               e32["whole/native"], 0.5, at_most=False),
        target("a whole `wmr batch` of 2 runs x 0.1 s <= 1.25 s", e2, 1.25, at_most=True),
    ]  # fmt: skip
    if args.batch_only:
        rows.extend(batch_rows)
        targets.extend(batch_targets)
        _report(res, reps, duration, args.json)
        return
    a, a_all = median_of(reps, lambda: bare_mj_step(n))
    a2, a2_all = median_of(reps, lambda: bare_mj_step_compiled(n))
    b, b_all = median_of(reps, lambda: closed_loop(duration, plant="mujoco", log=False))
    b1 = loop_without_physics(duration, reps)
    plugin = plugin_against_builtin(duration, reps)
    c, c_all = median_of(reps, lambda: closed_loop(duration, plant="mujoco", log=True))
    cm, cm_all = median_of(reps, lambda: logged_marginal(duration))
    c1, c1_all = median_of(reps, lambda: logged_in_process(duration))
    c60, c60_all = median_of(max(1, reps // 2), lambda: closed_loop(60.0, plant="mujoco", log=True))
    c60f, c60f_all = median_of(max(1, reps // 2), lambda: fresh_process_logged(60.0))
    b0, b0_all = median_of(
        reps, lambda: closed_loop(duration, plant="mujoco", log=False, compiled=False)
    )
    c0, c0_all = median_of(
        reps, lambda: closed_loop(duration, plant="mujoco", log=True, compiled=False)
    )
    d, d_all = median_of(reps, lambda: closed_loop(duration, plant="analytic", log=False))
    g = log_size_and_load(60.0, reps)
    res["plugin"], res["log_60s"] = plugin, g
    res["samples_us"] = {k: [v * 1e6 for v in vs] for k, vs in
                         {"a": a_all, "a2": a2_all, "b": b_all, "c": c_all,
                          "c_marginal": cm_all, "c1": c1_all, "c60": c60_all, "c60f": c60f_all,
                          "b0": b0_all, "c0": c0_all, "d": d_all}.items()}  # fmt: skip
    us = 1e6
    rows.extend([
        row("a", "bare mj_step loop", a * us, "us/step", 1.0),
        row("a2", "bare mj_step loop, compiled", a2 * us, "us/step", a2 / a),
        row("b", "closed loop, MuJoCo", b * us, "us/step", b / a),
        row("b1", "the same, mj_step a no-op: the loop's own work", b1 * us, "us/step", b1 / a),
        row("b2", "the documented compiled plugin controller, closed loop", plugin["plugin_us"],
            "us/step", plugin["ratio"]),
        row("c", "closed loop, MuJoCo, full MCAP log", c * us, "us/step", c / a),
        row("c'", "the same, steady state (marginal)", cm * us, "us/step", cm / a),
        row("c1", "the same, log written in process", c1 * us, "us/step", c1 / a),
        row("c60", "the same, whole 60 s run", c60 * us, "us/step", c60 / a),
        row("c60f", "whole 60 s run, fresh process", c60f * us, "us/step", c60f / a),
        row("b0", "closed loop, plain Python loop (a Python plugin's path)", b0 * us, "us/step",
            b0 / a),
        row("c0", "the same with the full log", c0 * us, "us/step", c0 / a),
        row("d", "closed loop, analytic plant", d * us, "us/step", d / a),
        row("g", "log of the 60 s run", g["mb"], "MB"),
        row("g_floor", "    lossless floor, a message a step", g["per_step_mb"], "MB"),
        row("g_load", "    recording.load of it", g["load_s"], "s"),
        *batch_rows,
    ])  # fmt: skip
    targets.extend([
        target("the loop's own work (b1) <= 1.0 us a step", b1 * us, 1.0, at_most=True),
        target("a compiled plugin controller <= 1.3 x the per-step cost of asmc",
               plugin["ratio"], 1.3, at_most=True),
        target("the logged closed loop, steady state (c') <= 1.5 x bare mj_step", cm / a, 1.5,
               at_most=True),
        target("a whole logged 60 s run in a fresh process (c60f) <= 2.5 x bare mj_step",
               c60f / a, 2.5, at_most=True),
        target("the 60 s log <= 12 MB", g["mb"], 12.0, at_most=True,
               note=f"its lossless floor, a message a step: {g['per_step_mb']:.1f} MB"),
        target("recording.load of the 60 s log < 1 s", g["load_s"], 1.0, at_most=True),
        *batch_targets,
    ])  # fmt: skip
    if not args.no_memory:
        short, long = peak_memory_mb(60.0), peak_memory_mb(600.0)
        res["memory"] = {"run_60s": short, "run_600s": long}
        rows.append(row("f", "peak RSS of a logged 60 s run", short["run_mib"], "MiB"))
        rows.append(row("f600", "peak RSS of a logged 600 s run", long["run_mib"], "MiB"))
    _report(res, reps, duration, args.json)


def _report(res: dict[str, Any], reps: int, duration: float, path: Path | None) -> None:
    m = res["machine"]
    print(f"machine: {m['cores']} cores, {m['cpu']}, Python {m['python']}, MuJoCo "
          f"{m['mujoco']}; load average {m['load_average'][0]:.2f}")  # fmt: skip
    print(f"median of {reps} repetitions, {duration:g} s simulated at 1 ms\n")
    for r in res["rows"]:
        ratio = f"x{r['ratio']:.2f}" if r["ratio"] is not None else ""
        print(f"({r['id']}) {r['label']:<62} {r['value']:12.2f} {r['unit']:<10} {ratio}")
    print("\ntargets:")
    for t in res["targets"]:
        note = f" ({t['note']})" if t["note"] else ""
        print(f"  {t['statement']}: {t['value']:.2f} {'met' if t['met'] else 'NOT met'}{note}")
    if path is not None:
        path.write_text(json.dumps(res, indent=2) + "\n")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
