"""Run closed-loop simulations: one run, or a population of runs stepped together.

A :class:`Member` is one run: its plant and controller reset, its reference and ``tau_d``
samplers, its sensor noise, its rows, metrics and recorders. :func:`simulate_population`
steps members a chunk of :data:`CHUNK` control steps at a time with the one step loop
(:func:`~wmr_mujoco.sim.loop.run_members`, which runs :func:`~wmr_mujoco.sim.loop.run_steps`
for each member of a group in turn): members whose compiled types agree (plant, sensor,
motors, controller) form a group, one compiled call steps the whole group, and the groups
step on ``threads`` threads (the compiled loop releases the GIL). Between two chunks of a
group, this thread samples its members' references and ``tau_d`` (one scalar call per
physics step: the same numbers whatever loop runs), draws their sensor noise, hands the rows
to the recorders and the metrics, updates the progress bar and takes Ctrl-C. :func:`simulate`
is a population of one.

The loop is compiled for every controller that is a
:class:`~wmr_mujoco.control.protocol.StepController` and runs as Python for a Python plugin;
both run the same code and give the same numbers, and a run in a population gives the
numbers it gives alone, at any thread count.

A control period that is not a whole number of physics steps is an error, not a rounding.
Divergence (a non-finite value, a MuJoCo warning, a tracking error or torque beyond a
bound) stops that run with a reason instead of raising; the other members run on.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.control.protocol import Controller, StepController
from wmr_mujoco.disturbances import Disturbance, table, table_block
from wmr_mujoco.interrupts import held_interrupts
from wmr_mujoco.names import PlantName
from wmr_mujoco.plant.drive import Plant
from wmr_mujoco.plant.motor import make_motor
from wmr_mujoco.reference import Reference
from wmr_mujoco.signals import COLUMNS, WIDTH, Recorder, RecorderError, Signals
from wmr_mujoco.sim import kernel
from wmr_mujoco.sim.loop import Limits, LoopState, Setup, Stop, run_members
from wmr_mujoco.sim.metrics import RunMetrics
from wmr_mujoco.sim.options import SimOptions
from wmr_mujoco.sim.sensor import NO_COUNTS, make_sensor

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
        wall_time_s: wall-clock time of the loop (s); in a population, the run's share of
            its group's time.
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
    if not isinstance(controller, StepController):
        why = f"controller {getattr(controller, 'name', controller)!r} is a Python plugin"
    elif compiled is None and steps is not None and not kernel.worth_loading(steps):
        why = f"a short run ({steps} steps): loading the compiled loop costs more than it saves"
    else:
        why = kernel.available()
    if compiled and why is not None:
        raise ValueError(f"the compiled step loop cannot run this: {why}")
    return (compiled is not False and why is None), why


class Member:
    """One run of a population, reset and ready to step.

    Args:
        plant: a :class:`~wmr_mujoco.plant.MujocoPlant` or
            :class:`~wmr_mujoco.plant.AnalyticPlant`; it is reset here.
        controller: a :class:`~wmr_mujoco.control.Controller`; it is reset here.
        reference: the reference robot.
        disturbance: ``tau_d(t)``, applied every physics step.
        options: durations, steps, initial state, bounds, sensor.
        recorders: objects whose ``record_rows(rows)`` takes every block of rows.
        compiled: see :func:`loop_mode`.
        keep_signals: keep every row in :attr:`SimResult.signals` (else only the summary).
    """

    def __init__(
        self,
        plant: Plant,
        controller: Controller,
        reference: Reference,
        disturbance: Disturbance,
        options: SimOptions,
        *,
        recorders: Sequence[Recorder] = (),
        compiled: bool | None = None,
        keep_signals: bool = True,
    ) -> None:
        if abs(plant.timestep - options.dt) > 1e-12:
            raise ValueError(
                f"sim.dt = {options.dt} differs from the plant's timestep {plant.timestep}"
            )
        self.plant, self.controller, self.options = plant, controller, options
        self.recorders = tuple(recorders)
        self.substeps = options.substeps()
        self.n_steps = options.n_steps()
        control_dt = options.control_dt
        self.compiled, _ = loop_mode(controller, compiled, self.n_steps)
        # The reference and disturbance samplers are compiled with the loop, and for a plugin
        # where the loop would be.
        use_kernel = self.compiled or (compiled is None and kernel.worth_loading(self.n_steps))
        if compiled is None and not use_kernel:
            kernel.ran_interpreted(self.n_steps)
        self.rng = np.random.default_rng(options.seed)
        so = options.sensor
        self.sensor = make_sensor(options.delay_steps(), so.noisy, cpr=so.encoder_cpr,
                                  odometry_r=so.odometry_r, odometry_b=so.odometry_b)  # fmt: skip
        self.motor = make_motor(options.motor)
        self.noise_std = np.array((*so.pose_noise, *so.velocity_noise))
        self.limits = Limits(float(options.max_position_error), float(options.max_torque))
        plant.reset(options.pose0, options.v0)
        controller.reset(control_dt)
        adaptive: Any = None
        if self.compiled:
            assert isinstance(controller, StepController)
            self.config: Any = controller.config
            adaptive = controller.state
        else:
            self.config = controller
        self.state = LoopState(plant.memory, NO_COUNTS, (0.0, 0.0), adaptive)
        self.sample_block = _reference_sampler(reference, control_dt, use_kernel)
        self.disturbance_block = _disturbance_sampler(
            disturbance, control_dt, options.dt, self.substeps, use_kernel
        )
        self.keep_signals = keep_signals
        self.rows = (
            np.full((self.n_steps, WIDTH), np.nan) if keep_signals else np.empty((CHUNK, WIDTH))
        )
        self.last_row = np.full(WIDTH, np.nan)  # the row of the last step run (a stop's cause)
        self.metrics = RunMetrics(control_dt)
        self.k = 0
        self.code = Stop.OK
        self.stopped: RecorderError | None = None
        self.wall = 0.0

    @property
    def running(self) -> bool:
        """Whether the run has steps left and nothing stopped it."""
        return self.k < self.n_steps and self.code == Stop.OK and self.stopped is None

    def key(self) -> tuple[Any, ...]:
        """What members stepped by one call must share: the numba types of everything the
        loop specialises on (compiled), the timing of a step."""
        timing = (self.substeps, self.options.control_dt, self.options.dt)
        if not self.compiled:
            return ("interpreted", id(self), *timing)
        types = kernel.type_of(self.plant.arrays, self.sensor, self.motor, self.config, self.state)
        return (types, *timing, self.controller.modules)  # type: ignore[attr-defined]

    def inputs(self) -> tuple[Array, Array, Array, Array]:
        """The step loop's inputs for the next chunk: reference, ``tau_d``, noise, rows."""
        t0 = _time.perf_counter()
        k = self.k
        n = min(CHUNK, self.n_steps - k)
        ref = self.sample_block(k, n)
        tau_d = self.disturbance_block(k, n)
        noise = (
            self.rng.standard_normal((n, 5)) * self.noise_std
            if self.sensor.noisy
            else _NO_NOISE[:n]
        )
        out = self.rows[k : k + n] if self.keep_signals else self.rows[:n]
        self.wall += _time.perf_counter() - t0
        return ref, tau_d, noise, out

    def take(self, out: Array, done: int, code: Stop, state: LoopState, wall: float) -> None:
        """Take a chunk's outcome: ``done`` rows of ``out``, why it stopped, the new state;
        ``wall``: the member's share of the chunk's time (s)."""
        t0 = _time.perf_counter()
        self.state = state
        block = out[:done]
        if done:
            self.last_row[:] = block[-1]
        try:
            for recorder in self.recorders:
                recorder.record_rows(block)
        except RecorderError as exc:  # the rows every recorder holds end before
            self.stopped = exc
        else:
            self.metrics.add(block)
            self.k += done
            self.code = Stop(code)
        self.wall += wall + _time.perf_counter() - t0

    def finish(self, interrupted: bool) -> SimResult:
        """The run's result once it no longer steps (``interrupted``: Ctrl-C reached it)."""
        self.plant.memory = self.state.plant
        if self.compiled:
            self.controller.state = self.state.controller  # type: ignore[attr-defined]
        code = Stop.OK if self.stopped is not None else self.code
        interrupted = self.stopped is not None or (
            interrupted and code == Stop.OK and self.k < self.n_steps
        )
        diverged = code != Stop.OK
        options = self.options
        reason = _reason(code, self.last_row, self.plant, options) if diverged else None
        summary = {
            "plant": self.plant.name,
            "duration_s": self.metrics.n * options.control_dt,
            "diverged": diverged,
            "divergence_reason": reason,
            "interrupted": interrupted,
            **self.metrics.summary(
                planned_duration=options.duration,
                complete=not (diverged or interrupted),
                wall_time_s=self.wall,
            ),
        }
        signals = Signals(self.rows[: self.k]) if self.keep_signals else None
        if interrupted:
            reason = (
                f"the log stopped: {self.stopped}" if self.stopped is not None else "interrupted"
            )
        return SimResult(signals, summary, self.k, diverged, reason, interrupted, self.wall,
                         options, self.plant.name, self.stopped)  # fmt: skip


