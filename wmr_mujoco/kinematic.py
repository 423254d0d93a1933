"""Adaptive kinematic (velocity) loop: errors (eqs. 5-6), command (eq. 9), ``d_hat`` (eq. 10).

The kinematic loop turns the measured pose of Pc and the reference robot into a velocity
command ``v* = (u*, w*)`` for the torque loop, estimating the CoM offset ``d`` on the way.

Eq. 10 as printed has a sign typo (NOTES.md, erratum 1). Requiring eq. 11 from eqs. 8-9 gives

    d_hat' = (u_r cos e3 - u)(1 - cos e3) - u_r sin^2 e3          ("corrected", default)

while the paper prints ``+ u_r sin^2 e3`` ("printed"). With the printed law ``W1'`` differs
from eq. 11 by ``2 (d_hat - d) u_r sin^2 e3``, which lets ``d_hat`` run away when started above
the true ``d``. ``"fixed"`` holds ``d_hat`` at its initial value (a non-adaptive controller).

The laws are pure functions of plain floats: they run every control step and their vectors
have two or three entries, where numpy's per-call overhead would dominate. The same source
also runs on numpy arrays of shape ``(B,)`` (:data:`ARRAY_OPS`, the lockstep batch engine)
and compiled into the step loop of :mod:`wmr_mujoco.fastloop` (:mod:`wmr_mujoco._jit`).
"""

from __future__ import annotations

import math
from math import cos, sin
from typing import Any, Literal, NamedTuple, TypeVar, get_args

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco._jit import array_variant, jitable

DHatLaw = Literal["corrected", "printed", "fixed"]
D_HAT_LAWS: tuple[DHatLaw, ...] = get_args(DHatLaw)
D_HAT_LAW_CODES: dict[DHatLaw, int] = {law: i for i, law in enumerate(D_HAT_LAWS)}
"""``law`` argument of the laws below: 0 corrected, 1 printed, 2 fixed."""


class Ops(NamedTuple):
    """Which kind of number the controllers work on (see :mod:`wmr_mujoco._jit`).

    Attributes:
        array: ``False``: plain floats, one robot; ``True``: numpy arrays of shape ``(B,)``.
        value: converts a parameter (a gain, an initial estimate) to this kind of number.
    """

    array: bool
    value: Any

    def law(self, fn: Any) -> Any:
        """The law ``fn`` for this kind of number (itself, or its numpy-lane variant)."""
        return array_variant(fn) if self.array else fn


SCALAR_OPS = Ops(False, float)
"""Plain floats, one robot: the per-step path of :func:`wmr_mujoco.sim.simulate`."""

ARRAY_OPS = Ops(True, lambda v: np.asarray(v, float))
"""numpy arrays of shape ``(B,)``, one entry per robot (:mod:`wmr_mujoco.lockstep`)."""


_Angle = TypeVar("_Angle", float, "NDArray[np.float64]")


@jitable
def wrap_angle(a: _Angle) -> _Angle:
    """``a`` wrapped to ``[-pi, pi)`` (rad); a float or an array, elementwise.

    The one angle wrap of the package: the tracking error e3 (eq. 5), heading unwrapping in
    :mod:`wmr_mujoco.robot`, heading errors in the metrics, comparison and report.
    """
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@jitable
def tracking_error(
    x: float, y: float, phi: float, x_r: float, y_r: float, phi_r: float
) -> tuple[float, float, float]:
    """Eq. 5: the reference pose's error in the robot's frame, ``(e1, e2, e3)``.

    ``e1`` is along the heading, ``e2`` across it (m), ``e3 = phi_r - phi`` wrapped (rad).
    """
    c, s = cos(phi), sin(phi)
    dx, dy = x_r - x, y_r - y
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(phi_r - phi)


@jitable
def error_rate(
    e: tuple[float, float, float], u: float, w: float, u_r: float, w_r: float, d: float
) -> tuple[float, float, float]:
    """Eq. 6: ``e'`` for robot velocity ``(u, w)``, reference ``(u_r, w_r)`` and offset ``d``."""
    e1, e2, e3 = e
    c3, s3 = cos(e3), sin(e3)
    return (
        -u + w * e2 + u_r * c3 - d * w_r * s3,
        -w * e1 + u_r * s3 - d * w + d * w_r * c3,
        -w + w_r,
    )


@jitable
def d_hat_rate(law: int, e3: float, u: float, u_r: float) -> float:
    """Eq. 10 (``printed``) or its correction (``corrected``, NOTES.md erratum 1), in m/s.

    ``law`` is a code of :data:`D_HAT_LAW_CODES` (0 corrected, 1 printed, 2 fixed).
    """
    if law == 2:
        return 0.0
    c3, s3 = cos(e3), sin(e3)
    sign = -1.0 if law == 0 else 1.0
    return (u_r * c3 - u) * (1.0 - c3) + sign * u_r * s3 * s3


