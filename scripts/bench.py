"""Measure the cost of every layer of the testbed against bare MuJoCo, in one process.

    python scripts/bench.py [--reps 5] [--duration 20] [--json bench.json] [--quick]

Prints a table and (with --json) a JSON file of:

  (a) a bare ``mj_step`` loop on models/scene.xml with constant controls;
  (a2) the same loop compiled with numba, calling MuJoCo's C ``mj_step`` directly (what the
      compiled step loop pays for the physics; the difference to (a) is the Python binding);
  (b) the paper-disturbance closed loop on MuJoCo, no logging (the runner's default,
      compiled step loop), and (b0) the same on the plain Python step loop; (b1) (b) with
      ``mj_step`` replaced by a C function that does nothing, in a fresh process: what the
      step loop itself costs (controller, sensor, row, checks, metrics, chunking);
  (c) the same with the full MCAP log (until the log is closed and indexed), and (c0) on
      the plain loop; (c') its steady-state cost per step, from runs of ``--duration`` and
      three times that (the writer process's start and the log's close cancel); (c60) the
      whole-run figure of (c) for a 60 s run (the paper's duration); (c1) as (c') with the
      log written in the simulating process (no writer process); (c60f) the same
      in a fresh process, as ``wmr run`` does it (there the writer process starts while the
      model and the reference are built; in one process, later runs find the reference
      built and wait for the writer);
  (d) the same on the analytic plant;
  (e) a whole ``wmr batch`` command in a fresh process (start-up, planning, runs, CSV,
      summary and heat maps included) of ``--batch-runs`` runs (a grid of ``robot.m_c`` x
      ``robot.I_c`` on ``paper-uncertain``, MuJoCo, 20 s each) on one worker per core:
      robot-steps per second of wall time, against native ``mujoco.rollout`` open-loop
      throughput on the same model (the batch's MJCF) with as many threads; and the sum
      of the runs' own step-loop times over the workers, what the command would reach if
      nothing but its step loops cost time;
  (e2) the wall time of a whole ``wmr batch`` command of 2 runs of 0.1 s (what a small
      sweep costs beyond its runs);
  (f) peak memory of a 60 s run against a 600 s run (simulated time), logging on;
  (g) the log of the 60 s run: its size (MB per simulated second) and the time of
      ``recording.load`` reading it back; and two lossless floors of its size, from its
      own rows (:func:`log_floors`).

and the ratios (b)/(a), (c)/(a), (e)/native. Every time is the median of ``--reps``
repetitions. Times are per physics step (here one control step = one physics step).
Nothing here asserts a time: this script reports; the targets of issues 11 and 12 are compared
in its last lines.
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


_NO_PHYSICS = """
import sys, statistics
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
scn = config.load("paper-disturbance", [f"sim.duration={sys.argv[1]}"])
runner.run(scn, compiled=True)
walls = []
for _ in range(int(sys.argv[2])):
    out = runner.run(scn, compiled=True)
    walls.append(out.result.wall_time_s / len(out.result))
print(statistics.median(walls))
"""


def loop_without_physics(duration: float, reps: int) -> float:
    """(b1) seconds per step of (b) with MuJoCo's ``mj_step`` replaced by a C function that
    does nothing (in a fresh process): what the step loop costs beyond the physics, the
    controller, sensor, row, divergence check, metrics and chunking. The plant never moves,
    so the controller sees a constant state; its arithmetic does not depend on it."""
    args = [sys.executable, "-c", _NO_PHYSICS, str(duration), str(reps)]
    out = subprocess.run(args, capture_output=True, text=True, check=True, timeout=600)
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
        out = subprocess.run(args, capture_output=True, text=True, check=True, timeout=600)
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
    on ``xml`` (default: models/scene.xml)."""
    from mujoco import rollout

    if xml is None:
        model = mujoco.MjModel.from_xml_path(str(SCENE))
    else:
        model = mujoco.MjModel.from_xml_string(xml)
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state0 = np.zeros((nbatch, size))
    for i in range(nbatch):
        mujoco.mj_getState(model, datas[0], state0[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    control = np.full((nbatch, nstep, model.nu), 1.0)
    rollout.rollout(model, datas, state0, control[:, :10], persistent_pool=True)  # warm-up
    t0 = time.perf_counter()
    rollout.rollout(model, datas, state0, control, persistent_pool=True)
    wall = time.perf_counter() - t0
    rollout.shutdown_persistent_pool()
    return nbatch * nstep / wall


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
                              check=False)  # fmt: skip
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
                         check=True, timeout=3600).stdout.split()  # fmt: skip
    return {"run_mib": int(out[-2]) / 1024, "writer_mib": int(out[-1]) / 1024}


