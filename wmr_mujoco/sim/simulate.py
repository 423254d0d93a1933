"""Run closed-loop simulations: one run, or a population of runs stepped together.

A :class:`Member` is one run: its plant and controller reset, its reference and ``tau_d``
sources, its sensor noise, its rows, metrics and recorders. :func:`simulate_population`
steps members a chunk of :data:`CHUNK` control steps at a time with the one step loop
(:func:`~wmr_mujoco.sim.loop.run_chunk`: the reference and ``tau_d`` of the chunk,
:func:`~wmr_mujoco.sim.loop.run_steps`, the metrics, in one compiled call that releases
the GIL). Members whose compiled types agree (plant, sensor, motors, controller, sources)
form groups, and the groups step on ``threads`` threads. Between two chunks of a group,
this thread samples what Python must (a Python reference or disturbance, the sensor
noise), hands the rows to the recorders, updates the progress bar and takes Ctrl-C.
:func:`simulate` is a population of one.

The loop is compiled for every controller that is a
:class:`~wmr_mujoco.control.protocol.StepController` and runs as Python for a Python plugin;
both run the same code and give the same numbers, and a run in a population gives the
numbers it gives alone, at any thread count.

A control period that is not a whole number of physics steps is an error, not a rounding.
Divergence (a non-finite value, a MuJoCo warning, a tracking error or torque beyond a
bound) stops that run with a reason instead of raising; the other members run on. So does
a plugin controller's failure (:class:`~wmr_mujoco.control.guard.PluginFailure`): the run
ends as failed at that step, the steps before it kept, the line in its summary as
``plugin_failure``.
"""

from __future__ import annotations

import math
import re
import time as _time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.control.guard import PluginFailure, checked_output, describe, raised
from wmr_mujoco.control.protocol import Controller, StepController, control_step
from wmr_mujoco.disturbances import Disturbance, table, table_block
from wmr_mujoco.interrupts import held_interrupts, pass_on
from wmr_mujoco.names import PlantName
from wmr_mujoco.plant.drive import Plant
from wmr_mujoco.plant.motor import make_motor
from wmr_mujoco.reference import Reference, sample_row
from wmr_mujoco.signals import COLUMNS, WIDTH, Recorder, RecorderError, Signals
from wmr_mujoco.sim import kernel
from wmr_mujoco.sim.loop import Limits, LoopState, Sampled, Setup, Stop, run_chunk
from wmr_mujoco.sim.metrics import RunMetrics, accumulate
from wmr_mujoco.sim.options import SimOptions
from wmr_mujoco.sim.sensor import NO_COUNTS, sensor_of

Array = NDArray[np.float64]

CHUNK = 1000
"""Control steps per call of the step loop (bounds the latency of Ctrl-C and of the log)."""

