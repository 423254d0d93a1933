"""What the step loop reads and drives of each plant: :class:`MujocoArrays`,
:class:`AnalyticArrays`, the :class:`Reading` they give and the :class:`PlantMemory` the loop
carries."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.laws.dynamics import Coefficients

Array = NDArray[np.float64]


class Reading(NamedTuple):
    """What the step loop reads of a plant each control period (SI units).

    Attributes:
        x, y, phi: pose of Pc; ``phi`` unwrapped (continuous) (m, m, rad).
        u, w: forward speed of P0 and yaw rate (m/s, rad/s).
        slip: lateral slip velocity of P0 (m/s), the residual of the nonholonomic
            constraint of eq. 1; 0 on the analytic plant.
        wheel_angle_r, wheel_angle_l: wheel hinge angles (rad).
        wheel_speed_r, wheel_speed_l: wheel hinge speeds (rad/s).
        slip_ratio_r, slip_ratio_l: longitudinal slip ratio of each wheel (1),
            ``(r Omega - v_x) / max(|r Omega|, |v_x|, V_EPS)``; 0 on the analytic plant.
        slip_velocity_r, slip_velocity_l: longitudinal slip velocity ``r Omega - v_x`` (m/s).
        slip_lateral: velocity of the wheels' contact points along the axle (m/s).
        m_true, I_true, d_true: the robot's mass (kg), yaw inertia about P0 (kg m^2) and
            the distance from P0 forward to the centre of mass of chassis and payload (m),
            as they are now (a payload changes them).
        payload_x, payload_y, payload_z, payload_yaw: the payload's centre (m, world) and
            yaw (rad); zeros without a payload body (the analytic plant has none).
        z, roll, pitch: height of P0 above z = 0 (m) and the chassis's roll and pitch (rad,
            Z-Y-X angles): on uneven ground the chassis tilts; ``(r, 0, 0)`` analytic.
    """

    x: float
    y: float
    phi: float
    u: float
    w: float
    slip: float
    wheel_angle_r: float
    wheel_angle_l: float
    wheel_speed_r: float
    wheel_speed_l: float
    slip_ratio_r: float
    slip_ratio_l: float
    slip_velocity_r: float
    slip_velocity_l: float
    slip_lateral: float
    m_true: float
    I_true: float
    d_true: float
    payload_x: float
    payload_y: float
    payload_z: float
    payload_yaw: float
    z: float
    roll: float
    pitch: float


V_EPS = 0.01
"""Speed (m/s) below which the slip ratio's denominator stops shrinking: at rest the ratio
would be 0/0; below this speed the slip velocity is the meaningful number."""


class PlantMemory(NamedTuple):
    """What the step loop carries of a plant from one control period to the next.

    Attributes:
        heading: the last unwrapped heading read (rad): the next reading continues it.
        attached: whether the payload is still welded to (fixed mode) or carried by
            (analytic) the robot; it turns false at the release.
    """

    heading: float
    attached: bool


class NoPayload(NamedTuple):
    """A robot without payload.

    Attributes:
        robot: ``(m, I, m_c, d)`` of the robot (kg, kg m^2, kg, m).
        release_time: never (s): there is nothing to release.
    """

    robot: tuple[float, float, float, float]
    release_time: float = math.inf


class Chassis(NamedTuple):
    """The chassis frame at P0 in the world: its origin ``p`` and its heading and axle axes
    ``h`` and ``l`` (the first two columns of its rotation matrix)."""

    px: float
    py: float
    pz: float
    hx: float
    hy: float
    hz: float
    lx: float
    ly: float
    lz: float


class MujocoPayload(NamedTuple):
    """A payload body of the MuJoCo robot (:mod:`wmr_mujoco.model.payload`).

    Attributes:
        slide: whether it slides on the deck (else it is welded until released).
        release_time: when the weld is switched off (s); ``inf``: never.
        qpos: address of its free joint in ``qpos``.
        mass, yaw_inertia: its mass (kg) and yaw inertia about its centre (kg m^2).
        half_height: half its height (m).
        deck: ``(rear x, front x, half-width, top z)`` of the deck in the chassis frame (m).
        robot: ``(m, I, m_c, d)`` of the robot without payload (kg, kg m^2, kg, m).
    """

    slide: bool
    release_time: float
    qpos: int
    mass: float
    yaw_inertia: float
    half_height: float
    deck: tuple[float, float, float, float]
    robot: tuple[float, float, float, float]


class AnalyticPayload(NamedTuple):
    """A payload the analytic robot carries rigidly until its release.

    Attributes:
        release_time: when it is released (s); ``inf``: never.
        carried, released: the robot's true ``(m, I, d)`` with the payload and after its
            release (kg, kg m^2, m).
    """

    release_time: float
    carried: tuple[float, float, float]
    released: tuple[float, float, float]


class MujocoAddresses(NamedTuple):
    """Where the robot's joints and motors are in ``MjData``'s arrays."""

    qpos_root: int
    """The free joint's first ``qpos`` entry (position of P0, then the quaternion)."""
    qvel_root: int
    """The free joint's first ``qvel`` entry (linear velocity, then angular velocity)."""
    qpos_wheel_right: int
    qpos_wheel_left: int
    dof_wheel_right: int
    """The wheel hinges' ``qvel`` and ``qfrc_applied`` entries."""
    dof_wheel_left: int
    ctrl_right: int
    """The wheel motors' ``ctrl`` entries."""
    ctrl_left: int


class MujocoArrays(NamedTuple):
    """What the step loop needs of the MuJoCo robot: views of ``MjData``'s arrays and the
    robot's geometry (SI units).

    Attributes:
        model_ptr, data_ptr: addresses of ``mjModel`` and ``mjData`` (MuJoCo's C ``mj_step``).
        qpos, qvel, ctrl, qfrc_applied: views of ``MjData``'s arrays.
        warning: view of ``MjData.warning.number`` (counts of each MuJoCo warning).
        eq_active: view of ``MjData.eq_active`` (the payload's weld is entry 0).
        at: where the joints and motors are in those arrays.
        d: the plant's CoM offset (m): Pc is ``d`` ahead of P0.
        r, b: wheel radius and half the axle length of the plant (m).
        payload: :class:`NoPayload` or :class:`MujocoPayload`.
    """

    model_ptr: int
    data_ptr: int
    qpos: Array
    qvel: Array
    ctrl: Array
    qfrc_applied: Array
    warning: NDArray[np.int32]
    eq_active: NDArray[np.bool_]
    at: MujocoAddresses
    d: float
    r: float
    b: float
    payload: Any


class AnalyticArrays(NamedTuple):
    """What the step loop needs of the analytic plant (SI units).

    Attributes:
        x: ``(7,)`` its state: pose of Pc, ``(u, w)`` of P0, wheel angles.
        inputs: ``(2,)`` the total wheel torques held over the step (N m).
        coef: its dynamic model (eq. 2), with the payload if any.
        coef_released: the model once the payload is released.
        d: its CoM offset (m).
        payload: :class:`NoPayload` or :class:`AnalyticPayload`.
    """

    x: Array
    inputs: Array
    coef: Coefficients
    coef_released: Coefficients
    d: float
    payload: Any
