"""MuJoCo's own DC motors and sensor delays for the robot's MJCF (off by default).

The step loop drives the wheels through ideal torque actuators (``<motor>``) and, with the
scenario section ``motor``, through the hand-written DC motor of
:mod:`wmr_mujoco.plant.motor`; it measures the state from ``qpos``/``qvel`` and delays the
measurements itself (:mod:`wmr_mujoco.sim.sensor`). MuJoCo 4 has both natively:

- :func:`with_native_motors`: the wheel actuators ``motor_right``, ``motor_left`` as
  ``<dcmotor>`` actuators with the motor and driver of a ``motor`` section, seen at the
  wheel (``gear`` 1, the gear ratio folded into the constants: torque and back-EMF
  constants ``N k_t``, ``N k_e``), so that ``ctrl`` stays the commanded wheel torque (N m).
  ``input="ff"`` makes MuJoCo's on-board driver what :func:`~wmr_mujoco.plant.motor.
  driver_voltage` is: it applies ``v = (R / K) tau* + K omega``, clipped at the supply
  (``controller`` ``Vmax``), where ``K = N sqrt(k_t k_e)``; the armature current follows
  ``L di/dt = v - R i - K omega`` (an activation state when ``L > 0``, else algebraic) and
  the torque ``K i`` is cut at ``K i_max`` (``saturation``, the current limit).
- :func:`with_sensors`: the measurements of the sensor model as MuJoCo sensors (Pc's
  position, the chassis's orientation, P0's velocity and angular velocity, the wheels'
  angles and speeds), read ``delay`` seconds late from MuJoCo's history buffers.

What they model differently from the hand-written parts is measured by
``scripts/native_motor.py`` (``docs/mujoco.md#native-dc-motor-and-delay``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Protocol

SENSORS: tuple[tuple[str, str, dict[str, str]], ...] = (
    ("Pc_pos", "framepos", {"objtype": "site", "objname": "Pc"}),
    ("chassis_quat", "framequat", {"objtype": "body", "objname": "chassis"}),
    ("P0_velocity", "velocimeter", {"site": "P0"}),
    ("P0_gyro", "gyro", {"site": "P0"}),
    ("wheel_right_angle", "jointpos", {"joint": "wheel_right"}),
    ("wheel_left_angle", "jointpos", {"joint": "wheel_left"}),
    ("wheel_right_speed", "jointvel", {"joint": "wheel_right"}),
    ("wheel_left_speed", "jointvel", {"joint": "wheel_left"}),
)
"""``(name, MJCF sensor, attributes)`` of :func:`with_sensors`: position of Pc (world),
quaternion of the chassis (world), velocity and angular velocity of P0 (chassis frame),
hinge angles and speeds of the wheels."""


class DcMotor(Protocol):
    """A DC motor and its driver, per wheel, SI units (as a scenario's ``motor`` section,
    :class:`wmr_mujoco.plant.motor.MotorParams`)."""

    @property
    def resistance(self) -> float: ...
    @property
    def inductance(self) -> float: ...
    @property
    def torque_constant(self) -> float: ...
    @property
    def back_emf_constant(self) -> float: ...
    @property
    def gear_ratio(self) -> float: ...
    @property
    def voltage_limit(self) -> float: ...
    @property
    def current_limit(self) -> float: ...


def _num(x: float) -> str:
    return repr(float(x))


def dcmotor_attributes(motor: DcMotor) -> dict[str, str]:
    """The ``<dcmotor>`` attributes of one wheel's motor, seen at the wheel (module
    docstring)."""
    n = motor.gear_ratio
    return {
        "resistance": _num(motor.resistance),
        "motorconst": f"{_num(n * motor.torque_constant)} {_num(n * motor.back_emf_constant)}",
        "inductance": f"{_num(motor.inductance)} 0",
        "saturation": f"0 {_num(motor.current_limit)} 0",
        "input": "ff",
        "controller": f"0 0 0 0 0 {_num(motor.voltage_limit)}",
    }


def with_native_motors(xml: str, motor: DcMotor) -> str:
    """``xml`` (the builder's MJCF) with its wheel actuators as MuJoCo ``dcmotor``s."""
    root = ET.fromstring(xml)
    actuators = root.find("actuator")
    assert actuators is not None
    for i, old in enumerate(list(actuators)):
        name = old.get("name", "")
        if old.tag != "motor" or name not in ("motor_right", "motor_left"):
            continue
        new = ET.Element("dcmotor", {"name": name, "joint": old.get("joint", "")})
        new.attrib.update(dcmotor_attributes(motor))
        actuators.remove(old)
        actuators.insert(i, new)
    return ET.tostring(root, encoding="unicode")


def with_sensors(xml: str, delay: float, timestep: float) -> str:
    """``xml`` with the sensors of :data:`SENSORS`, each read ``delay`` (s, a whole number
    of ``timestep``) late from a history buffer of ``delay / timestep`` samples (none for 0).

    Raises:
        ValueError: a delay that is negative or not a whole number of steps.
    """
    steps = delay / timestep
    if delay < 0 or not math.isclose(steps, round(steps), rel_tol=0, abs_tol=1e-9):
        raise ValueError(f"sensor delay {delay!r} s is not a whole number >= 0 of {timestep} s")
    root = ET.fromstring(xml)
    sensors = root.find("sensor")
    if sensors is None:
        sensors = ET.SubElement(root, "sensor")
    for name, kind, attrs in SENSORS:
        el = ET.SubElement(sensors, kind, {"name": name, **attrs})
        if round(steps) > 0:
            el.set("nsample", str(round(steps)))
            el.set("delay", _num(delay))
    return ET.tostring(root, encoding="unicode")


__all__ = ["SENSORS", "DcMotor", "dcmotor_attributes", "with_native_motors", "with_sensors"]
