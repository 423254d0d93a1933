"""Analytic model of the robot: kinematics (eq. 1) and dynamics (eqs. 2-3, 16-17).

Pure numpy, no MuJoCo. The state of the analytic plant is ``x = (x, y, phi, u, w)``:
the pose of the centre of mass Pc and the velocities ``v = (u, w)`` of P0 (forward speed
and yaw rate). Every function broadcasts over leading dimensions, so a batch of robots is
a stacked array: ``x`` has shape ``(..., 5)``, ``v`` and ``tau`` ``(..., 2)``.

Three dynamic models (``printed``, ``physical``, ``physical_wheels``) are defined by
:meth:`wmr_mujoco.params.RobotParams.M` and :meth:`~wmr_mujoco.params.RobotParams.coriolis_coeff`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wmr_mujoco._jit import jitable
from wmr_mujoco.params import DynamicModel, RobotParams

Array = NDArray[np.float64]


def kinematics(q: ArrayLike, v: ArrayLike, d: float) -> Array:
    """Eq. 1: ``q' = S1(q) v`` for the pose ``q = (x, y, phi)`` of Pc.

    Shapes: ``q`` ``(..., 3)``, ``v`` ``(..., 2)``, result ``(..., 3)``.

    ``x' = u cos(phi) - d w sin(phi)``, ``y' = u sin(phi) + d w cos(phi)``, ``phi' = w``.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    phi, u, w = q[..., 2], v[..., 0], v[..., 1]
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([u * c - d * w * s, u * s + d * w * c, w], axis=-1)


def coriolis_force(v: ArrayLike, params: RobotParams, model: DynamicModel) -> Array:
    """``C_v(q, q') v`` of eq. 2, shape ``(..., 2)``: ``m_c d [-w^2, u w]`` (0 if ``printed``)."""
    v = np.asarray(v, dtype=float)
    c = params.coriolis_coeff(model)
    u, w = v[..., 0], v[..., 1]
    return np.stack([-c * w * w, c * u * w], axis=-1)


def acceleration(
    v: ArrayLike,
    tau: ArrayLike,
    tau_d: ArrayLike,
    params: RobotParams,
    model: DynamicModel = "physical_wheels",
) -> Array:
    """Eq. 2 solved for ``v'``: ``v' = M^{-1} (B (tau + tau_d) - C(v) v)``, shape ``(..., 2)``.

    With ``C = 0`` and ``tau_d = 0`` this is eq. 3, ``v' = E1 tau``.
    """
    M = params.M(model)
    B = params.B()
    force = (np.asarray(tau, dtype=float) + np.asarray(tau_d, dtype=float)) @ B.T
    force = force - coriolis_force(v, params, model)
    return np.asarray(force / np.diag(M), dtype=np.float64)  # M is diagonal in every model


def inverse_dynamics(
    v: ArrayLike,
    v_dot: ArrayLike,
    params: RobotParams,
    model: DynamicModel = "physical_wheels",
) -> Array:
    """Eq. 2 solved for the wheel torques: ``tau = B^{-1} (M v' + C(v) v)``, shape ``(..., 2)``."""
    M = params.M(model)
    generalized = np.asarray(v_dot, dtype=float) * np.diag(M) + coriolis_force(v, params, model)
    tau = np.linalg.solve(params.B(), generalized[..., None])[..., 0]
    return np.asarray(tau, dtype=np.float64)


def uncertainty(
    tau: ArrayLike,
    tau_d: ArrayLike,
    plant: RobotParams,
    nominal: RobotParams,
    model: DynamicModel = "physical_wheels",
) -> Array:
    """Eq. 17: ``delta = Delta E1 (tau + tau_d)`` with ``Delta E1 = E1(plant) - E1(nominal)``.

    Eq. 16 then reads ``v' = E1 tau + E1 tau_d + delta`` (C = 0 in the paper's form).
    """
    delta_e1 = plant.E1(model) - nominal.E1(model)
    return (np.asarray(tau, dtype=float) + np.asarray(tau_d, dtype=float)) @ delta_e1.T