def bench_batch(reps: int, runs: int, workers: int) -> dict[str, Any]:
    """(e) and (e2): whole ``wmr batch`` commands and native rollout, medians of ``reps``."""
    duration = 20.0
    vary = batch_grid(runs)
    steps = runs * round(duration / 0.001)
    xml = batch_model_xml()
    # numba's cache is warm, as for a user (5 s: a shorter run would step interpreted).
    whole_batch(["--vary", "robot.m_c=20"], 5.0, 1)
    walls = [whole_batch(vary, duration, workers) for _ in range(reps)]
    natives = [native_rollout(runs, round(duration / 0.001), workers, xml) for _ in range(reps)]
    small = [whole_batch(["--vary", "robot.m_c=20,40"], 0.1, workers)[0] for _ in range(reps)]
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
        "e_whole_batch_steps_per_s": e,
        "e_whole_batch_wall_s": wall,
        "e_runs_only_s": statistics.median(r for _, r, _ in walls),
        "e_step_loops_s": loops,
        "e_step_loops/native": steps / loops / native,
        "native_rollout_steps_per_s": native,
        "e/native": e / native,
        "e2_small_batch_wall_s": statistics.median(small),
        "samples": {"e_wall_s": [w for w, _, _ in walls],
                    "e_runs_only_s": [r for _, r, _ in walls],
                    "e_step_loops_s": [s / workers for _, _, s in walls],
                    "native_steps_per_s": natives, "e2_wall_s": small},
    }  # fmt: skip


def print_batch(r: dict[str, Any]) -> None:
    cores, runs = r["workers"], r["runs"]
    rows = [
        (f"(e) whole `wmr batch`, {runs} runs x 20 s, {cores} workers",
         f"{r['e_whole_batch_steps_per_s']:8.0f} steps/s", f"x{r['e/native']:.2f}"),
        (f"    its wall time (runs alone: {r['e_runs_only_s']:.1f} s)",
         f"{r['e_whole_batch_wall_s']:8.2f} s", ""),
        ("    its runs' own step loops, spread over the workers",
         f"{r['e_step_loops_s']:8.2f} s", f"x{r['e_step_loops/native']:.2f}"),
        (f"    native rollout, {cores} threads, same model",
         f"{r['native_rollout_steps_per_s']:8.0f} steps/s", "x1.00"),
        ("(e2) whole `wmr batch`, 2 runs x 0.1 s", f"{r['e2_small_batch_wall_s']:8.2f} s", ""),
    ]  # fmt: skip
    for label, value, ratio in rows:
        print(f"{label:<52} {value:>18}   {ratio}")


