"""Run one closed-loop simulation: the chunked driver of the step loop, and its result.

:func:`simulate` resets the plant and the controller, then runs the step loop
(:func:`~wmr_mujoco.sim.loop.run_steps`) a chunk of :data:`CHUNK` control steps at a time.
Between chunks, Python samples the reference and ``tau_d`` of the next chunk (one scalar
call per physics step: the same numbers whatever loop runs), draws the sensor noise, hands
the rows to the recorders and the metrics, updates the progress bar and takes Ctrl-C. The
loop itself is compiled for the built-in controllers and runs as Python for a plugin;
both run the same code and give the same numbers.

A control period that is not a whole number of physics steps is an error, not a rounding.
Divergence (a non-finite value, a MuJoCo warning, a tracking error or torque beyond a
bound) stops the run with a reason instead of raising; so does a plugin controller's
failure (:class:`~wmr_mujoco.control.guard.PluginFailure`), whose line the summary keeps
as ``plugin_failure``.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.control.guard import PluginFailure
from wmr_mujoco.control.protocol import Controller
from wmr_mujoco.control.two_loop import TwoLoopController
from wmr_mujoco.disturbances import Disturbance, table, table_block
from wmr_mujoco.interrupts import held_interrupts
from wmr_mujoco.names import PlantName
from wmr_mujoco.plant.drive import Plant
from wmr_mujoco.plant.motor import make_motor
from wmr_mujoco.reference import Reference
from wmr_mujoco.signals import COLUMNS, WIDTH, Recorder, RecorderError, Signals
from wmr_mujoco.sim import kernel
from wmr_mujoco.sim.loop import Limits, Stop, run_steps
from wmr_mujoco.sim.metrics import RunMetrics
from wmr_mujoco.sim.options import SimOptions
from wmr_mujoco.sim.sensor import make_sensor

Array = NDArray[np.float64]

CHUNK = 1000
"""Control steps per call of the step loop (bounds the latency of Ctrl-C and of the log)."""


@dataclass(frozen=True)
class SimResult:
    """The outcome of one run.

    Attributes:
        signals: every signal of every control step run (:class:`Signals`; ``n`` rows, fewer
            than planned if the run diverged or was interrupted); ``None`` when the run was
            asked not to keep them.
        summary: the summary metrics (:mod:`wmr_mujoco.sim.metrics`) with ``plant``,
            ``diverged``, ``divergence_reason`` and ``interrupted``.
        steps: number of control steps run.
        diverged, divergence_reason, interrupted: how the run ended.
        wall_time_s: wall-clock time of the loop (s).
        options: the run's options.
        plant: which plant ran.
        recorder_error: what stopped a recorder, if one stopped the run (then
            ``interrupted`` is true).
    """

    signals: Signals | None
    summary: dict[str, Any]
    steps: int
    diverged: bool
    divergence_reason: str | None
    interrupted: bool
    wall_time_s: float
    options: SimOptions
    plant: PlantName
    recorder_error: RecorderError | None = None

    def __len__(self) -> int:
        return self.steps


def _reason(code: Stop, row: Array, plant: Plant, options: SimOptions) -> str:
    """The words of a stop code for the step ``row`` that caused it."""
    if code == Stop.NON_FINITE:
        return "non-finite state or torque"
    if code == Stop.POSITION:
        pose, q_r = row[COLUMNS["pose"]], row[COLUMNS["q_r"]]
        err = math.hypot(pose[0] - q_r[0], pose[1] - q_r[1])
        max_err = options.max_position_error
        return f"position error {err:.3g} m exceeds sim.max_position_error = {max_err} m"
    if code == Stop.TORQUE:
        tau = row[COLUMNS["tau"]]
        peak = max(abs(tau[0]), abs(tau[1]))
        return f"torque {peak:.3g} N m exceeds sim.max_torque = {options.max_torque} N m"
    return plant.warning_text()


def loop_mode(
    controller: Controller, compiled: bool | None, steps: int | None = None
) -> tuple[bool, str | None]:
    """Whether the step loop runs compiled for ``controller`` (and why not, if not).

    ``compiled``: ``None`` compiled where it can and where it pays, for a run of ``steps``
    control steps (:func:`~wmr_mujoco.sim.kernel.worth_loading`: a short run in a process
    that has not loaded the compiled code runs interpreted, with the same numbers);
    ``True`` compiled or ``ValueError``; ``False`` never (nothing compiled: the loop and
    the samplers as Python, for plugins and checks).
    """
    why: str | None = None
    if type(controller) is not TwoLoopController:
        why = f"controller {getattr(controller, 'name', controller)!r} is a Python plugin"
    elif compiled is None and steps is not None and not kernel.worth_loading(steps):
        why = f"a short run ({steps} steps): loading the compiled loop costs more than it saves"
    else:
        why = kernel.available()
    if compiled and why is not None:
        raise ValueError(f"the compiled step loop cannot run this: {why}")
    return (compiled is not False and why is None), why


def simulate(
    plant: Plant,
    controller: Controller,
    reference: Reference,
    disturbance: Disturbance,
    options: SimOptions,
    *,
    recorders: Sequence[Recorder] = (),
    progress: bool | None = False,
    compiled: bool | None = None,
    keep_signals: bool = True,
) -> SimResult:
    """Run one closed-loop simulation.

    Args:
        plant: a :class:`~wmr_mujoco.plant.MujocoPlant` or
            :class:`~wmr_mujoco.plant.AnalyticPlant`; it is reset first.
        controller: a :class:`~wmr_mujoco.control.Controller`; it is reset first.
        reference: the reference robot.
        disturbance: ``tau_d(t)``, applied every physics step.
        options: durations, steps, initial state, bounds, sensor.
        recorders: objects whose ``record_rows(rows)`` takes every block of rows.
        progress: show a tqdm progress bar (``None``: only on a terminal).
        compiled: see :func:`loop_mode`.
        keep_signals: keep every row in :attr:`SimResult.signals` (else only the summary).
    """
    if abs(plant.timestep - options.dt) > 1e-12:
        raise ValueError(
            f"sim.dt = {options.dt} differs from the plant's timestep {plant.timestep}"
        )
    substeps = options.substeps()
    n_steps = options.n_steps()
    control_dt, dt = options.control_dt, options.dt
    use_compiled, _ = loop_mode(controller, compiled, n_steps)
    # The reference and disturbance samplers are compiled with the loop, and for a plugin
    # where the loop would be.
    use_kernel = use_compiled or (compiled is None and kernel.worth_loading(n_steps))
    if compiled is None and not use_kernel:
        kernel.ran_interpreted(n_steps)
    rng = np.random.default_rng(options.seed)
    so = options.sensor
    sensor = make_sensor(
        options.delay_steps(),
        so.noisy,
        cpr=so.encoder_cpr,
        odometry_r=so.odometry_r,
        odometry_b=so.odometry_b,
    )
    motor = make_motor(options.motor)
    noise_std = np.array((*options.sensor.pose_noise, *options.sensor.velocity_noise))
    limits = Limits(float(options.max_position_error), float(options.max_torque))
    plant.reset(options.pose0, options.v0)
    controller.reset(control_dt)
    built_in = controller if isinstance(controller, TwoLoopController) else None
    if use_compiled:
        assert built_in is not None
        steps: Callable[..., Any] = kernel.step_loop()
        mj_step: Any = kernel.mj_step_function()
        ctrl: Any = built_in.config
        state: Any = built_in.state
    else:
        steps, mj_step, ctrl, state = run_steps, plant.python_step, controller, None
    sample_block = _reference_sampler(reference, control_dt, use_kernel)
    disturbance_block = _disturbance_sampler(disturbance, control_dt, dt, substeps, use_kernel)

    rows = np.full((n_steps, WIDTH), np.nan) if keep_signals else np.empty((CHUNK, WIDTH))
    last_row = np.full(WIDTH, np.nan)  # the row of the last step run (a stop's cause)

    def chunk(k: int, state: Any) -> tuple[Any, ...]:
        """The step loop's arguments for the chunk that starts at control step ``k``."""
        n = min(CHUNK, n_steps - k)
        ref = sample_block(k, n)
        tau_d = disturbance_block(k, n)
        noise = rng.standard_normal((n, 5)) * noise_std if sensor.noisy else _NO_NOISE[:n]
        out = rows[k : k + n] if keep_signals else rows[:n]
        return (
            mj_step,
            plant.arrays,
            sensor,
            motor,
            ctrl,
            state,
            k,
            substeps,
            control_dt,
            dt,
            ref,
            tau_d,
            noise,
            limits,
            out,
        )

    with held_interrupts() as interrupt:
        args = chunk(0, state)
        if use_compiled:  # load (or compile) the loop for these argument types, untimed
            steps = kernel.specialised(steps, *args)
        metrics = RunMetrics(control_dt)
        bar = _progress_bar(progress, n_steps, plant.name)
        code, k = Stop.OK, 0
        stopped: RecorderError | None = None
        failed: PluginFailure | None = None
        wall0 = _time.perf_counter()
        try:
            while k < n_steps and interrupt() is None:
                if k:
                    args = chunk(k, state)
                out = args[-1]
                try:
                    done, code, state = steps(*args)
                except PluginFailure as exc:  # a plugin's failure ends the run as failed:
                    failed = exc  # the rows of the steps before the one it failed at stay
                    done = min(max(exc.step - k, 0), len(out))
                block = out[:done]
                if done:
                    last_row[:] = block[-1]
                try:
                    for recorder in recorders:
                        recorder.record_rows(block)
                except RecorderError as exc:  # the rows every recorder holds end before
                    stopped = exc
                    break
                metrics.add(block)
                k += done
                if bar is not None:
                    bar.update(done)
                if code != Stop.OK or failed is not None:
                    break
        finally:
            if bar is not None:
                bar.close()
            if use_compiled and built_in is not None:
                built_in.state = state
        interrupted = stopped is not None or (
            interrupt() is not None and code == Stop.OK and failed is None and k < n_steps
        )
        if stopped is not None:
            code = Stop.OK
    wall = _time.perf_counter() - wall0
    diverged = code != Stop.OK or failed is not None
    reason = _reason(code, last_row, plant, options) if code != Stop.OK else None
    if failed is not None:
        reason = str(failed)
    summary = {
        "plant": plant.name,
        "duration_s": metrics.n * control_dt,
        "diverged": diverged,
        "divergence_reason": reason,
        "interrupted": interrupted,
        **metrics.summary(
            planned_duration=options.duration,
            complete=not (diverged or interrupted),
            wall_time_s=wall,
        ),
        **({"plugin_failure": str(failed)} if failed is not None else {}),
    }
    signals = Signals(rows[:k]) if keep_signals else None
    if interrupted:
        reason = f"the log stopped: {stopped}" if stopped is not None else "interrupted"
    return SimResult(
        signals, summary, k, diverged, reason, interrupted, wall, options, plant.name, stopped
    )