_T = COLUMNS["t"].start
"""The column of a row's time."""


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
        self.reference = reference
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
        self.sensor, self.noise_std = sensor_of(options.sensor, control_dt)
        self.motor = make_motor(options.motor)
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
        self.reference_source, self.sample_block = _reference_source(
            reference, control_dt, self.n_steps, self.compiled, use_kernel
        )
        self.disturbance_source, self.disturbance_block = _disturbance_source(
            disturbance, control_dt, options.dt, self.substeps, self.compiled, use_kernel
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
        self.failed: PluginFailure | None = None  # a plugin controller's failure ended it
        self.cut = False  # Ctrl-C stopped the run inside a chunk
        self.wall = 0.0

    def setup(self) -> Setup:
        """What the step loop runs this member with."""
        return Setup(self.plant.arrays, self.sensor, self.motor, self.config, self.limits,
                     self.reference_source, self.disturbance_source, self.metrics.sums)  # fmt: skip

    @property
    def running(self) -> bool:
        """Whether the run has steps left and nothing stopped it."""
        return (self.k < self.n_steps and self.code == Stop.OK and self.stopped is None
                and not self.cut and self.failed is None)  # fmt: skip

    def key(self) -> tuple[Any, ...]:
        """What members stepped by one call must share: the numba types of everything the
        loop specialises on (compiled), the timing of a step."""
        timing = (self.substeps, self.options.control_dt, self.options.dt)
        if not self.compiled:
            return ("interpreted", id(self), *timing)
        types = kernel.type_key(*self.setup(), self.state)
        return (types, *timing, self.controller.modules)  # type: ignore[attr-defined]

    def chunk(self) -> tuple[int, int]:
        """The next chunk's length and where its rows go in :attr:`rows`."""
        n = min(CHUNK, self.n_steps - self.k)
        return n, (self.k if self.keep_signals else 0)

    def inputs(self, ref: Array, tau_d: Array, noise: Array) -> None:
        """This thread: what Python samples of the next chunk (``ref``, ``tau_d`` for the
        sources the step loop does not sample itself; the noise), into the views given."""
        t0 = _time.perf_counter()
        k, (n, _) = self.k, self.chunk()
        if self.sample_block is not None:
            ref[:n] = self.sample_block(k, n)
        if self.disturbance_block is not None:
            tau_d[: n * self.substeps] = self.disturbance_block(k, n)
        if self.sensor.noisy:
            np.multiply(self.rng.standard_normal((n, 5)), self.noise_std, out=noise[:n])
        self.wall += _time.perf_counter() - t0

    def take(self, done: int, code: Stop, state: LoopState, wall: float) -> None:
        """This thread: a chunk's outcome (``done`` rows written at :meth:`chunk`'s place, the
        metrics taken by the step loop), why it stopped, the new state; ``wall``: the
        member's share of the chunk's time (s)."""
        t0 = _time.perf_counter()
        self.state = state
        at = self.k if self.keep_signals else 0
        block = self.rows[at : at + done]
        if done:
            self.last_row[:] = block[-1]
        try:
            for recorder in self.recorders:
                recorder.record_rows(block)
        except RecorderError as exc:  # the rows every recorder holds end before
            self.stopped = exc
        else:
            self.k += done
            if code == Stop.INTERRUPTED:  # noted inside a slow Python controller's chunk
                self.cut = True
            else:
                self.code = Stop(code)
        self.wall += wall + _time.perf_counter() - t0

    def finish(self, interrupted: bool) -> SimResult:
        """The run's result once it no longer steps (``interrupted``: Ctrl-C reached it)."""
        self.plant.memory = self.state.plant
        if self.compiled:
            self.controller.state = self.state.controller  # type: ignore[attr-defined]
        code = Stop.OK if self.stopped is not None else self.code
        interrupted = (self.stopped is not None or self.cut
                       or (interrupted and code == Stop.OK and self.failed is None
                           and self.k < self.n_steps))  # fmt: skip
        diverged = code != Stop.OK or self.failed is not None
        options = self.options
        reason = _reason(code, self.last_row, self.plant, options) if code != Stop.OK else None
        if self.failed is not None:
            reason = str(self.failed)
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
            **({"plugin_failure": str(self.failed)} if self.failed is not None else {}),
        }
        signals = Signals(self.rows[: self.k]) if self.keep_signals else None
        if interrupted:
            reason = (
                f"the log stopped: {self.stopped}" if self.stopped is not None else "interrupted"
            )
        return SimResult(signals, summary, self.k, diverged, reason, interrupted, self.wall,
                         options, self.plant.name, self.stopped)  # fmt: skip


