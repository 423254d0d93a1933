"""DC motors between the controller's torque command and the wheels (off by default).

The paper's wheels are ideal torque sources. A real drive is a DC motor behind a gearbox,
fed by a voltage-mode driver with current and voltage limits. Per wheel, with gear ratio
``N`` (motor turns per wheel turn), torque constant ``k_t`` (N m/A), back-EMF constant
``k_e`` (V s/rad), armature resistance ``R`` (ohm) and inductance ``L`` (H):

- **driver** (digital, at the control instants): the commanded wheel torque ``tau*`` asks
  for the current ``i* = clip(tau* / (N k_t), +-i_max)``; the driver applies
  ``V = clip(R i* + k_e N omega_hat, +-V_max)``, feeding forward the back-EMF of the
  *measured* wheel speed ``omega_hat`` (the encoders' estimate when they are on);
- **motor**: ``L di/dt = V - R i - k_e N omega`` with the *true* wheel speed ``omega``,
  ``|i| <= i_max`` (the driver's current limit); with ``L = 0`` the current follows at
  once, ``i = (V - k_e N omega) / R``; with ``L > 0`` it moves towards that value with the
  time constant ``L / R`` (exact for ``V`` and ``omega`` held over the period);
- **wheel torque** ``tau = N k_t i`` with the period's mean current, held over the control
  period like ``ctrl``.

At a constant voltage the steady state is the motor's speed-torque line
``tau = (N k_t / R) (V - k_e N omega)`` (:func:`steady_torque`), cut at ``+-N k_t i_max``.
With exact feedforward and no limit reached the motor delivers ``tau*``; the limits and a
wrong speed estimate are what it adds. Nothing here is the paper's: these are the motor
equations of any DC drive, in SI units.

:func:`motor_step` is a plain function of the motors (:class:`DCMotor`, or
:class:`NoMotor` for ideal torque sources, which returns the command unchanged, bit for bit),
their currents and floats, so the step loop runs it compiled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import singledispatch
from typing import Any, NamedTuple

from wmr_mujoco.keys import number, param


@dataclass(frozen=True)
class MotorParams:
    """One DC motor and its driver (the same for both wheels); SI units. In the module
    docstring's terms: ``R``, ``L``, ``k_t``, ``k_e``, ``N``, ``V_max``, ``i_max``."""

    resistance: float = param(
        0.5, number(0.0, lo_open=True, hi=100.0), "motor armature resistance", "ohm"
    )
    inductance: float = param(
        0.0,
        number(0.0, hi=1.0),
        "motor armature inductance ({unit}); 0 = current follows the voltage at once",
        "H",
    )
    torque_constant: float = param(
        0.05, number(0.0, lo_open=True, hi=10.0), "motor torque constant k_t", "N m/A"
    )
    back_emf_constant: float = param(
        0.05, number(0.0, lo_open=True, hi=10.0), "motor back-EMF constant k_e", "V s/rad"
    )
    gear_ratio: float = param(30.0, number(1.0, hi=1000.0), "motor turns per wheel turn, 1 to 1000")
    voltage_limit: float = param(
        24.0, number(0.0, lo_open=True, hi=1000.0), "driver supply voltage", "V"
    )
    current_limit: float = param(
        30.0, number(0.0, lo_open=True, hi=1000.0), "driver current limit", "A"
    )

    @property
    def torque_limit(self) -> float:
        """The largest wheel torque the current limit allows, ``N k_t i_max`` (N m)."""
        return self.gear_ratio * self.torque_constant * self.current_limit


class NoMotor(NamedTuple):
    """Ideal torque sources (the paper's wheels): the wheels receive the command."""


class DCMotor(NamedTuple):
    """The DC motors and their driver for the step loop (:class:`MotorParams`, SI units)."""

    resistance: float
    inductance: float
    k_t: float
    k_e: float
    gear: float
    v_max: float
    i_max: float


Pair = tuple[float, float]
Currents = tuple[float, float]
"""The motor currents ``(right, left)`` (A): the motors' memory between control periods."""


class Actuation(NamedTuple):
    """What the motors did in one control period (wheel pairs ``[right, left]``).

    Attributes:
        tau_r, tau_l: wheel torques delivered (N m), held over the period.
        volt_r, volt_l: driver voltages (V); 0 without motors.
        amp_r, amp_l: motor currents (A); 0 without motors.
    """

    tau_r: float
    tau_l: float
    volt_r: float
    volt_l: float
    amp_r: float
    amp_l: float