_NO_NOISE = np.zeros((CHUNK, 5))


def _progress_bar(progress: bool | None, total: int, desc: str) -> Any:
    if progress is False:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", disable=None if progress is None else False,
                desc=desc, leave=False)  # fmt: skip


def _reference_sampler(
    reference: Reference, control_dt: float, use_kernel: bool
) -> Callable[[int, int], Array]:
    """``(k0, n) -> (n, 7)`` reference samples at ``(k0 + i) control_dt``: compiled for the
    built-in paths (the same functions as ``sample_tuple``) with ``use_kernel``, else
    ``sample_tuple``."""
    if use_kernel and getattr(reference, "compilable", False):
        block = kernel.reference_sampler()

        def compiled_block(k0: int, n: int) -> Array:
            out = np.empty((n, 7))
            block(*reference.compiled_args((k0 + n) * control_dt), k0, control_dt, out)  # type: ignore[attr-defined]
            return out

        return compiled_block
    sample = getattr(reference, "sample_tuple", None) or _tuple_sampler(reference)

    def python_block(k0: int, n: int) -> Array:
        return np.array([sample((k0 + i) * control_dt) for i in range(n)], np.float64).reshape(n, 7)

    return python_block


def _tuple_sampler(reference: Reference) -> Callable[[float], Sequence[float]]:
    def sample(t: float) -> Sequence[float]:
        s = reference.sample(t)
        return (*s.q.tolist(), *s.v.tolist(), *s.v_dot.tolist())

    return sample