def batch_targets(r: dict[str, Any]) -> str:
    e, e2 = r["e/native"], r["e2_small_batch_wall_s"]
    # What 0.6 x native leaves for everything but the step loops; a whole batch of two
    # 0.1 s runs (e2) is that everything (start-up, plan, store, figures) nearly alone.
    budget = r["steps"] / (0.6 * r["native_rollout_steps_per_s"]) - r["e_step_loops_s"]
    return (
        f"  whole batch >= 0.6 x native rollout: (e) {e:.2f} {'met' if e >= 0.6 else 'NOT met'} "
        f"(its runs' step loops alone {r['e_step_loops/native']:.2f}: 0.6 x leaves "
        f"{budget:.2f} s for the rest of the command, where (e2) takes {e2:.2f} s); "
        f"small batch < 1.5 s: (e2) {e2:.2f} s {'met' if e2 < 1.5 else 'NOT met'}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--duration", type=float, default=20.0, help="simulated s of (b)-(d)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="fewer reps and shorter runs")
    ap.add_argument("--no-memory", action="store_true", help="skip (f)")
    ap.add_argument("--batch-runs", type=int, default=32, help="runs of (e), a multiple of 4")
    ap.add_argument("--batch-only", action="store_true", help="only (e) and (e2)")
    args = ap.parse_args()
    reps, duration = (3, 5.0) if args.quick else (args.reps, args.duration)
    if args.quick:
        args.batch_runs = min(args.batch_runs, 8)
    cores = os.cpu_count() or 1
    n = round(duration * 1000)
    if args.batch_only:
        batch = bench_batch(max(1, reps // 2), args.batch_runs, cores)
        print(f"machine: {cores} cores; load average {os.getloadavg()[0]:.2f}")
        print_batch(batch)
        print(batch_targets(batch))
        if args.json:
            args.json.write_text(json.dumps({"batch": batch}, indent=2) + "\n")
        return

    res: dict[str, Any] = {"machine": {
        "cpu": platform.processor() or platform.machine(), "cores": cores,
        "python": platform.python_version(), "mujoco": mujoco.__version__,
        "numpy": np.__version__, "load_average": os.getloadavg()}}  # fmt: skip
    a, a_all = median_of(reps, lambda: bare_mj_step(n))
    a2, a2_all = median_of(reps, lambda: bare_mj_step_compiled(n))
    b, b_all = median_of(reps, lambda: closed_loop(duration, plant="mujoco", log=False))
    b1 = loop_without_physics(duration, reps)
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
    batch = bench_batch(max(1, reps // 2), args.batch_runs, cores)
    res["per_step_us"] = {
        "a_bare_mj_step": a * 1e6,
        "a2_bare_mj_step_compiled": a2 * 1e6,
        "b_closed_loop_mujoco": b * 1e6,
        "b1_closed_loop_without_physics": b1 * 1e6,
        "c_closed_loop_mujoco_logged": c * 1e6,
        "c_marginal_closed_loop_mujoco_logged": cm * 1e6,
        "c1_marginal_closed_loop_mujoco_logged_in_process": c1 * 1e6,
        "c60_closed_loop_mujoco_logged_60s_run": c60 * 1e6,
        "c60f_closed_loop_mujoco_logged_60s_run_fresh_process": c60f * 1e6,
        "b0_closed_loop_mujoco_plain_loop": b0 * 1e6,
        "c0_closed_loop_mujoco_logged_plain_loop": c0 * 1e6,
        "d_closed_loop_analytic": d * 1e6,
    }
    res["samples_us"] = {k: [v * 1e6 for v in vs] for k, vs in
                         {"a": a_all, "a2": a2_all, "b": b_all, "c": c_all,
                          "c_marginal": cm_all, "c1": c1_all, "c60": c60_all, "c60f": c60f_all,
                          "b0": b0_all, "c0": c0_all,
                          "d": d_all}.items()}  # fmt: skip
    res["batch"] = batch
    res["log_60s"] = g
    res["ratios"] = {"b/a": b / a, "c/a": c / a, "c_marginal/a": cm / a, "c60/a": c60 / a,
                     "c60f/a": c60f / a,
                     "b/a2": b / a2,
                     "c/a2": c / a2,
                     "b0/a": b0 / a, "c0/a": c0 / a, "e/native": batch["e/native"]}  # fmt: skip
    if not args.no_memory:
        short, long = peak_memory_mb(60.0), peak_memory_mb(600.0)
        from wmr_mujoco.signals import WIDTH

        kept = (600_000 - 60_000) * WIDTH * 8 / 2**20
        res["memory"] = {"run_60s": short, "run_600s": long,
                         "kept_arrays_growth_mib": kept}  # fmt: skip

    print(f"machine: {cores} cores, {res['machine']['cpu']}, Python {platform.python_version()}, "
          f"MuJoCo {mujoco.__version__}; load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    print(f"median of {reps} repetitions, {duration:g} s simulated at 1 ms\n")
    rows = [
        ("(a) bare mj_step loop", f"{a * 1e6:8.2f} us/step", "1.00"),
        ("(a2) bare mj_step loop, compiled", f"{a2 * 1e6:8.2f} us/step", f"{a2 / a:.2f}"),
        ("(b) closed loop, MuJoCo", f"{b * 1e6:8.2f} us/step", f"{b / a:.2f}"),
        ("(b1) the same, mj_step a no-op", f"{b1 * 1e6:8.2f} us/step", f"{b1 / a:.2f}"),
        ("(c) closed loop, MuJoCo, full MCAP log", f"{c * 1e6:8.2f} us/step", f"{c / a:.2f}"),
        ("(c') the same, steady state (marginal)", f"{cm * 1e6:8.2f} us/step", f"{cm / a:.2f}"),
        ("(c1) the same, log written in process", f"{c1 * 1e6:8.2f} us/step", f"{c1 / a:.2f}"),
        ("(c60) the same, whole 60 s run", f"{c60 * 1e6:8.2f} us/step", f"{c60 / a:.2f}"),
        ("(c60f) whole 60 s run, fresh process", f"{c60f * 1e6:8.2f} us/step", f"{c60f / a:.2f}"),
        ("(b0) closed loop, plain Python loop", f"{b0 * 1e6:8.2f} us/step", f"{b0 / a:.2f}"),
        ("(c0) the same with the full log", f"{c0 * 1e6:8.2f} us/step", f"{c0 / a:.2f}"),
        ("(d) closed loop, analytic plant", f"{d * 1e6:8.2f} us/step", f"{d / a:.2f}"),
    ]
    for label, value, ratio in rows:
        print(f"{label:<42} {value:>18}   x{ratio}")
    print(
        f"(g) log of the 60 s run: {g['mb']:.1f} MB ({g['mb_per_sim_s']:.3f} MB per simulated "
        f"second); recording.load {g['load_s']:.2f} s (median of {reps})\n"
        f"    lossless floors of its {g['columns_varying']} varying, distinct columns (of "
        f"{g['columns']}): a message a step {g['per_step_mb']:.1f} MB, column by column "
        f"{g['columnar_mb']:.1f} MB (zstd 19; no framing, index or scene)"
    )
    print_batch(batch)
    if "memory" in res:
        m = res["memory"]
        s60, s600 = m["run_60s"], m["run_600s"]
        print(f"(f) peak RSS, 60 s run: {s60['run_mib']:.0f} MiB (writer "
              f"{s60['writer_mib']:.0f} MiB); 600 s run: {s600['run_mib']:.0f} MiB (writer "
              f"{s600['writer_mib']:.0f} MiB); kept result arrays grow by "
              f"{m['kept_arrays_growth_mib']:.0f} MiB")  # fmt: skip
    print(f"\nagainst the compiled bare loop (a2): (b) x{b / a2:.2f}, (c) x{c / a2:.2f}")
    print("targets (issue 11; first set by issue 7):")
    print(
        f"  logged closed loop <= 2.5 x bare per physics step: steady state (c')/(a) "
        f"{cm / a:.2f} {'met' if cm / a <= 2.5 else 'NOT met'}; whole 60 s run in a fresh "
        f"process (c60f)/(a) {c60f / a:.2f} {'met' if c60f / a <= 2.5 else 'NOT met'}; "
        f"whole runs in one process (c60)/(a) {c60 / a:.2f}, (c)/(a) {c / a:.2f} "
        "(each includes the log writer's start, which runner.run waits for beyond the "
        "model build: ~0.4 s here)"
    )
    print("targets (issue 12):")
    print(
        f"  logged closed loop <= 1.5 x bare: (c')/(a) {cm / a:.2f}, (c60f)/(a) {c60f / a:.2f} "
        f"(writer process), (c1)/(a) {c1 / a:.2f} (in process) "
        f"{'met' if max(cm, c60f) / a <= 1.5 else 'NOT met'} (the unlogged loop (b)/(a) "
        f"{b / a:.2f}, of which the loop's own work (b1)/(a) {b1 / a:.2f}); 60 s log <= 12 MB: "
        f"{g['mb']:.1f} MB {'met' if g['mb'] <= 12 else 'NOT met'} (lossless floors "
        f"{g['per_step_mb']:.1f} MB a message a step, {g['columnar_mb']:.1f} MB column by "
        f"column); recording.load < 1 s: {g['load_s']:.2f} s "
        f"{'met' if g['load_s'] < 1 else 'NOT met'}"
    )
    print(batch_targets(batch))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
