"""Options of one run: durations, steps, initial state, divergence bounds, sensor model."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from wmr_mujoco.plant.motor import MotorParams

Pair = tuple[float, float]
Triple = tuple[float, float, float]


@dataclass(frozen=True)
class SensorOptions:
    """Measurement model. Noise is white Gaussian, seeded; delay is in seconds.

    Attributes:
        pose_noise: standard deviation of the measured ``(x, y, phi)`` (m, m, rad).
        velocity_noise: standard deviation of the measured ``(u, w)`` (m/s, rad/s).
        delay: measurement delay (s), a whole number of control periods.
        encoder_cpr: wheel encoder counts per revolution; 0: the velocity is measured
            directly (``wmr_mujoco.sim.sensor``).
        odometry_r, odometry_b: wheel radius and half axle (m) the encoders' odometry
            assumes (the controller's nominal values).
    """

    pose_noise: Triple = (0.0, 0.0, 0.0)
    velocity_noise: Pair = (0.0, 0.0)
    delay: float = 0.0
    encoder_cpr: int = 0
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
    """Options of one run.

    Attributes:
        duration: simulated time (s).
        dt: physics step (s).
        control_dt: control period (s), a whole number of physics steps.
        pose0: initial pose of Pc ``(x, y, phi)`` (``docs/modelling.md#initial-conditions``).
        v0: initial ``(u, w)``.
        max_position_error: divergence bound on the distance to the reference (m).
        max_torque: divergence bound on ``|tau|`` (N m).
        seed: seed of the sensor noise (and of anything else random in the run).
        sensor: measurement model.
        motor: DC motors between the controller and the wheels; ``None``: ideal torques.
    """

    duration: float = 60.0
    dt: float = 1e-3
    control_dt: float = 1e-3
    pose0: Triple = (0.0, 0.0, 0.0)
    v0: Pair = (0.0, 0.0)
    max_position_error: float = 5.0
    max_torque: float = 1.0e4
    seed: int = 0
    sensor: SensorOptions = field(default_factory=SensorOptions)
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
