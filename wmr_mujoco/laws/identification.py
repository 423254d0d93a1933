"""Eq. 2 as a regression: the plant's dynamics are linear in ``m``, ``I`` and ``c = m_c d``.

Eq. 2 in the form the MuJoCo robot obeys (``physical_wheels``,
``docs/errata.md#inertia-matrix``), with the wheel spin inertia ``I_w`` written out and the
two optional effects an identification may add, a viscous damping ``beta`` of each wheel
hinge and a constant torque ``bias_r``, ``bias_l`` each wheel receives beyond the logged
one (a bias of the torque measurement), reads, for the velocity ``v = (u, w)`` of P0 and
the total wheel torques ``tau = (tau_r, tau_l)`` (motors plus the disturbance ``tau_d``,
which enters eq. 2 as ``B (tau + tau_d)``)::

    m u' - c w^2 + beta 2 u / r^2     - (bias_r + bias_l) / r
        = (tau_r + tau_l) / r   - 2 I_w u' / r^2
    I w' + c u w + beta 2 b^2 w / r^2 - b (bias_r - bias_l) / r
        = b (tau_r - tau_l) / r - 2 I_w b^2 w' / r^2

(the damping torque of a wheel turning at ``omega = (u +- b w) / r`` is ``beta omega``;
``c = m_c d`` with ``m_c = m - 2 m_w`` the mass off the axle, chassis and payload, so that
``d = c / (m - 2 m_w)``). Each line is ``phi^T theta = y`` with the parameter vector
``theta = (m, I, c, beta, bias_r, bias_l)`` (:data:`THETA`), the regressor ``phi`` built from
the motion alone and the response ``y`` from the torques and the known geometry ``b``,
``r``, ``I_w``. The left sides are those of :func:`wmr_mujoco.laws.dynamics.acceleration`
for ``theta = (m, I, m_c d, 0, 0, 0)``: ``tests/unit/test_identification.py`` checks that
its accelerations satisfy these lines to rounding.

Plain arithmetic on floats or numpy arrays of samples (the rows are stacked with numpy).
Units: kg, kg m^2, kg m, N m s/rad, N m; m/s, rad/s and their rates; N and N m.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

THETA: tuple[str, ...] = ("m", "I", "c", "damping", "bias_right", "bias_left")
"""The parameters of the regression, in the order of the regressor's columns: total mass
(kg), yaw inertia about P0 (kg m^2), Coriolis coefficient ``c = m_c d`` (kg m), wheel damping
(N m s/rad) and the torque bias of each wheel (N m)."""


def regressor(b: float, r: float, u: Array, w: Array, du: Array, dw: Array) -> tuple[Array, Array]:
    """The regressor of the two lines of eq. 2 (module docstring), one row per sample.

    Args:
        b, r: half the axle length and the wheel radius (m).
        u, w: ``(n,)`` velocity of P0 (m/s, rad/s) at the samples.
        du, dw: ``(n,)`` its rate (m/s^2, rad/s^2).

    Returns:
        ``(phi_u, phi_w)``, each ``(n, 6)``: the coefficients of :data:`THETA` in the force
        line (N per unit parameter) and in the moment line (N m per unit parameter).
    """
    zero = np.zeros_like(np.asarray(u, dtype=float))
    k = 2.0 / (r * r)
    phi_u = np.stack([du, zero, -w * w, k * u, zero - 1.0 / r, zero - 1.0 / r], axis=-1)
    phi_w = np.stack([zero, dw, u * w, k * b * b * w, zero - b / r, zero + b / r], axis=-1)
    return phi_u, phi_w


def response(
    b: float, r: float, I_w: float, tau_r: Array, tau_l: Array, du: Array, dw: Array
) -> tuple[Array, Array]:
    """The right sides of the two lines of eq. 2 (module docstring): the traction force and
    moment about P0 of the total wheel torques ``tau_r``, ``tau_l`` (N m), less the part
    that spins the wheels (``I_w``, kg m^2). Returns ``(y_u, y_w)`` in N and N m."""
    y_u = (tau_r + tau_l) / r - 2.0 * I_w * du / (r * r)
    y_w = b * (tau_r - tau_l) / r - 2.0 * I_w * b * b * dw / (r * r)
    return y_u, y_w


def centre_of_mass_offset(c: float, m: float, m_w: float) -> float:
    """``d = c / (m - 2 m_w)`` (m): the offset from P0 of the mass off the axle (chassis and
    payload) whose Coriolis coefficient is ``c`` (kg m), for a total mass ``m`` (kg)."""
    return c / (m - 2.0 * m_w)