def state_derivative(
    x: ArrayLike,
    tau: ArrayLike,
    tau_d: ArrayLike,
    params: RobotParams,
    model: DynamicModel = "physical_wheels",
) -> Array:
    """``x' = f(x, tau, tau_d)`` for ``x = (x, y, phi, u, w)``: eqs. 1 and 2, shape ``(..., 5)``."""
    x = np.asarray(x, dtype=float)
    q, v = x[..., :3], x[..., 3:]
    return np.concatenate(
        [kinematics(q, v, params.d), acceleration(v, tau, tau_d, params, model)], axis=-1
    )


def rk4_step(
    x: ArrayLike,
    tau: ArrayLike,
    tau_d: ArrayLike,
    dt: float,
    params: RobotParams,
    model: DynamicModel = "physical_wheels",
) -> Array:
    """One classic Runge-Kutta 4 step of length ``dt`` (s) with ``tau``, ``tau_d`` held (ZOH).

    Holding the inputs over the step is what MuJoCo does with ``ctrl`` and ``qfrc_applied``.
    """
    x = np.asarray(x, dtype=float)
    k1 = state_derivative(x, tau, tau_d, params, model)
    k2 = state_derivative(x + 0.5 * dt * k1, tau, tau_d, params, model)
    k3 = state_derivative(x + 0.5 * dt * k2, tau, tau_d, params, model)
    k4 = state_derivative(x + dt * k3, tau, tau_d, params, model)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def kinetic_energy(x: ArrayLike, params: RobotParams, model: DynamicModel) -> Array:
    """``T = 1/2 v^T M v`` (J), shape ``(...)``. ``C`` does no work: ``v^T C(v) v = 0``."""
    v = np.asarray(x, dtype=float)[..., 3:]
    return 0.5 * np.sum(v * v * np.diag(params.M(model)), axis=-1)


def input_power(v: ArrayLike, tau: ArrayLike, params: RobotParams) -> Array:
    """Power of the wheel torques, ``v^T B tau`` (W), shape ``(...)``."""
    return np.sum(np.asarray(v, dtype=float) * (np.asarray(tau, dtype=float) @ params.B().T), -1)


def lateral_slip(q: ArrayLike, q_dot: ArrayLike, d: float) -> Array:
    """Velocity of P0 across the heading (m/s), zero when the rolling constraint holds.

    P0 = Pc - d (cos phi, sin phi), so its lateral velocity is
    ``-x' sin(phi) + y' cos(phi) - d phi'``.
    """
    q = np.asarray(q, dtype=float)
    q_dot = np.asarray(q_dot, dtype=float)
    phi = q[..., 2]
    return -q_dot[..., 0] * np.sin(phi) + q_dot[..., 1] * np.cos(phi) - d * q_dot[..., 2]


@dataclass(frozen=True)
class Trajectory:
    """Result of :func:`simulate`.

    Attributes:
        time: ``(n + 1,)`` sample times (s).
        states: ``(n + 1, 5)`` states ``(x, y, phi, u, w)``.
        torques: ``(n, 2)`` wheel torques held over each step (N m).
        disturbances: ``(n, 2)`` disturbance torques held over each step (N m).
    """

    time: Array
    states: Array
    torques: Array
    disturbances: Array


TorqueFn = Callable[[float, Array], ArrayLike]
DisturbanceFn = Callable[[float], ArrayLike]


def simulate(
    x0: ArrayLike,
    torque: TorqueFn,
    dt: float,
    n_steps: int,
    params: RobotParams,
    model: DynamicModel = "physical_wheels",
    *,
    disturbance: DisturbanceFn | None = None,
) -> Trajectory:
    """Integrate the analytic plant for ``n_steps`` fixed RK4 steps of ``dt`` seconds.

    ``torque(t, x)`` and ``disturbance(t)`` are sampled at the start of each step and held.
    """
    x = np.asarray(x0, dtype=float).copy()
    states = np.empty((n_steps + 1, 5))
    taus = np.empty((n_steps, 2))
    dists = np.zeros((n_steps, 2))
    states[0] = x
    for k in range(n_steps):
        t = k * dt
        taus[k] = torque(t, x)
        if disturbance is not None:
            dists[k] = disturbance(t)
        x = rk4_step(x, taus[k], dists[k], dt, params, model)
        states[k + 1] = x
    return Trajectory(np.arange(n_steps + 1, dtype=np.float64) * dt, states, taus, dists)


Coefficients = tuple[float, float, float, float, float]
"""``(m11, m22, c, b, r)`` of one robot's model (:meth:`ScalarModel.coefficients`)."""