def make_motor(params: MotorParams | None) -> NoMotor | DCMotor:
    """The motors of ``params``; ``None``: no motors (ideal torque sources)."""
    if params is None:
        return NoMotor()
    p = params
    return DCMotor(
        p.resistance,
        p.inductance,
        p.torque_constant,
        p.back_emf_constant,
        p.gear_ratio,
        p.voltage_limit,
        p.current_limit,
    )


def clip(x: float, limit: float) -> float:
    """``x`` limited to ``[-limit, limit]``."""
    return max(-limit, min(limit, x))


def driver_voltage(m: DCMotor, tau_cmd: float, omega_hat: float) -> float:
    """The driver's voltage (V) for the wheel torque ``tau_cmd`` (N m) at the measured wheel
    speed ``omega_hat`` (rad/s): current demand clipped, back-EMF fed forward, supply clipped."""
    i_cmd = clip(tau_cmd / (m.gear * m.k_t), m.i_max)
    return clip(m.resistance * i_cmd + m.k_e * m.gear * omega_hat, m.v_max)


def motor_current(
    m: DCMotor, i: float, volt: float, omega: float, dt: float
) -> tuple[float, float]:
    """``(current after dt, mean current over dt)`` (A) at the voltage ``volt`` (V) and true
    wheel speed ``omega`` (rad/s), from ``i`` (A): ``L di/dt = V - R i - k_e N omega`` solved
    exactly over ``dt`` (s) (at once for ``L = 0``), then the driver's current limit."""
    target = (volt - m.k_e * m.gear * omega) / m.resistance
    if m.inductance <= 0.0:
        i = clip(target, m.i_max)
        return i, i
    tau = m.inductance / m.resistance
    decay = math.exp(-dt / tau)
    end = target + (i - target) * decay
    mean = target + (i - target) * tau / dt * (1.0 - decay)
    return clip(end, m.i_max), clip(mean, m.i_max)


def steady_torque(params: MotorParams, volt: float, omega: float) -> float:
    """The steady-state wheel torque (N m) at voltage ``volt`` (V) and wheel speed ``omega``
    (rad/s): the speed-torque line ``(N k_t / R) (V - k_e N omega)``, cut at the current
    limit."""
    p = params
    i = (volt - p.back_emf_constant * p.gear_ratio * omega) / p.resistance
    return p.gear_ratio * p.torque_constant * clip(i, p.current_limit)


@singledispatch
def motor_step(
    m: Any, current: Currents, tau: Pair, omega_hat: Pair, omega: Pair, dt: float
) -> tuple[Actuation, Currents]:
    """One control period of ``dt`` (s): the commanded wheel torques ``tau`` (N m) through
    the driver (measured wheel speeds ``omega_hat``) and the motors (true speeds ``omega``,
    rad/s; pairs ``[right, left]``) to the wheel torques delivered, and the currents after
    the period."""
    raise TypeError(f"not motors: {type(m).__name__}")


@motor_step.register
def ideal_motor_step(
    m: NoMotor, current: Currents, tau: Pair, omega_hat: Pair, omega: Pair, dt: float
) -> tuple[Actuation, Currents]:
    """:func:`motor_step` without motors: the command itself, unchanged."""
    return Actuation(tau[0], tau[1], 0.0, 0.0, 0.0, 0.0), current


@motor_step.register
def dc_motor_step(
    m: DCMotor, current: Currents, tau: Pair, omega_hat: Pair, omega: Pair, dt: float
) -> tuple[Actuation, Currents]:
    """:func:`motor_step` of the DC motors."""
    v_r = driver_voltage(m, tau[0], omega_hat[0])
    v_l = driver_voltage(m, tau[1], omega_hat[1])
    end_r, i_r = motor_current(m, current[0], v_r, omega[0], dt)
    end_l, i_l = motor_current(m, current[1], v_l, omega[1], dt)
    k = m.gear * m.k_t
    return Actuation(k * i_r, k * i_l, v_r, v_l, i_r, i_l), (end_r, end_l)


__all__ = [
    "Actuation",
    "Currents",
    "DCMotor",
    "MotorParams",
    "NoMotor",
    "clip",
    "driver_voltage",
    "make_motor",
    "motor_current",
    "motor_step",
    "steady_torque",
]