@jitable
def velocity_command(
    pose: tuple[float, float, float],
    v: tuple[float, float],
    q_r: tuple[float, float, float],
    v_r: tuple[float, float],
    v_r_dot: tuple[float, float],
    d_hat: float,
    k1: float,
    k2: float,
    law: int,
) -> tuple[tuple[float, float, float], tuple[float, float], tuple[float, float]]:
    """Eq. 9 and its time derivative: ``(e, v*, v*')`` for the measured ``pose`` and ``v``.

    ``v*'`` differentiates eq. 9 along eq. 6 (with ``d_hat`` in place of ``d``) and eq. 10.
    """
    u, w = v
    u_r, w_r = v_r
    e = tracking_error(pose[0], pose[1], pose[2], q_r[0], q_r[1], q_r[2])
    e1, e2, e3 = e
    c3, s3 = cos(e3), sin(e3)
    u_star = u_r * c3 + k1 * (e1 + d_hat * (1.0 - c3))
    w_star = w_r + u_r * (e2 - d_hat * s3) + k2 * s3
    # Derivative of eq. 9 along eq. 6 and eq. 10.
    de1, de2, de3 = error_rate(e, u, w, u_r, w_r, d_hat)
    dd = d_hat_rate(law, e3, u, u_r)
    du_r, dw_r = v_r_dot
    du_star = du_r * c3 - u_r * s3 * de3 + k1 * (de1 + dd * (1.0 - c3) + d_hat * s3 * de3)
    dw_star = (
        dw_r + du_r * (e2 - d_hat * s3) + u_r * (de2 - dd * s3 - d_hat * c3 * de3) + k2 * c3 * de3
    )
    return e, (u_star, w_star), (du_star, dw_star)


@jitable
def d_hat_step(law: int, d_hat: float, e3: float, u: float, u_r: float, dt: float) -> float:
    """``d_hat`` one control period ``dt`` (s) later: eq. 10, explicit Euler."""
    # Not ``+=``: for arrays that would write into the caller's array.
    return d_hat + dt * d_hat_rate(law, e3, u, u_r)


class KinematicCommand(NamedTuple):
    """Output of one kinematic step.

    Attributes:
        e: tracking errors ``(e1, e2, e3)`` of eq. 5 (m, m, rad).
        v_star: velocity command ``(u*, w*)`` of eq. 9 (m/s, rad/s).
        v_star_dot: its time derivative (m/s^2, rad/s^2).
        d_hat: the estimate of ``d`` used (m).
    """

    e: tuple[float, float, float]
    v_star: tuple[float, float]
    v_star_dot: tuple[float, float]
    d_hat: float


class AdaptiveKinematicController:
    """Eq. 9 with the ``d_hat`` law of eq. 10 (``law``: corrected, printed or fixed).

    ``v*'`` is computed analytically by differentiating eq. 9 along eq. 6 (with ``d_hat`` in
    place of the unknown ``d``) and eq. 10, using the reference's ``v_r'``; a numerical
    derivative of ``v*`` would feed noise into the torque loop's ``e_v''`` term.

    Args:
        k1, k2: positive gains of eq. 9 (1/s and 1/m).
        law: the adaptation law of ``d_hat``.
        d_hat0: initial estimate of ``d`` (m).
        ops: :data:`SCALAR_OPS` (floats, one robot) or :data:`ARRAY_OPS` (gains, state and
            inputs are arrays of shape ``(B,)``, one entry per robot).
    """

    def __init__(
        self,
        k1: float = 0.1,
        k2: float = 0.1,
        *,
        law: DHatLaw = "corrected",
        d_hat0: float = 0.0,
        ops: Ops = SCALAR_OPS,
    ) -> None:
        if law not in D_HAT_LAWS:
            raise ValueError(f"d_hat law must be one of {list(D_HAT_LAWS)}, got {law!r}")
        self.ops = ops
        self.k1 = ops.value(k1)
        self.k2 = ops.value(k2)
        self.law: DHatLaw = law
        self.law_code = D_HAT_LAW_CODES[law]
        self._command = ops.law(velocity_command)
        self._d_hat_step = ops.law(d_hat_step)
        self.d_hat0 = ops.value(d_hat0)
        self.d_hat = self.d_hat0

    def reset(self) -> None:
        self.d_hat = self.d_hat0

    def command(
        self,
        pose: tuple[float, float, float],
        v: tuple[float, float],
        q_r: tuple[float, float, float],
        v_r: tuple[float, float],
        v_r_dot: tuple[float, float],
    ) -> KinematicCommand:
        """Eq. 9 (and its derivative) for the measured ``pose`` of Pc and velocity ``v`` of P0."""
        e, v_star, v_star_dot = self._command(
            pose, v, q_r, v_r, v_r_dot, self.d_hat, self.k1, self.k2, self.law_code
        )
        return KinematicCommand(e, v_star, v_star_dot, self.d_hat)

    def update(self, cmd: KinematicCommand, v: tuple[float, float], u_r: float, dt: float) -> None:
        """Advance ``d_hat`` by one control period ``dt`` (s) with eq. 10 (explicit Euler)."""
        self.d_hat = self._d_hat_step(self.law_code, self.d_hat, cmd.e[2], v[0], u_r, dt)