@jitable
def model_acceleration(
    coef: Coefficients, u: float, w: float, tau_r: float, tau_l: float
) -> tuple[float, float]:
    """Eq. 2 solved for ``v' = M^{-1} (B tau - C(v) v)``, total wheel torques ``tau`` (N m)."""
    m11, m22, c, b, r = coef
    return ((tau_r + tau_l) / r + c * w * w) / m11, (b * (tau_r - tau_l) / r - c * u * w) / m22


@jitable
def model_torque(
    coef: Coefficients, u: float, w: float, du: float, dw: float
) -> tuple[float, float]:
    """Eq. 2 solved for ``tau = B^{-1} (M v' + C(v) v)``: the torques giving acceleration ``v'``."""
    m11, m22, c, b, r = coef
    f = m11 * du - c * w * w
    n = m22 * dw + c * u * w
    h = 0.5 * r
    return h * (f + n / b), h * (f - n / b)


@jitable
def model_torque_of_acceleration(coef: Coefficients, du: float, dw: float) -> tuple[float, float]:
    """``E1^{-1} a = B^{-1} M a`` (eq. 3 inverted, no Coriolis term), N m."""
    m11, m22, _, b, r = coef
    h = 0.5 * r
    f, n = m11 * du, m22 * dw
    return h * (f + n / b), h * (f - n / b)


@jitable
def model_e1(coef: Coefficients, tau_r: float, tau_l: float) -> tuple[float, float]:
    """``E1 tau = M^{-1} B tau`` of eq. 3 (m/s^2, rad/s^2)."""
    m11, m22, _, b, r = coef
    return (tau_r + tau_l) / (r * m11), b * (tau_r - tau_l) / (r * m22)


@jitable
def model_e1_transpose(coef: Coefficients, s1: float, s2: float) -> tuple[float, float]:
    """``E1^T s = B^T M^{-1} s`` (used by eq. 23)."""
    m11, m22, _, b, r = coef
    a, bb = s1 / m11, b * s2 / m22
    return (a + bb) / r, (a - bb) / r


@jitable
def model_derivative(
    coef: Coefficients, d: float, phi: float, u: float, w: float, tau_r: float, tau_l: float
) -> tuple[float, float, float, float, float]:
    """``x' = (x', y', phi', u', w')`` of one robot: eq. 1 (Pc at offset ``d``) and eq. 2."""
    c, s = math.cos(phi), math.sin(phi)
    du, dw = model_acceleration(coef, u, w, tau_r, tau_l)
    return u * c - d * w * s, u * s + d * w * c, w, du, dw


@jitable
def analytic_step(
    coef: Coefficients,
    d: float,
    h: float,
    x0: tuple[float, float, float, float, float],
    wheel: tuple[float, float],
    tau_r: float,
    tau_l: float,
) -> tuple[tuple[float, float, float, float, float], tuple[float, float]]:
    """The analytic plant one step of ``h`` s later: classic RK4 on :func:`model_derivative`,
    total torques held; the wheel angles (display only) advanced by rolling without slip."""
    k1 = model_derivative(coef, d, x0[2], x0[3], x0[4], tau_r, tau_l)
    x1 = (
        x0[0] + 0.5 * h * k1[0], x0[1] + 0.5 * h * k1[1], x0[2] + 0.5 * h * k1[2],
        x0[3] + 0.5 * h * k1[3], x0[4] + 0.5 * h * k1[4],
    )  # fmt: skip
    k2 = model_derivative(coef, d, x1[2], x1[3], x1[4], tau_r, tau_l)
    x2 = (
        x0[0] + 0.5 * h * k2[0], x0[1] + 0.5 * h * k2[1], x0[2] + 0.5 * h * k2[2],
        x0[3] + 0.5 * h * k2[3], x0[4] + 0.5 * h * k2[4],
    )  # fmt: skip
    k3 = model_derivative(coef, d, x2[2], x2[3], x2[4], tau_r, tau_l)
    x3 = (
        x0[0] + h * k3[0], x0[1] + h * k3[1], x0[2] + h * k3[2],
        x0[3] + h * k3[3], x0[4] + h * k3[4],
    )  # fmt: skip
    k4 = model_derivative(coef, d, x3[2], x3[3], x3[4], tau_r, tau_l)
    x = (
        x0[0] + h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
        x0[1] + h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
        x0[2] + h / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]),
        x0[3] + h / 6.0 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]),
        x0[4] + h / 6.0 * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4]),
    )
    u, w = 0.5 * (x0[3] + x[3]), 0.5 * (x0[4] + x[4])
    b, r = coef[3], coef[4]
    return x, (wheel[0] + h * (u + b * w) / r, wheel[1] + h * (u - b * w) / r)


