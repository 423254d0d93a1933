"""Measure the ways a population of robots can be stepped together, against native rollout.

    python scripts/population_designs.py [--robots 64] [--seconds 5] [--threads N] [--json F]

On the batch scenario's model (``paper-uncertain``), ``--robots`` simulations of
``--seconds`` at 1 ms, on ``--threads`` threads (default: the usable cores), robot-steps per
second of each design, as a ratio to ``mujoco.rollout`` open loop on the same model and
threads:

- ``rollout``: MuJoCo's native rollout, constant controls (the reference);
- ``prange``: a numba ``prange`` over robots, each with its own ``MjData``, calling MuJoCo's
  C ``mj_step`` between two control computations of a trivial P controller on the wheel
  speeds (the floor of a population in numba's own threads);
- ``batch-python``: ``mujoco.batch.Batch``, the same P controller computed (compiled) on
  the batch's bound arrays between two ``Batch.step`` calls from Python;
- ``batch-callback``: ``mujoco.batch.Batch`` stepping ``nstep`` at a time with the P
  controller as a compiled ``mjcb_control`` callback inside the batch's threads (state
  read and controls written through ``mj_getState``/``mj_setState``);
- ``wmr-population``: the testbed's own populations (:func:`wmr_mujoco.sim.simulate_population`):
  the paper's whole two-loop controller, sensor, reference, disturbance, row and metrics,
  each robot a compiled chunk call, groups on Python threads.

The first four carry a controller of a few flops; the last the testbed's whole loop, so its
ratio is what a sweep gets. Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from bench_population import rollout_rate  # the same reference as the bench's


def _library() -> ctypes.CDLL:
    lib_dir = os.path.dirname(mujoco.__file__)
    return ctypes.CDLL(sorted(glob.glob(os.path.join(lib_dir, "libmujoco.so*")))[0])


def model_xml() -> str:
    from wmr_mujoco import config, runner

    return runner.build(config.load("paper-uncertain")).model_xml


def _pointer() -> Any:
    """A numba intrinsic: an address (int64) as a float64 pointer, for ``numba.carray``."""
    from numba.core import types as nbtypes
    from numba.extending import intrinsic

    @intrinsic
    def pointer(typingctx: Any, addr: Any) -> Any:
        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            return builder.inttoptr(args[0], context.get_value_type(sig.return_type))

        return nbtypes.CPointer(nbtypes.float64)(nbtypes.int64), codegen

    return pointer


def prange_rate(xml: str, robots: int, nstep: int, threads: int) -> float:
    import numba
    from numba import prange

    from wmr_mujoco.sim import kernel

    models = [mujoco.MjModel.from_xml_string(xml) for _ in range(robots)]
    datas = [mujoco.MjData(m) for m in models]
    mptr = np.array([m._address for m in models], np.int64)
    dptr = np.array([d._address for d in datas], np.int64)
    ctrl_addr = np.array([d.ctrl.ctypes.data for d in datas], np.int64)
    qvel_addr = np.array([d.qvel.ctypes.data for d in datas], np.int64)
    dof_r, dof_l = (int(models[0].joint(f"wheel_{s}").dofadr[0]) for s in ("right", "left"))
    nv = models[0].nv
    step = kernel.mj_step_function()
    pointer = _pointer()

    @numba.njit(parallel=True, nogil=True)
    def run(fn: Any, mptr: Any, dptr: Any, ctrl_addr: Any, qvel_addr: Any, n: int) -> None:
        for i in prange(mptr.shape[0]):
            ctrl = numba.carray(pointer(ctrl_addr[i]), 2)
            qv = numba.carray(pointer(qvel_addr[i]), nv)
            for _ in range(n):
                ctrl[0] = 1.0 - 0.1 * qv[dof_r]
                ctrl[1] = 1.0 - 0.1 * qv[dof_l]
                fn(mptr[i], dptr[i])

    numba.set_num_threads(threads)
    run(step, mptr, dptr, ctrl_addr, qvel_addr, 2)
    t0 = time.perf_counter()
    run(step, mptr, dptr, ctrl_addr, qvel_addr, nstep)
    return robots * nstep / (time.perf_counter() - t0)


def batch_python_rate(model: Any, robots: int, nstep: int, threads: int) -> float:
    import numba
    from mujoco import batch

    b = batch.Batch(model, nsim=robots, nthread=threads)
    qvel, ctrl = b.bind("qvel"), b.bind("ctrl")
    dof_r, dof_l = (int(model.joint(f"wheel_{s}").dofadr[0]) for s in ("right", "left"))

    @numba.njit
    def control(qvel: Any, ctrl: Any) -> None:
        for i in range(qvel.shape[0]):
            ctrl[i, 0] = 1.0 - 0.1 * qvel[i, dof_r]
            ctrl[i, 1] = 1.0 - 0.1 * qvel[i, dof_l]

    b.step()
    control(qvel, ctrl)
    t0 = time.perf_counter()
    for _ in range(nstep):
        control(qvel, ctrl)
        b.step()
    return robots * nstep / (time.perf_counter() - t0)


def batch_callback_rate(model: Any, robots: int, nstep: int, threads: int) -> float:
    from mujoco import batch
    from numba import cfunc, types

    lib = _library()
    proto = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)
    get = proto(ctypes.cast(lib.mj_getState, ctypes.c_void_p).value)
    put = proto(ctypes.cast(lib.mj_setState, ctypes.c_void_p).value)
    vel, ctl = int(mujoco.mjtState.mjSTATE_QVEL), int(mujoco.mjtState.mjSTATE_CTRL)
    nv = model.nv
    dof_r, dof_l = (int(model.joint(f"wheel_{s}").dofadr[0]) for s in ("right", "left"))

    @cfunc(types.void(types.voidptr, types.voidptr), nopython=True)
    def callback(m: Any, d: Any) -> None:
        v = np.empty(nv)
        c = np.empty(2)
        get(m, d, v.ctypes.data, vel)
        c[0] = 1.0 - 0.1 * v[dof_r]
        c[1] = 1.0 - 0.1 * v[dof_l]
        put(m, d, c.ctypes.data, ctl)

    signature = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
    mujoco.set_mjcb_control(ctypes.cast(callback.address, signature))
    try:
        b = batch.Batch(model, nsim=robots, nthread=threads)
        b.step(nstep=2)
        t0 = time.perf_counter()
        b.step(nstep=nstep)
        return robots * nstep / (time.perf_counter() - t0)
    finally:
        mujoco.set_mjcb_control(None)


def population_rate(robots: int, seconds: float, threads: int) -> float:
    from wmr_mujoco import config, runner
    from wmr_mujoco.sim import Member, simulate_population

    def members(n: int) -> list[Member]:
        out = []
        for i in range(n):
            scn = config.load("paper-uncertain", [f"sim.duration={seconds}",
                                                  f"robot.m_c={20 + 20 * i / max(n - 1, 1)}",
                                                  f"robot.I_c={10 + (7 * i) % 11}"])  # fmt: skip
            p = runner.build(scn)
            out.append(Member(p.plant, p.controller, p.reference, p.disturbance, scn.sim,
                              compiled=True, keep_signals=False))  # fmt: skip
        return out

    simulate_population(members(2), threads=threads)  # load the compiled loop
    population = members(robots)
    t0 = time.perf_counter()
    results = simulate_population(population, threads=threads)
    wall = time.perf_counter() - t0
    return sum(r.steps for r in results) / wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    from wmr_mujoco.interrupts import usable_cpus

    threads = args.threads or usable_cpus()
    nstep = round(args.seconds / 0.001)
    xml = model_xml()
    model = mujoco.MjModel.from_xml_string(xml)
    rates = {
        "rollout": rollout_rate(model, args.robots, nstep, threads),
        "prange": prange_rate(xml, args.robots, nstep, threads),
        "batch-python": batch_python_rate(model, args.robots, nstep, threads),
        "batch-callback": batch_callback_rate(model, args.robots, nstep, threads),
        "wmr-population": population_rate(args.robots, args.seconds, threads),
    }
    base = rates["rollout"]
    print(f"{args.robots} robots x {args.seconds:g} s, {threads} threads, MuJoCo",
          mujoco.__version__)  # fmt: skip
    for name, rate in rates.items():
        print(f"  {name:<16} {rate:10.0f} steps/s   x{rate / base:.2f} rollout")
    if args.json is not None:
        record = {"robots": args.robots, "seconds": args.seconds, "threads": threads,
                  "steps_per_s": rates}  # fmt: skip
        args.json.write_text(json.dumps(record, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
