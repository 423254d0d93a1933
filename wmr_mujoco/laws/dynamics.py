"""Dynamics of the robot: eq. 2 and its three inertia models, eq. 3, eqs. 16-17, RK4.

Eq. 2, ``M v' + C(v) v = B (tau + tau_d)``, with ``v = (u, w)`` the velocity of P0 and
``tau = (tau_r, tau_l)`` the wheel torques. In every model the testbed keeps, ``M`` is
diagonal and ``C(v) v = c [-w^2, u w]``, ``B = (1/r) [[1, 1], [b, -b]]``: a model of one
robot is the five numbers of :class:`Coefficients`. The three models
(``docs/errata.md#inertia-matrix``):

- ``printed``: the paper's ``M = diag(m, I - m d^2)``, ``C = 0`` (consistent only for d = 0);
- ``physical``: Newton-Euler for kinematics (1), ``M = diag(m, I)``, ``c = m_c d``;
- ``physical_wheels``: ``physical`` plus the wheel spin inertia ``I_w``.

Torques in N m, velocities in m/s and rad/s, accelerations in m/s^2 and rad/s^2. The
functions without ``cos``/``sin`` are plain arithmetic: they also evaluate elementwise on
numpy arrays of samples (``wmr compare`` does so on whole logs).
"""

from __future__ import annotations

from typing import NamedTuple

from wmr_mujoco.laws.kinematics import pose_rate


class Coefficients(NamedTuple):
    """The matrices of eq. 2 for one robot: ``M = diag(m11, m22)``, ``C(v) v = c [-w^2, u w]``
    and ``B`` from ``b, r``.

    Attributes:
        m11: translational inertia (kg).
        m22: rotational inertia about P0 (kg m^2).
        c: Coriolis coefficient (kg m); 0 in the printed model.
        b: half the distance between the driven wheels (m).
        r: wheel radius (m).
    """

    m11: float
    m22: float
    c: float
    b: float
    r: float


def total_mass(m_c: float, m_w: float) -> float:
    """``m = m_c + 2 m_w`` (kg), defined under eq. 2."""
    return m_c + 2.0 * m_w


def yaw_inertia(m_c: float, m_w: float, I_c: float, I_m: float, b: float, d: float) -> float:
    """``I = m_c d^2 + I_c + 2 m_w b^2 + 2 I_m`` (kg m^2), the yaw inertia about P0 under eq. 2."""
    return m_c * d**2 + I_c + 2.0 * m_w * b**2 + 2.0 * I_m


def printed_coefficients(m: float, I: float, d: float, b: float, r: float) -> Coefficients:
    """The matrices of eq. 2 as the paper prints them: ``M = diag(m, I - m d^2)``, ``C = 0``."""
    return Coefficients(m, I - m * d**2, 0.0, b, r)


def physical_coefficients(
    m: float, I: float, m_c: float, d: float, b: float, r: float, I_w: float
) -> Coefficients:
    """The matrices of eq. 2 from Newton-Euler for kinematics (1): ``M = diag(m, I)``,
    ``c = m_c d``; with the wheel spin inertia ``I_w`` (0 to leave it out) adding
    ``2 I_w / r^2`` to ``m11`` and ``2 I_w b^2 / r^2`` to ``m22``."""
    # Without a branch, so that it takes arrays too (a batch plan's robots at once); with
    # I_w = 0 both terms are exactly 0.0 and m11 = m, m22 = I bit for bit.
    return Coefficients(m + 2.0 * I_w / r**2, I + 2.0 * I_w * b**2 / r**2, m_c * d, b, r)


def acceleration(
    coef: Coefficients, u: float, w: float, tau_r: float, tau_l: float
) -> tuple[float, float]:
    """Eq. 2: ``M v' + C(v) v = B tau`` solved for ``v' = M^{-1} (B tau - C(v) v)``, with
    ``tau`` the total wheel torques (motor plus disturbance)."""
    m11, m22, c, b, r = coef
    return ((tau_r + tau_l) / r + c * w * w) / m11, (b * (tau_r - tau_l) / r - c * u * w) / m22


def torque(coef: Coefficients, u: float, w: float, du: float, dw: float) -> tuple[float, float]:
    """The inverse of :func:`acceleration`: ``tau = B^{-1} (M v' + C(v) v)`` for a wanted ``v'``."""
    m11, m22, c, b, r = coef
    f = m11 * du - c * w * w
    n = m22 * dw + c * u * w
    h = 0.5 * r
    return h * (f + n / b), h * (f - n / b)