class _Group:
    """Members stepped by one call of the step loop (:func:`~.loop.run_members`)."""

    def __init__(self, members: list[Member]) -> None:
        self.members = members
        first = members[0]
        self.substeps, self.control_dt, self.dt = (
            first.substeps, first.options.control_dt, first.options.dt,
        )  # fmt: skip
        self.compiled = first.compiled
        self.setups = self._list(
            [Setup(m.plant.arrays, m.sensor, m.motor, m.config, m.limits) for m in members]
        )
        self.states = self._list([m.state for m in members])
        if self.compiled:
            self.mj_step: Any = kernel.mj_step_function()
            self.steps: Callable[..., Any] = kernel.member_loop(first.controller.modules)  # type: ignore[attr-defined]
        else:
            self.mj_step, self.steps = first.plant.python_step, run_members
        self.active = np.zeros(len(members), np.bool_)
        self.done = np.zeros(len(members), np.int64)
        self.codes = np.zeros(len(members), np.int64)
        self.chunk: tuple[Any, ...] = ()
        self.outs: list[Array] = []
        self.wall = 0.0

    def _list(self, items: list[Any]) -> Any:
        return kernel.typed_list(items) if self.compiled else items

    @property
    def running(self) -> bool:
        return any(m.running for m in self.members)

    def prepare(self) -> None:
        """This thread: the inputs of the next chunk of every member still running."""
        k0 = min(m.k for m in self.members if m.running)
        columns: list[list[Any]] = [[], [], [], []]
        self.outs = []
        for i, m in enumerate(self.members):
            self.active[i] = m.running
            inputs = m.inputs() if m.running else _IDLE
            for column, value in zip(columns, inputs, strict=True):
                column.append(value)
            self.outs.append(inputs[3])
        self.chunk = (k0, *(self._list(c) for c in columns))

    def step(self) -> None:
        """Any thread: one chunk of every active member (the GIL is released while it steps)."""
        t0 = _time.perf_counter()
        self.steps(*self.arguments())
        self.wall = _time.perf_counter() - t0

    def arguments(self) -> tuple[Any, ...]:
        """The arguments of :func:`~.loop.run_members` for the prepared chunk."""
        k0, refs, tau_ds, noises, outs = self.chunk
        timing = (self.substeps, self.control_dt, self.dt)
        return (self.mj_step, self.setups, self.states, self.active, k0, *timing, refs, tau_ds,
                noises, outs, self.done, self.codes)  # fmt: skip

    def take(self) -> int:
        """This thread: hand each member its chunk; the steps taken."""
        active = [i for i in range(len(self.members)) if self.active[i]]
        share = self.wall / max(len(active), 1)
        steps = 0
        for i in active:
            m = self.members[i]
            m.take(self.outs[i], int(self.done[i]), Stop(int(self.codes[i])), self.states[i], share)
            steps += int(self.done[i])
        return steps