def _disturbance_sampler(
    disturbance: Disturbance, control_dt: float, dt: float, substeps: int, use_kernel: bool
) -> Callable[[int, int], Array]:
    """``(k0, n) -> (n substeps, 2)``: ``tau_d`` at every physics step of control steps
    ``k0 .. k0 + n - 1``, at the times the loop forms them (``t = k control_dt``, then
    ``t + i dt`` within the period). Compiled for a disturbance of closed-form terms
    (:func:`~wmr_mujoco.disturbances.table`: the same function as their ``__call__``), else
    one Python call per physics step (and without ``use_kernel``)."""
    tab = table(disturbance) if use_kernel else None
    if tab is not None:
        block = kernel.compiled(table_block)

        def compiled_block(k0: int, n: int) -> Array:
            out = np.empty((n * substeps, 2))
            block(tab, k0, control_dt, dt, substeps, out)
            return out

        return compiled_block

    def python_block(k0: int, n: int) -> Array:
        if substeps == 1:
            values = [disturbance(k * control_dt) for k in range(k0, k0 + n)]
        else:
            values = [disturbance(k * control_dt + i * dt) if i else disturbance(k * control_dt)
                      for k in range(k0, k0 + n) for i in range(substeps)]  # fmt: skip
        return np.array(values, dtype=np.float64).reshape(n * substeps, 2)

    return python_block