class ScalarModel:
    """Eq. 2 for one robot on plain floats: the per-step path of controllers and plants.

    The same equation as :func:`acceleration` and :func:`inverse_dynamics`, specialised to
    one robot so that a control step does not pay numpy's per-call overhead on 2-vectors
    (a test checks the two forms agree). ``M`` is diagonal in every model and
    ``B^{-1} = (r/2) [[1, 1/b], [1, -1/b]]``.

    :meth:`stack` builds the same model for many robots at once: its coefficients are then
    arrays of shape ``(B,)`` and every method works unchanged on ``(B,)`` arrays (the
    lockstep batch engine, :mod:`wmr_mujoco.lockstep`; :meth:`derivative` needs floats).

    Args:
        params: the parameters the model believes (a plant's true ones, or a controller's
            nominal ones).
        model: which of the three dynamic models.
    """

    __slots__ = ("b", "c", "d", "m11", "m22", "model", "params", "r")

    def __init__(self, params: RobotParams, model: DynamicModel = "physical_wheels") -> None:
        M = params.M(model)
        self.params = params
        self.model: DynamicModel = model
        self.m11 = float(M[0, 0])
        self.m22 = float(M[1, 1])
        self.c = params.coriolis_coeff(model)
        self.b = params.b
        self.r = params.r
        self.d = params.d

    @classmethod
    def stack(cls, params: Sequence[RobotParams], model: DynamicModel = "physical_wheels") -> Any:
        """One model of ``B = len(params)`` robots: coefficients are ``(B,)`` arrays.

        Typed ``Any``: the methods are annotated for floats and run unchanged on arrays.
        ``params`` of the result is the first robot's (the others differ only in numbers).
        """
        if not params:
            raise ValueError("ScalarModel.stack needs at least one RobotParams")
        each = [cls(p, model) for p in params]
        out = cls(params[0], model)
        for name in ("m11", "m22", "c", "b", "r", "d"):
            setattr(out, name, np.array([getattr(m, name) for m in each], dtype=np.float64))
        return out

    def coefficients(self) -> Coefficients:
        """``(m11, m22, c, b, r)``: what the pure model functions above take."""
        return (self.m11, self.m22, self.c, self.b, self.r)

    def acceleration(self, u: float, w: float, tau_r: float, tau_l: float) -> tuple[float, float]:
        """``v' = M^{-1} (B tau - C(v) v)`` for total wheel torques ``tau`` (N m)."""
        return model_acceleration(self.coefficients(), u, w, tau_r, tau_l)

    def torque(self, u: float, w: float, du: float, dw: float) -> tuple[float, float]:
        """``tau = B^{-1} (M v' + C(v) v)``: the wheel torques giving acceleration ``v'``."""
        return model_torque(self.coefficients(), u, w, du, dw)

    def torque_of_acceleration(self, du: float, dw: float) -> tuple[float, float]:
        """``E1^{-1} a = B^{-1} M a`` (eq. 3 inverted, no Coriolis term), N m."""
        return model_torque_of_acceleration(self.coefficients(), du, dw)

    def derivative(
        self, phi: float, u: float, w: float, tau_r: float, tau_l: float
    ) -> tuple[float, float, float, float, float]:
        """``x' = (x', y', phi', u', w')``: eq. 1 (scalar form of :func:`kinematics`) and eq. 2."""
        return model_derivative(self.coefficients(), self.d, phi, u, w, tau_r, tau_l)

    def e1(self, tau_r: float, tau_l: float) -> tuple[float, float]:
        """``E1 tau = M^{-1} B tau`` of eq. 3 (m/s^2, rad/s^2)."""
        return model_e1(self.coefficients(), tau_r, tau_l)

    def e1_transpose(self, s1: float, s2: float) -> tuple[float, float]:
        """``E1^T s = B^T M^{-1} s`` (used by eq. 23)."""
        return model_e1_transpose(self.coefficients(), s1, s2)