_IDLE = (np.empty((0, 7)), np.empty((0, 2)), np.empty((0, 5)), np.empty((0, WIDTH)))
"""The inputs of a member that no longer steps (its rows are not touched)."""


def simulate_population(
    members: Sequence[Member],
    *,
    threads: int = 1,
    progress: bool | None = False,
    label: str = "population",
) -> list[SimResult]:
    """Step ``members`` to their ends (module docstring) and return their results, in order.

    Args:
        members: the runs.
        threads: threads stepping groups at once (the compiled loop releases the GIL).
        progress: show a tqdm progress bar of the control steps (``None``: on a terminal).
        label: the progress bar's label.

    Ctrl-C (SIGTERM, SIGHUP) is taken between chunks: every member stops there, its rows and
    summary kept, ``interrupted`` true. A recorder that fails stops its member only.
    """
    by_key: dict[tuple[Any, ...], list[Member]] = {}
    for m in members:
        by_key.setdefault(m.key(), []).append(m)
    groups = [_Group(g) for g in _split(list(by_key.values()), threads)]
    bar = _progress_bar(progress, sum(m.n_steps for m in members), label)
    stop: int | None = None
    with held_interrupts() as interrupt:
        try:
            if groups and groups[0].compiled:  # load (or compile) the loop, untimed
                for g in groups:
                    g.prepare()
                    g.steps = kernel.specialised(g.steps, *g.arguments())
            stop = _run_groups(groups, threads, interrupt, bar)
        finally:
            if bar is not None:
                bar.close()
    return [m.finish(stop is not None) for m in members]


