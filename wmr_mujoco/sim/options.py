"""Options of one run: durations, steps, initial state, divergence bounds, sensor model."""

from __future__ import annotations

import math
from dataclasses import dataclass

from wmr_mujoco.keys import NON_NEGATIVE, POSITIVE, SEED, integer, number, param, section, vector
from wmr_mujoco.plant.motor import MotorParams

Pair = tuple[float, float]
Triple = tuple[float, float, float]


@dataclass(frozen=True)
class SensorOptions:
    """Measurement model (scenario section ``sim.sensor``). Noise is white Gaussian, seeded
    by ``sim.seed``; the encoders' odometry (``wmr_mujoco.sim.sensor``) assumes the
    controller's nominal wheels.

    Attributes:
        odometry_r, odometry_b: wheel radius and half axle (m) the encoders' odometry
            assumes (the controller's nominal values, not keys of their own).
    """

    pose_noise: Triple = param(
        (0.0, 0.0, 0.0), vector(3, 0.0), "std of measured (x, y, phi)", "m, m, rad"
    )
    velocity_noise: Pair = param((0.0, 0.0), vector(2, 0.0), "std of measured (u, w)", "m/s, rad/s")
    delay: float = param(
        0.0, NON_NEGATIVE, "measurement delay ({unit}), whole multiple of sim.control_dt", "s"
    )
    encoder_cpr: int = param(
        0,
        integer(0, hi=2**24),
        "wheel encoder counts per revolution; 0 = velocity measured directly; "
        "odometry uses controller.nominal.r and .b",
    )
    odometry_r: float = 0.15
    odometry_b: float = 0.75

    @property
    def noisy(self) -> bool:
        """Whether any noise is added."""
        return any(self.pose_noise) or any(self.velocity_noise)

    @property
    def noise_std(self) -> tuple[float, ...]:
        """The standard deviations of the measured ``(x, y, phi, u, w)``."""
        return (*self.pose_noise, *self.velocity_noise)

    def delay_steps(self, control_dt: float) -> int:
        """The delay in control periods of ``control_dt`` (s); ``ValueError`` unless a whole
        number."""
        if self.delay <= 0:
            return 0
        return whole_multiple(self.delay, control_dt, "sim.sensor.delay", "sim.control_dt")


@dataclass(frozen=True)
class SimOptions:
    """Options of one run (scenario section ``sim``; the initial state is
    ``docs/modelling.md#initial-conditions``).

    Attributes:
        motor: DC motors between the controller and the wheels; ``None``: ideal torques
            (the scenario's ``motor`` section, not keys of ``sim``).
    """

    duration: float = param(60.0, POSITIVE, "simulated time", "s")
    dt: float = param(1e-3, number(1e-6, hi=0.1), "physics step ({unit}), 1 us to 0.1 s", "s")
    control_dt: float = param(
        1e-3, POSITIVE, "control period ({unit}), a whole multiple of sim.dt", "s"
    )
    pose0: Triple = param(
        (0.0, 0.0, 0.0), vector(3, broadcast=False), "initial pose of Pc (x, y, phi)", "m, m, rad"
    )
    v0: Pair = param(
        (0.0, 0.0), vector(2, broadcast=False), "initial velocity (u, w) of P0", "m/s, rad/s"
    )
    max_position_error: float = param(5.0, POSITIVE, "divergence bound on the position error", "m")
    max_torque: float = param(1.0e4, POSITIVE, "divergence bound on |tau|", "N m")
    seed: int = param(0, SEED, "seed of everything random in the run, 0 to 2^63 - 1")
    sensor: SensorOptions = section(SensorOptions)
    motor: MotorParams | None = None

    def substeps(self) -> int:
        """Physics steps per control period; ``ValueError`` unless a whole number."""
        return whole_multiple(self.control_dt, self.dt, "sim.control_dt", "sim.dt")

    def n_steps(self) -> int:
        """Number of control periods in ``duration``."""
        return whole_multiple(self.duration, self.control_dt, "sim.duration", "sim.control_dt")

    def delay_steps(self) -> int:
        """The sensor delay in control periods; ``ValueError`` unless a whole number."""
        return self.sensor.delay_steps(self.control_dt)


def whole_multiple(value: float, unit: float, name: str, unit_name: str) -> int:
    """``value / unit`` when it is a whole number (to 1e-9 relative), else ``ValueError``."""
    if not (unit > 0 and math.isfinite(unit)):
        raise ValueError(f"{unit_name} must be a positive number, got {unit!r}")
    n = round(value / unit)
    if n < 1 or abs(n * unit - value) > 1e-9 * max(abs(value), unit):
        raise ValueError(
            f"{name} = {value!r} must be a whole, positive multiple of {unit_name} = {unit!r}"
        )
    return int(n)
