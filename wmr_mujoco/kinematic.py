"""Adaptive kinematic (velocity) loop: errors (eqs. 5-6), command (eq. 9), ``d_hat`` (eq. 10).

The kinematic loop turns the measured pose of Pc and the reference robot into a velocity
command ``v* = (u*, w*)`` for the torque loop, estimating the CoM offset ``d`` on the way.

Eq. 10 as printed has a sign typo (NOTES.md, erratum 1). Requiring eq. 11 from eqs. 8-9 gives

    d_hat' = (u_r cos e3 - u)(1 - cos e3) - u_r sin^2 e3          ("corrected", default)

while the paper prints ``+ u_r sin^2 e3`` ("printed"). With the printed law ``W1'`` differs
from eq. 11 by ``2 (d_hat - d) u_r sin^2 e3``, which lets ``d_hat`` run away when started above
the true ``d``. ``"fixed"`` holds ``d_hat`` at its initial value (a non-adaptive controller).

The loop works on plain floats: it runs every control step and its vectors have two or
three entries, where numpy's per-call overhead would dominate. The same code also runs on
numpy arrays of shape ``(B,)``, one entry per robot of a batch advanced in lockstep
(:mod:`wmr_mujoco.lockstep`): every law below uses only arithmetic and the functions of an
:class:`Ops` namespace, :data:`SCALAR_OPS` (``math``, the default) or :data:`ARRAY_OPS`
(numpy).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple, TypeVar, get_args

import numpy as np
from numpy.typing import NDArray

DHatLaw = Literal["corrected", "printed", "fixed"]
D_HAT_LAWS: tuple[DHatLaw, ...] = get_args(DHatLaw)


def _sgn(x: float) -> float:
    return 0.0 if x == 0.0 else math.copysign(1.0, x)


def _sat(x: float) -> float:
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def _array_sat(x: Any) -> Any:
    return np.clip(x, -1.0, 1.0)


@dataclass(frozen=True, slots=True)
class Ops:
    """The functions the control laws call besides arithmetic, for one kind of number.

    Attributes:
        cos, sin: trigonometry (rad).
        sign: ``sgn(x)``, 0 at 0 (eq. 18).
        sat: ``x`` clipped to ``[-1, 1]`` (boundary layer).
        clip: ``clip(x, lo, hi)`` (torque saturation).
        value: converts a parameter (a gain, an initial estimate) to this kind of number.
    """

    cos: Callable[[Any], Any]
    sin: Callable[[Any], Any]
    sign: Callable[[Any], Any]
    sat: Callable[[Any], Any]
    clip: Callable[[Any, Any, Any], Any]
    value: Callable[[Any], Any]


SCALAR_OPS = Ops(math.cos, math.sin, _sgn, _sat, _clip, float)
"""Plain floats, one robot: the per-step path of :func:`wmr_mujoco.sim.simulate`."""

ARRAY_OPS = Ops(np.cos, np.sin, np.sign, _array_sat, np.clip, lambda v: np.asarray(v, float))
"""numpy arrays of shape ``(B,)``, one entry per robot (:mod:`wmr_mujoco.lockstep`)."""


_Angle = TypeVar("_Angle", float, "NDArray[np.float64]")


def wrap_angle(a: _Angle) -> _Angle:
    """``a`` wrapped to ``[-pi, pi)`` (rad); a float or an array, elementwise.

    The one angle wrap of the package: the tracking error e3 (eq. 5), heading unwrapping in
    :mod:`wmr_mujoco.robot`, heading errors in the metrics, comparison and report.
    """
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def tracking_error(
    x: float,
    y: float,
    phi: float,
    x_r: float,
    y_r: float,
    phi_r: float,
    ops: Ops = SCALAR_OPS,
) -> tuple[float, float, float]:
    """Eq. 5: the reference pose's error in the robot's frame, ``(e1, e2, e3)``.

    ``e1`` is along the heading, ``e2`` across it (m), ``e3 = phi_r - phi`` wrapped (rad).
    """
    c, s = ops.cos(phi), ops.sin(phi)
    dx, dy = x_r - x, y_r - y
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(phi_r - phi)


def error_rate(
    e: tuple[float, float, float],
    u: float,
    w: float,
    u_r: float,
    w_r: float,
    d: float,
    ops: Ops = SCALAR_OPS,
) -> tuple[float, float, float]:
    """Eq. 6: ``e'`` for robot velocity ``(u, w)``, reference ``(u_r, w_r)`` and offset ``d``."""
    e1, e2, e3 = e
    c3, s3 = ops.cos(e3), ops.sin(e3)
    return (
        -u + w * e2 + u_r * c3 - d * w_r * s3,
        -w * e1 + u_r * s3 - d * w + d * w_r * c3,
        -w + w_r,
    )


def d_hat_rate(law: DHatLaw, e3: float, u: float, u_r: float, ops: Ops = SCALAR_OPS) -> float:
    """Eq. 10 (``printed``) or its correction (``corrected``, NOTES.md erratum 1), in m/s."""
    c3, s3 = ops.cos(e3), ops.sin(e3)
    if law == "fixed":
        return 0.0
    sign = -1.0 if law == "corrected" else 1.0
    return (u_r * c3 - u) * (1.0 - c3) + sign * u_r * s3 * s3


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
        u, w = v
        u_r, w_r = v_r
        ops = self.ops
        e = tracking_error(*pose, *q_r, ops)
        e1, e2, e3 = e
        c3, s3 = ops.cos(e3), ops.sin(e3)
        d_hat, k1, k2 = self.d_hat, self.k1, self.k2
        u_star = u_r * c3 + k1 * (e1 + d_hat * (1.0 - c3))
        w_star = w_r + u_r * (e2 - d_hat * s3) + k2 * s3
        # Derivative of eq. 9 along eq. 6 and eq. 10.
        de1, de2, de3 = error_rate(e, u, w, u_r, w_r, d_hat, ops)
        dd = d_hat_rate(self.law, e3, u, u_r, ops)
        du_r, dw_r = v_r_dot
        du_star = du_r * c3 - u_r * s3 * de3 + k1 * (de1 + dd * (1.0 - c3) + d_hat * s3 * de3)
        dw_star = (
            dw_r
            + du_r * (e2 - d_hat * s3)
            + u_r * (de2 - dd * s3 - d_hat * c3 * de3)
            + k2 * c3 * de3
        )
        return KinematicCommand(e, (u_star, w_star), (du_star, dw_star), d_hat)

    def update(self, cmd: KinematicCommand, v: tuple[float, float], u_r: float, dt: float) -> None:
        """Advance ``d_hat`` by one control period ``dt`` (s) with eq. 10 (explicit Euler)."""
        # Not ``+=``: for arrays that would write into d_hat0 on the first update.
        self.d_hat = self.d_hat + dt * d_hat_rate(self.law, cmd.e[2], v[0], u_r, self.ops)