def _run_groups(
    groups: list[_Group], threads: int, interrupt: Callable[[], int | None], bar: Any
) -> int | None:
    """Step every group chunk by chunk until each is done or Ctrl-C; the signal, if any."""
    ready = [g for g in groups if g.running]
    if threads <= 1 or len(ready) <= 1:
        while ready and interrupt() is None:
            for g in ready:
                if not g.chunk:
                    g.prepare()
                g.step()
                _advance(g, bar)
            ready = [g for g in ready if g.running]
        return interrupt()
    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="wmr-step") as pool:
        futures: dict[Future[None], _Group] = {}
        for g in ready:
            if not g.chunk:
                g.prepare()
            futures[pool.submit(g.step)] = g
        while futures:
            finished, _ = wait(futures, return_when=FIRST_COMPLETED)
            for f in finished:
                g = futures.pop(f)
                f.result()
                _advance(g, bar)
                if g.running and interrupt() is None:
                    g.prepare()
                    futures[pool.submit(g.step)] = g
    return interrupt()


def _advance(g: _Group, bar: Any) -> None:
    steps = g.take()
    g.chunk = ()
    if bar is not None:
        bar.update(steps)


def _split(sets: list[list[Member]], threads: int) -> list[list[Member]]:
    """Groups of members for ``threads`` threads: each set of members that can share a call,
    cut into about ``2 threads`` groups in all (so that a thread finds a group ready while
    this thread hands another its next chunk), interpreted members one by one."""
    total = sum(len(s) for s in sets)
    size = max(1, math.ceil(total / (2 * threads))) if threads > 1 else total
    out: list[list[Member]] = []
    for s in sets:
        if not s[0].compiled:
            out.extend([m] for m in s)
            continue
        out.extend(s[i : i + size] for i in range(0, len(s), size))
    return out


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
    """Run one closed-loop simulation: a population of one :class:`Member` (its arguments)."""
    member = Member(plant, controller, reference, disturbance, options, recorders=recorders,
                    compiled=compiled, keep_signals=keep_signals)  # fmt: skip
    return simulate_population([member], progress=progress, label=plant.name)[0]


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