class _Group:
    """Members of one compiled type, stepped in turn by one thread, a chunk at a time
    (:func:`~.loop.run_chunk`, a compiled call each, which releases the GIL), with the
    buffers of their chunk."""

    def __init__(self, members: list[Member]) -> None:
        self.members = members
        first = members[0]
        self.substeps, self.control_dt, self.dt = (
            first.substeps, first.options.control_dt, first.options.dt,
        )  # fmt: skip
        self.compiled = first.compiled
        self.plugin: str | None = None  # a compiled plugin's name: untrusted code in the loop
        self.setups = [m.setup() for m in members]
        if self.compiled:
            self.mj_step: Any = kernel.mj_step_function()
            self.steps: Callable[..., Any] = kernel.chunk_loop(first.controller.modules)  # type: ignore[attr-defined]
        else:
            self.mj_step, self.steps = first.plant.python_step, run_chunk
        if isinstance(first.controller, StepController) and first.controller.modules:
            self.plugin = first.controller.name
        g = len(members)
        self.refs = np.empty((g, CHUNK, 7))
        self.tau_ds = np.empty((g, CHUNK * self.substeps, 2))
        self.noises = np.zeros((g, CHUNK, 5))
        self.active = [False] * g
        self.outcomes: list[tuple[int, Stop, LoopState, float]] = []
        self.k0 = -1

    @property
    def running(self) -> bool:
        return any(m.running for m in self.members)

    def prepare(self) -> None:
        """This thread: the next chunk of every member still running."""
        self.k0 = min(m.k for m in self.members if m.running)
        for i, m in enumerate(self.members):
            self.active[i] = m.running
            if m.running:
                m.inputs(self.refs[i], self.tau_ds[i], self.noises[i])

    def arguments(self, i: int) -> tuple[Any, ...]:
        """The arguments of :func:`~.loop.run_chunk` for member ``i``'s prepared chunk."""
        m = self.members[i]
        n, at = m.chunk()
        return (self.mj_step, self.setups[i], m.state, m.k, self.substeps, self.control_dt,
                self.dt, self.refs[i, :n], self.tau_ds[i, : n * self.substeps],
                self.noises[i, :n], m.rows[at : at + n])  # fmt: skip

    def step(self) -> None:
        """Any thread: one chunk of every active member."""
        self.outcomes = []
        for i in range(len(self.members)):
            if self.active[i]:
                t0 = _time.perf_counter()
                args = self.arguments(i)
                rows = args[-1]
                if self.plugin is not None:
                    rows[:, _T] = np.nan  # a row the chunk wrote has its time
                try:
                    done, code, state = self.steps(*args)
                except PluginFailure as exc:  # the run ends as failed; its steps before stay
                    done = self._failed(i, exc, rows)
                    code, state = Stop.OK, self.members[i].state
                except Exception as exc:
                    if self.plugin is None:  # the package's own loop: a bug
                        raise
                    # A compiled plugin's step function raised: at the first row not written.
                    written = np.isfinite(rows[:, _T])
                    j = int(np.argmin(written)) if not written.all() else len(rows)
                    k = self.members[i].k + j
                    failure = PluginFailure(self.plugin, k, k * self.control_dt,
                                            f"its step function {raised(exc)}")  # fmt: skip
                    done = self._failed(i, failure, rows)
                    code, state = Stop.OK, self.members[i].state
                self.outcomes.append((done, code, state, _time.perf_counter() - t0))

    def _failed(self, i: int, exc: PluginFailure, rows: Array) -> int:
        """Member ``i`` ends as failed at ``exc.step``: the rows before it, and their
        metrics, stay."""
        m = self.members[i]
        m.failed = exc
        done = min(max(exc.step - m.k, 0), len(rows))
        accumulate(self.setups[i].metrics, rows[:done])
        return done

    def specialise(self) -> None:
        """Load (or compile) the loop for this group's types, untimed. A compiled plugin's
        step function is first called once as Python on the first step's inputs
        (:func:`_probe`); one whose output is not a :class:`ControlOutput` of the right
        shapes, or that numba cannot compile, fails every member at its first step."""
        self.prepare()
        why = _probe(self.members[0]) if self.plugin is not None else None
        if why is None and self.compiled:
            try:
                self.steps = kernel.specialised(self.steps, *self.arguments(0))
            except Exception as exc:
                if self.plugin is None:
                    raise
                why = f"its step function does not compile with the step loop ({_numba(exc)})"
        if why is not None:
            assert self.plugin is not None
            for m in self.members:
                m.failed = PluginFailure(self.plugin, 0, 0.0, why)

    def take(self) -> int:
        """This thread: hand each member its chunk; the steps taken."""
        active = [m for i, m in enumerate(self.members) if self.active[i]]
        steps = 0
        for m, (done, code, state, wall) in zip(active, self.outcomes, strict=True):
            m.take(int(done), Stop(int(code)), state, wall)
            steps += int(done)
        self.k0 = -1
        return steps


def _probe(m: Member) -> str | None:
    """What is wrong with member ``m``'s compiled plugin, called once as Python on the first
    step's inputs (its initial state, ``pose0``, ``v0``, the reference at 0), or ``None``."""
    ctrl = m.controller
    assert isinstance(ctrl, StepController)
    ref = sample_row(m.reference, 0.0)
    before = ctrl.state if m.state.controller is None else m.state.controller
    try:
        out, state = control_step(ctrl.config, before, m.options.control_dt, 0.0,
                                  m.options.pose0, m.options.v0, ref)  # fmt: skip
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        return f"its step function {raised(exc)}"
    try:
        checked_output(out)
    except ValueError as exc:
        return f"its step function's output: {exc}"
    if type(state) is not type(before):
        return (f"its step function returned a state {describe(state)}, not a "
                f"{type(before).__name__}")  # fmt: skip
    return None


_NUMBA_NOISE = ("During", "File ", "raised from", "def ", "<source", "^", "There are", "- Of",
                "Overload in", "With argument", "Rejected as", "TypingError", "No implementation",
                ">>>", "Failed in", "running with")  # fmt: skip


