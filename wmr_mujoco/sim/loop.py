"""The step loop, written once: events, read, sense, reference, kinematic and torque loops,
motors, record, check, then actuate, disturb and step the physics.

:func:`run_steps` is the loop of every run, on both plants and with every controller, and
:func:`run_chunk` runs a chunk of it for one member of a population. They are compiled by
numba for every controller that is a configuration and a step function
(:func:`~wmr_mujoco.control.protocol.control_step`; :mod:`wmr_mujoco.sim.kernel`), and run as
Python for a Python plugin controller; the code is the same. Every seam the loop calls
(the plant's :func:`~wmr_mujoco.plant.drive.read` and the rest, the sensor's encoders, the
motors, the controller) dispatches on the type of its first argument, so the compiled loop is
specialised for the plant, sensor, motors and controller it drives.
:func:`control_period` is the first half of a period, which MuJoCo's control callback
(:mod:`wmr_mujoco.sim.callback`) reuses.

Like dm_control's ``Environment.step``: before the physics (the scenario's events such as
a payload's release, read, sense, control, motors, record), ``substeps`` physics steps
with the wheel torques held and ``tau_d`` refreshed every step, after (a MuJoCo warning
stops the run). A divergence stops the run with a :class:`Stop` code instead of raising.
What a period leaves for the next (the heading, the encoders' counts, the motor currents,
the controller's adaptive state) is the :class:`LoopState` the loop carries.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import IntEnum
from functools import singledispatch
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.control.protocol import ControlOutput, control_step
from wmr_mujoco.disturbances import Table, table_block
from wmr_mujoco.interrupts import noted
from wmr_mujoco.plant.arrays import PlantMemory, Reading
from wmr_mujoco.plant.drive import actuate, advance, events, problem, read
from wmr_mujoco.plant.motor import Actuation, Currents, motor_step
from wmr_mujoco.reference import ReferenceTable, reference_block
from wmr_mujoco.signals import write_row
from wmr_mujoco.sim.metrics import MetricSums, accumulate
from wmr_mujoco.sim.sensor import EncoderMemory, Sensor, encoders, sense

Array = NDArray[np.float64]
Pair = tuple[float, float]
Triple = tuple[float, float, float]


class Stop(IntEnum):
    """Why the step loop stopped."""

    OK = 0
    """It did not: every step of the chunk ran."""
    NON_FINITE = 1
    """A non-finite state or torque."""
    POSITION = 2
    """The position error exceeded ``sim.max_position_error``."""
    TORQUE = 3
    """A torque exceeded ``sim.max_torque``."""
    WARNING = 4
    """MuJoCo raised a warning (an unstable simulation)."""
    INTERRUPTED = 5
    """Ctrl-C (or SIGTERM, SIGHUP) was noted: the run stops here, every row run kept."""


class Limits(NamedTuple):
    """Divergence bounds: position error (m) and torque (N m)."""

    max_position_error: float
    max_torque: float


def divergence(reading: Reading, tau: Pair, ref: Array, limits: Limits) -> Stop:
    """The step's divergence check: :data:`Stop.OK`, or the first of a non-finite state or
    torque, a position error beyond the bound, a torque beyond the bound."""
    x, y, phi, u, w = reading.x, reading.y, reading.phi, reading.u, reading.w
    # A sum is non-finite when any term is (NaN and inf propagate).
    if not math.isfinite(x + y + phi + u + w + tau[0] + tau[1]):
        return Stop.NON_FINITE
    if math.hypot(x - ref[0], y - ref[1]) > limits.max_position_error:
        return Stop.POSITION
    if max(abs(tau[0]), abs(tau[1])) > limits.max_torque:
        return Stop.TORQUE
    return Stop.OK


class LoopState(NamedTuple):
    """What one control period leaves for the next.

    Attributes:
        plant: the plant's memory (heading, payload attached).
        encoders: the encoders' last counts.
        currents: the motor currents (A).
        controller: the controller's state (``None`` for a Python controller, which keeps
            its own).
    """

    plant: PlantMemory
    encoders: EncoderMemory
    currents: Currents
    controller: Any


def shaped(out: ControlOutput) -> ControlOutput:
    """``out`` with each field unpacked to its size: a compiled plugin's output of another
    shape (a torque of three entries) fails to compile, naming the field, instead of
    running with entries dropped; a controller of the right shape compiles to nothing."""
    tau_r, tau_l = out.tau
    eq_r, eq_l = out.tau_eq
    fb_r, fb_l = out.tau_fb
    comp_r, comp_l = out.tau_comp
    e1, e2, e3 = out.e
    vu, vw = out.v_star
    au, aw = out.v_star_dot
    s1, s2 = out.s
    est_r, est_l = out.tau_d_hat
    return ControlOutput((tau_r, tau_l), (eq_r, eq_l), (fb_r, fb_l), (comp_r, comp_l),
                         (e1, e2, e3), (vu, vw), (au, aw), (s1, s2), float(out.d_hat),
                         (est_r, est_l))  # fmt: skip


def control_period(
    plant: Any,
    sensor: Sensor,
    motor: Any,
    controller: Any,
    state: LoopState,
    k: int,
    t: float,
    dt: float,
    noise: Array,
    ref: Array,
    tau_d_r: float,
    tau_d_l: float,
    row: Array,
) -> tuple[Reading, ControlOutput, Actuation, LoopState]:
    """Before the physics of control step ``k`` at time ``t``: the plant's events, read it,
    sense (encoders too), run the controller for a period of ``dt`` (s), drive the motors,
    write the step's row. Returns the reading, the controller's output, the wheel torques
    to hold and the state for the next period."""
    memory = events(plant, state.plant, t)
    reading, memory = read(plant, memory)
    speed = (reading.wheel_speed_r, reading.wheel_speed_l)
    angle = (reading.wheel_angle_r, reading.wheel_angle_l)
    enc, counts = encoders(sensor.encoders, state.encoders, angle, speed, dt)
    pose, v = sense(sensor, k, reading.x, reading.y, reading.phi, reading.u, reading.w, enc, noise)
    out, adaptive = control_step(controller, state.controller, dt, t, pose, v, ref)
    out = shaped(out)
    estimate = (enc.omega_r, enc.omega_l)
    act, currents = motor_step(motor, state.currents, out.tau, estimate, speed, dt)
    write_row(row, t, reading, pose, v, ref, out, tau_d_r, tau_d_l, act, enc)
    return reading, out, act, LoopState(memory, counts, currents, adaptive)


def run_steps(
    mj_step: Callable[[int, int], None],
    plant: Any,
    sensor: Sensor,
    motor: Any,
    controller: Any,
    state: LoopState,
    k0: int,
    substeps: int,
    control_dt: float,
    dt: float,
    ref: Array,
    tau_d: Array,
    noise: Array,
    limits: Limits,
    out: Array,
) -> tuple[int, Stop, LoopState]:
    """Run control steps ``k0, k0 + 1, ...`` until ``out`` is full or the run must stop.

    Args:
        mj_step: MuJoCo's ``mj_step(model, data)`` (C function or Python callable).
        plant: the plant's arrays; ``sensor``: the sensor; ``motor``: the motors.
        controller: what :func:`~wmr_mujoco.control.protocol.control_step` takes.
        state: the loop's state after control step ``k0 - 1``.
        k0: index of the first control step; ``substeps``: physics steps per control step.
        control_dt, dt: control period and physics step (s).
        ref: ``(n, 7)`` reference samples ``(x_r, y_r, phi_r, u_r, w_r, u_r', w_r')``.
        tau_d: ``(n * substeps, 2)`` disturbance torques, one per physics step (N m).
        noise: ``(n, 5)`` sensor noise draws (read when the sensor is noisy).
        limits: divergence bounds.
        out: ``(n, WIDTH)`` rows to write (:mod:`wmr_mujoco.signals`).

    Returns:
        ``(steps done, why it stopped, the loop's state)``; the rows of the steps done are
        written, including that of a step that diverged.
    """
    n = out.shape[0]
    code = Stop.OK
    k = 0
    while k < n:
        if noted():  # a slow Python controller's chunk stops at once (compiled: never true)
            code = Stop.INTERRUPTED
            break
        j = k * substeps
        t = (k0 + k) * control_dt
        reading, cmd, act, state = control_period(
            plant, sensor, motor, controller, state, k0 + k, t, control_dt, noise[k], ref[k],
            tau_d[j, 0], tau_d[j, 1], out[k],
        )  # fmt: skip
        k += 1
        code = divergence(reading, cmd.tau, ref[k - 1], limits)
        if code != Stop.OK:
            break
        for i in range(substeps):
            actuate(plant, act.tau_r, act.tau_l, tau_d[j + i, 0], tau_d[j + i, 1])
            advance(plant, mj_step, state.plant, dt)
        if problem(plant):
            code = Stop.WARNING
            break
    return k, code, state


def borrowed(value: Any) -> Any:
    """``value`` itself. Compiled (:mod:`wmr_mujoco.sim.kernel`), the same value with its
    arrays not reference-counted: the caller holds the value for as long as it is used, so
    the arrays' owners need not be counted on every call of every step."""
    return value


class Sampled(NamedTuple):
    """A chunk's reference or ``tau_d`` that Python samples before the chunk (a Python
    plugin's path, band-limited noise): :func:`run_chunk` leaves it as it is."""


@singledispatch
def sample_reference(source: Any, k0: int, dt: float, out: Array) -> None:
    """The reference samples of the chunk from control step ``k0`` into ``out`` ``(n, 7)``:
    a built-in path's :class:`~wmr_mujoco.reference.ReferenceTable`, or :class:`Sampled`."""
    raise TypeError(f"not a reference source: {type(source).__name__}")


@sample_reference.register
def _(source: ReferenceTable, k0: int, dt: float, out: Array) -> None:
    reference_block(source, k0, dt, out)


@sample_reference.register
def _(source: Sampled, k0: int, dt: float, out: Array) -> None:
    return None


@singledispatch
def sample_disturbance(
    source: Any, k0: int, control_dt: float, dt: float, substeps: int, out: Array
) -> None:
    """``tau_d`` at every physics step of the chunk from control step ``k0`` into ``out``
    ``(n substeps, 2)``: a closed-form :class:`~wmr_mujoco.disturbances.Table`, or
    :class:`Sampled`."""
    raise TypeError(f"not a disturbance source: {type(source).__name__}")


@sample_disturbance.register
def _(source: Table, k0: int, control_dt: float, dt: float, substeps: int, out: Array) -> None:
    table_block(source, k0, control_dt, dt, substeps, out)


@sample_disturbance.register
def _(source: Sampled, k0: int, control_dt: float, dt: float, substeps: int, out: Array) -> None:
    return None


class Setup(NamedTuple):
    """What a member of a population runs with: its plant's arrays, sensor, motors,
    controller and divergence bounds (:func:`run_steps`'s arguments of those names), its
    reference and disturbance sources, and its metrics' running sums."""

    plant: Any
    sensor: Sensor
    motor: Any
    controller: Any
    limits: Limits
    reference: Any
    disturbance: Any
    metrics: MetricSums


def run_chunk(
    mj_step: Callable[[int, int], None],
    setup: Setup,
    state: LoopState,
    k0: int,
    substeps: int,
    control_dt: float,
    dt: float,
    ref: Array,
    tau_d: Array,
    noise: Array,
    out: Array,
) -> tuple[int, Stop, LoopState]:
    """A chunk of one member of a population (a single run is a population of one), from
    control step ``k0`` after ``state``: its reference and ``tau_d`` (into ``ref``
    ``(n, 7)`` and ``tau_d`` ``(n substeps, 2)``, where its sources are compiled),
    :func:`run_steps` with its ``setup``, ``noise`` and rows ``out`` ``(n, WIDTH)``, then
    its metrics. Returns what :func:`run_steps` returns."""
    s = borrowed(setup)  # the caller holds the arguments while the chunk runs
    ref, tau_d, noise, out = borrowed(ref), borrowed(tau_d), borrowed(noise), borrowed(out)
    sample_reference(s.reference, k0, control_dt, ref)
    sample_disturbance(s.disturbance, k0, control_dt, dt, substeps, tau_d)
    k, code, state = run_steps(
        mj_step, s.plant, s.sensor, s.motor, s.controller, state, k0, substeps, control_dt,
        dt, ref, tau_d, noise, s.limits, out,
    )  # fmt: skip
    accumulate(s.metrics, out[:k])
    return k, code, state
