"""The sensor model: what the controller measures of the true state (noise, then delay).

The pose of Pc is measured directly (an external localisation: true pose plus noise). The
velocity ``(u, w)`` is the true one plus noise, or, with wheel encoders
(``sim.sensor.encoder_cpr > 0``), odometry from the encoders' counts:

- each wheel's encoder counts ``c = floor(theta cpr / (2 pi))`` of its hinge angle
  ``theta`` (``cpr`` counts per wheel revolution);
- its speed estimate over the last control period ``T`` is the count difference,
  ``omega_hat = (c_k - c_(k-1)) 2 pi / (cpr T)`` (zero at the first step), so
  ``|omega_hat - (theta_k - theta_(k-1)) / T| < 2 pi / (cpr T)``: one count over the period;
- ``u = r (omega_hat_r + omega_hat_l) / 2``, ``w = r (omega_hat_r - omega_hat_l) / (2 b)``
  with the *controller's* nominal ``r`` and ``b``: a plant whose wheel radius or axle
  length differs from the nominal one is then measured wrongly, as a real robot is.
"""

from __future__ import annotations

import math
from functools import singledispatch
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.sim.options import SensorOptions

Array = NDArray[np.float64]
Pair = tuple[float, float]
Triple = tuple[float, float, float]


class NoEncoders(NamedTuple):
    """The velocity is measured directly (true velocity, plus noise)."""


class WheelEncoders(NamedTuple):
    """Wheel encoders and odometry (module docstring).

    Attributes:
        cpr: counts per wheel revolution.
        odometry_r, odometry_b: the wheel radius and half axle (m) odometry assumes.
    """

    cpr: int
    odometry_r: float
    odometry_b: float


class Sensor(NamedTuple):
    """The sensor for the step loop.

    Attributes:
        delay: measurement delay in control periods.
        history: ``(delay + 1, 5)`` the last measurements ``(x, y, phi, u, w)``, a ring
            indexed by the control step.
        noisy: whether the noise rows are added.
        encoders: :class:`NoEncoders` or :class:`WheelEncoders`.
    """

    delay: int
    history: Array
    noisy: bool
    encoders: Any


class EncoderReading(NamedTuple):
    """One control step's encoder readings: counts and speed estimates ``[right, left]``
    (counts 0 without encoders; the speed estimate is then the true hinge speed)."""

    count_r: float
    count_l: float
    omega_r: float
    omega_l: float


class EncoderMemory(NamedTuple):
    """The encoders' last counts ``(right, left)``, and whether there is a last reading."""

    count_r: float
    count_l: float
    started: bool


NO_COUNTS = EncoderMemory(0.0, 0.0, False)
"""The encoders' memory before their first reading."""


def make_sensor(
    delay: int,
    noisy: bool,
    *,
    cpr: int = 0,
    odometry_r: float = 0.15,
    odometry_b: float = 0.75,
) -> Sensor:
    """A sensor with ``delay`` control periods of delay and an empty history; with
    ``cpr > 0``, wheel encoders and odometry with ``odometry_r``, ``odometry_b`` (m)."""
    enc: NoEncoders | WheelEncoders = (
        WheelEncoders(int(cpr), float(odometry_r), float(odometry_b)) if cpr > 0 else NoEncoders()
    )
    return Sensor(int(delay), np.zeros((int(delay) + 1, 5)), bool(noisy), enc)


def sensor_of(options: SensorOptions, control_dt: float) -> tuple[Sensor, Array]:
    """The sensor of a scenario's ``sim.sensor`` section at the control period
    ``control_dt`` (s), and the standard deviations ``(5,)`` its noise draws are scaled by."""
    sensor = make_sensor(options.delay_steps(control_dt), options.noisy, cpr=options.encoder_cpr,
                         odometry_r=options.odometry_r, odometry_b=options.odometry_b)  # fmt: skip
    return sensor, np.array(options.noise_std)


@singledispatch
def encoders(
    enc: Any, memory: EncoderMemory, angle: Pair, speed: Pair, dt: float
) -> tuple[EncoderReading, EncoderMemory]:
    """The encoders' counts of the hinge ``angle``s (rad, ``[right, left]``) and their speed
    estimates over the control period ``dt`` (s), and the counts to remember (module
    docstring)."""
    raise TypeError(f"not encoders: {type(enc).__name__}")


@encoders.register
def _(
    enc: NoEncoders, memory: EncoderMemory, angle: Pair, speed: Pair, dt: float
) -> tuple[EncoderReading, EncoderMemory]:
    # Without encoders, the true hinge speeds (rad/s).
    return EncoderReading(0.0, 0.0, speed[0], speed[1]), memory


@encoders.register
def _(
    enc: WheelEncoders, memory: EncoderMemory, angle: Pair, speed: Pair, dt: float
) -> tuple[EncoderReading, EncoderMemory]:
    per_rad = enc.cpr / (2.0 * math.pi)
    c_r, c_l = math.floor(angle[0] * per_rad), math.floor(angle[1] * per_rad)
    now = EncoderMemory(float(c_r), float(c_l), True)
    last = memory if memory.started else now  # no difference at the first reading
    om_r = (c_r - last.count_r) / (per_rad * dt)
    om_l = (c_l - last.count_l) / (per_rad * dt)
    return EncoderReading(now.count_r, now.count_l, om_r, om_l), now


@singledispatch
def measured_velocity(enc: Any, u: float, w: float, reading: EncoderReading) -> Pair:
    """The velocity ``(u, w)`` the sensor measures before noise: odometry from the
    encoders' speed estimates, else the true velocity."""
    raise TypeError(f"not encoders: {type(enc).__name__}")


@measured_velocity.register
def _(enc: NoEncoders, u: float, w: float, reading: EncoderReading) -> Pair:
    return u, w


@measured_velocity.register
def _(enc: WheelEncoders, u: float, w: float, reading: EncoderReading) -> Pair:
    r, b = enc.odometry_r, enc.odometry_b
    return (0.5 * r * (reading.omega_r + reading.omega_l),
            0.5 * r * (reading.omega_r - reading.omega_l) / b)  # fmt: skip


def sense(
    sensor: Sensor,
    k: int,
    x: float,
    y: float,
    phi: float,
    u: float,
    w: float,
    enc: EncoderReading,
    noise: Array,
) -> tuple[Triple, Pair]:
    """The pose of Pc and velocity of P0 the controller sees at control step ``k``.

    The velocity from the encoders ``enc`` when there are any, else the true ``(u, w)``;
    white noise first (``noise`` is this step's ``(5,)`` draw, already scaled by the
    standard deviations), then the delay: the measurement of step ``max(k - delay, 0)``.
    """
    u, w = measured_velocity(sensor.encoders, u, w, enc)
    if sensor.noisy:
        pose_m = (x + noise[0], y + noise[1], phi + noise[2])
        v_m = (u + noise[3], w + noise[4])
    else:
        pose_m = (x, y, phi)
        v_m = (u, w)
    if sensor.delay == 0:
        return pose_m, v_m
    h = sensor.history
    ring = sensor.delay + 1
    slot = k % ring
    h[slot, 0] = pose_m[0]
    h[slot, 1] = pose_m[1]
    h[slot, 2] = pose_m[2]
    h[slot, 3] = v_m[0]
    h[slot, 4] = v_m[1]
    j = max(k - sensor.delay, 0) % ring
    return (h[j, 0], h[j, 1], h[j, 2]), (h[j, 3], h[j, 4])