def e1(coef: Coefficients, tau_r: float, tau_l: float) -> tuple[float, float]:
    """Eq. 3: ``v' = E1 tau`` with ``E1 = M^{-1} B`` (no disturbance, no Coriolis term)."""
    m11, m22, _, b, r = coef
    return (tau_r + tau_l) / (r * m11), b * (tau_r - tau_l) / (r * m22)


def e1_inverse(coef: Coefficients, du: float, dw: float) -> tuple[float, float]:
    """``E1^{-1} a = B^{-1} M a``: the torques that eq. 3 turns into the acceleration ``a``."""
    m11, m22, _, b, r = coef
    h = 0.5 * r
    f, n = m11 * du, m22 * dw
    return h * (f + n / b), h * (f - n / b)


def e1_transpose(coef: Coefficients, s1: float, s2: float) -> tuple[float, float]:
    """``E1^T s = B^T M^{-1} s`` (the gradient in eq. 23)."""
    m11, m22, _, b, r = coef
    a, bb = s1 / m11, b * s2 / m22
    return (a + bb) / r, (a - bb) / r


def uncertainty(
    plant: Coefficients,
    nominal: Coefficients,
    tau_r: float,
    tau_l: float,
    tau_d_r: float,
    tau_d_l: float,
) -> tuple[float, float]:
    """Eqs. 16-17: ``delta = Delta E1 (tau + tau_d)``, ``Delta E1 = E1(plant) - E1(nominal)``.

    Eq. 16 then reads ``v' = E1 tau + E1 tau_d + delta`` with the nominal ``E1`` (the paper's
    form has ``C = 0``).
    """
    tr, tl = tau_r + tau_d_r, tau_l + tau_d_l
    ap, an = e1(plant, tr, tl), e1(nominal, tr, tl)
    return ap[0] - an[0], ap[1] - an[1]


State = tuple[float, float, float, float, float]
"""``(x, y, phi, u, w)``: pose of Pc and velocity of P0 of the analytic plant."""


def state_rate(
    coef: Coefficients, d: float, phi: float, u: float, w: float, tau_r: float, tau_l: float
) -> State:
    """``x' = (x', y', phi', u', w')`` of one robot: eqs. 1 and 2 (Pc at offset ``d``)."""
    dx, dy, dphi = pose_rate(phi, u, w, d)
    du, dw = acceleration(coef, u, w, tau_r, tau_l)
    return dx, dy, dphi, du, dw


def rk4_step(
    coef: Coefficients,
    d: float,
    h: float,
    x0: State,
    wheel: tuple[float, float],
    tau_r: float,
    tau_l: float,
) -> tuple[State, tuple[float, float]]:
    """The analytic plant ``h`` seconds later: classic RK4 on :func:`state_rate`, the total
    torques held (as MuJoCo holds ``ctrl``); the wheel angles (display only) advanced by
    rolling without slip at the step's mean velocity."""
    k1 = state_rate(coef, d, x0[2], x0[3], x0[4], tau_r, tau_l)
    x1 = (
        x0[0] + 0.5 * h * k1[0], x0[1] + 0.5 * h * k1[1], x0[2] + 0.5 * h * k1[2],
        x0[3] + 0.5 * h * k1[3], x0[4] + 0.5 * h * k1[4],
    )  # fmt: skip
    k2 = state_rate(coef, d, x1[2], x1[3], x1[4], tau_r, tau_l)
    x2 = (
        x0[0] + 0.5 * h * k2[0], x0[1] + 0.5 * h * k2[1], x0[2] + 0.5 * h * k2[2],
        x0[3] + 0.5 * h * k2[3], x0[4] + 0.5 * h * k2[4],
    )  # fmt: skip
    k3 = state_rate(coef, d, x2[2], x2[3], x2[4], tau_r, tau_l)
    x3 = (
        x0[0] + h * k3[0], x0[1] + h * k3[1], x0[2] + h * k3[2],
        x0[3] + h * k3[3], x0[4] + h * k3[4],
    )  # fmt: skip
    k4 = state_rate(coef, d, x3[2], x3[3], x3[4], tau_r, tau_l)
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


def kinetic_energy(coef: Coefficients, u: float, w: float) -> float:
    """``T = 1/2 v^T M v`` (J). ``C`` does no work: ``v^T C(v) v = 0``."""
    return 0.5 * (coef[0] * u * u + coef[1] * w * w)


def input_power(coef: Coefficients, u: float, w: float, tau_r: float, tau_l: float) -> float:
    """Power of the wheel torques, ``v^T B tau`` (W)."""
    b, r = coef[3], coef[4]
    return (u * (tau_r + tau_l) + w * b * (tau_r - tau_l)) / r