def _numba(exc: Exception) -> str:
    """numba's error in one line: its innermost reason (its message nests every caller)."""
    lines = [ln.strip() for ln in re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).splitlines()]
    useful = [ln for ln in lines if ln and not ln.startswith(_NUMBA_NOISE)]
    text = useful[-1] if useful else (lines[0] if lines else "")
    text = text if len(text) <= 200 else text[:196] + " ..."
    return f"{type(exc).__name__}: {text}"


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
            for g in groups:  # load (or compile) the loop, untimed
                if g.compiled or g.plugin is not None:
                    g.specialise()
            stop = _run_groups(groups, threads, interrupt, bar)
        finally:
            if bar is not None:
                bar.close()
    results = [m.finish(stop is not None) for m in members]
    if stop is not None and not any(r.interrupted for r in results):
        # Noted in every member's last chunk: the runs are whole and kept, and the signal
        # goes on to whoever runs the population (a batch stops instead of losing it).
        pass_on(stop)
    return results


def _run_groups(
    groups: list[_Group], threads: int, interrupt: Callable[[], int | None], bar: Any
) -> int | None:
    """Step every group chunk by chunk until each is done or Ctrl-C; the signal, if any."""
    ready = [g for g in groups if g.running]
    if threads <= 1 or len(ready) <= 1:
        while ready and interrupt() is None:
            for g in ready:
                if g.k0 < 0:
                    g.prepare()
                g.step()
                _advance(g, bar)
            ready = [g for g in ready if g.running]
        return interrupt()
    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="wmr-step") as pool:
        futures: dict[Future[None], _Group] = {}
        for g in ready:
            if g.k0 < 0:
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


def _progress_bar(progress: bool | None, total: int, desc: str) -> Any:
    if progress is False:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", disable=None if progress is None else False,
                desc=desc, leave=False)  # fmt: skip


def _reference_source(
    reference: Reference, control_dt: float, n_steps: int, compiled: bool, use_kernel: bool
) -> tuple[Any, Callable[[int, int], Array] | None]:
    """Who samples the reference: ``(source, None)`` where the compiled step loop does (a
    built-in path's table for the whole run), else ``(Sampled(), sampler)`` with
    ``sampler(k0, n)`` the ``(n, 7)`` samples at ``(k0 + i) control_dt``: compiled for the
    built-in paths with ``use_kernel`` (the same functions as ``sample_tuple``), else
    ``sample_tuple``."""
    if (compiled or use_kernel) and getattr(reference, "compilable", False):
        table = reference.compiled(n_steps * control_dt)  # type: ignore[attr-defined]
        if compiled:
            return table, None
        block = kernel.reference_sampler()

        def compiled_block(k0: int, n: int) -> Array:
            out = np.empty((n, 7))
            block(table, k0, control_dt, out)
            return out

        return Sampled(), compiled_block

    def python_block(k0: int, n: int) -> Array:
        rows = [sample_row(reference, (k0 + i) * control_dt) for i in range(n)]
        return np.array(rows, np.float64).reshape(n, 7)

    return Sampled(), python_block


def _disturbance_source(
    disturbance: Disturbance,
    control_dt: float,
    dt: float,
    substeps: int,
    compiled: bool,
    use_kernel: bool,
) -> tuple[Any, Callable[[int, int], Array] | None]:
    """Who samples ``tau_d``: ``(table, None)`` where the compiled step loop does (closed-form
    terms, :func:`~wmr_mujoco.disturbances.table`: the same function as their
    ``__call__``), else ``(Sampled(), sampler)`` with ``sampler(k0, n)`` the
    ``(n substeps, 2)`` values at every physics step of control steps ``k0 .. k0 + n - 1``,
    at the times the loop forms them (``t = k control_dt``, then ``t + i dt`` within the
    period): compiled for a table with ``use_kernel``, else one Python call per step."""
    tab = table(disturbance) if compiled or use_kernel else None
    if tab is not None:
        if compiled:
            return tab, None
        block = kernel.compiled(table_block)

        def compiled_block(k0: int, n: int) -> Array:
            out = np.empty((n * substeps, 2))
            block(tab, k0, control_dt, dt, substeps, out)
            return out

        return Sampled(), compiled_block

    def python_block(k0: int, n: int) -> Array:
        if substeps == 1:
            values = [disturbance(k * control_dt) for k in range(k0, k0 + n)]
        else:
            values = [disturbance(k * control_dt + i * dt) if i else disturbance(k * control_dt)
                      for k in range(k0, k0 + n) for i in range(substeps)]  # fmt: skip
        return np.array(values, dtype=np.float64).reshape(n * substeps, 2)

    return Sampled(), python_block
