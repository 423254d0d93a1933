"""Is the robot a physical object? Checks made before anything is built.

Positivity and finiteness are the schema's (and ``RobotParams``'s); this module refuses
robots that are numbers but not robots: nanometre wheels, wheels that overlap, a centre of
mass outside the polygon the wheels and casters stand on, a chassis too light or too
slender for the casters the MJCF builder hangs on it, a wheel with more spin inertia than a
ring of its mass, and dynamic models whose inertia matrix is not positive.

The geometry is the MJCF builder's own (:func:`wmr_mujoco.model.caster_mounts`, the
swivel caster parts and the chassis body of :mod:`wmr_mujoco.model`), so the check and
the build cannot disagree. Every limit is stated in :data:`LIMITS` (the README's table).

The checks take one robot or, written for floats and arrays alike, every robot of a batch
plan at once (:meth:`~wmr_mujoco.params.RobotParams.columns`): each condition goes through
:func:`violated`, which for one robot answers whether it fails and for arrays stops at the
first robot that fails (:class:`FailedAt`); the plan then checks that robot alone, for the
message. A check that cannot take arrays raises :class:`NotColumnwise` (:func:`one_robot`)
and the plan checks its robots one by one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco import model as model_mod
from wmr_mujoco.config.schema import ScenarioError
from wmr_mujoco.names import Caster, DynamicModel
from wmr_mujoco.params import FIELDS, RobotParams


class FailedAt(Exception):  # noqa: N818 (not an error: where the first failure is)
    """A condition over a plan's robots (arrays) fails; ``index`` is the first that fails."""

    def __init__(self, index: int) -> None:
        super().__init__(index)
        self.index = index


class NotColumnwise(Exception):  # noqa: N818 (not an error: take the robots one by one)
    """A check that takes one robot at a time was given a plan's robots as arrays."""


def violated(ok: bool | np.bool_ | NDArray[np.bool_]) -> bool:
    """Whether the condition ``ok`` fails (one robot). For arrays, the conditions of a
    plan's robots: False when all hold, else :class:`FailedAt` with the first that fails."""
    if isinstance(ok, np.ndarray) and ok.ndim:
        if ok.all():
            return False
        raise FailedAt(int(np.argmin(ok)))
    return not ok


def one_robot(params: RobotParams, what: str) -> None:
    """Raise :class:`NotColumnwise` when ``params`` holds a plan's robots as arrays: the
    check ``what`` takes one robot at a time."""
    if isinstance(params.b, np.ndarray) and params.b.ndim:
        raise NotColumnwise(what)


@dataclass(frozen=True)
class Range:
    """Closed range ``[lo, hi]`` of one parameter, in its SI unit, and why."""

    lo: float
    hi: float
    why: str


LIMITS: dict[str, Range] = {
    "b": Range(
        model_mod.WIDE_WHEEL_WIDTH,
        5.0,
        "half-track (m): at least one wheel width, so the two wheels do not overlap",
    ),
    "r": Range(0.01, 2.0, "wheel radius (m): a 1 cm to 2 m wheel"),
    "d": Range(0.0, 5.0, "CoM offset (m): 0 (on the axle) or 1 mm to 5 m"),
    "m_c": Range(0.01, 1.0e5, "chassis mass (kg)"),
    "m_w": Range(1.0e-3, 1.0e4, "wheel mass (kg)"),
    "I_c": Range(1.0e-9, 1.0e6, "chassis yaw inertia (kg m^2)"),
    "I_w": Range(1.0e-12, 1.0e5, "wheel spin inertia (kg m^2)"),
    "I_m": Range(1.0e-12, 1.0e5, "wheel diametral inertia (kg m^2)"),
}
"""Plausible range of each :class:`~wmr_mujoco.params.RobotParams` field."""

D_MIN = 1.0e-3
"""Smallest non-zero CoM offset ``d`` (m). Below it a real robot has ``d = 0``; the
reference robot's heading ODE has the time constant ``d / u_r``, so its table step (and
memory, and build time) scales with ``1 / d``."""

SUPPORT_MARGIN = 0.05
"""The whole robot's CoM must lie at least this fraction of ``b`` inside every edge of the
support polygon (wheel contacts and caster contacts), or it tips over at rest."""


def check_ranges(params: RobotParams, key: str) -> None:
    """Each field of ``params`` in its :data:`LIMITS` range; ``key`` prefixes the message."""
    for name in FIELDS:
        v = getattr(params, name)
        lim = LIMITS[name]
        if violated((lim.lo <= v) & (v <= lim.hi)):
            raise ScenarioError(
                f"{key}.{name}: {v!r} is outside the plausible range "
                f"[{lim.lo:g}, {lim.hi:g}] of the {lim.why}"
            )
    if violated((params.d == 0.0) | (params.d >= D_MIN)):
        raise ScenarioError(
            f"{key}.d: {params.d!r} m is below {D_MIN:g} m; use d = 0 for a centre of mass on "
            "the axle (the reference robot's heading table grows as 1/d)"
        )
    if violated(params.I_w <= 2.0 * params.I_m):
        # The triangle inequality of a rigid body's principal inertias: MuJoCo refuses it.
        raise ScenarioError(
            f"{key}.I_w: a rigid wheel needs I_w <= 2 I_m = {2.0 * params.I_m!r}, "
            f"got {params.I_w!r}"
        )
    ring = params.m_w * params.r**2
    if violated(params.I_w <= ring):
        raise ScenarioError(
            f"{key}.I_w: {params.I_w!r} kg m^2 exceeds m_w r^2 = {ring:.6g} kg m^2, the spin "
            "inertia of a thin ring of the wheel's mass and radius (no wheel has more)"
        )


def _support_polygon(params: RobotParams, caster: Caster) -> list[tuple[float, float]]:
    """Ground contacts (x, y) in the chassis frame at rest, counter-clockwise: front caster,
    left wheel, rear caster, right wheel (the builder's own placement)."""
    front, rear = model_mod.caster_mounts(params)
    if caster == "swivel":  # the caster wheel trails its pivot
        trail = model_mod.CASTER_TRAIL_FRACTION * model_mod.CASTER_RADIUS_FRACTION * params.r
        front, rear = front - trail, rear - trail
    return [(front, 0.0), (0.0, params.b), (rear, 0.0), (0.0, -params.b)]


def _inside_margin(point: tuple[float, float], polygon: list[tuple[float, float]]) -> float:
    """Signed distance (m) from ``point`` to the nearest edge of a convex counter-clockwise
    ``polygon``: positive inside."""
    px, py = point
    margin = math.inf
    for (ax, ay), (bx, by) in zip(polygon, polygon[1:] + polygon[:1], strict=True):
        ex, ey = bx - ax, by - ay
        length = np.hypot(ex, ey)
        margin = np.minimum(margin, (ex * (py - ay) - ey * (px - ax)) / length)
    return margin


def check_robot(
    params: RobotParams, *, caster: Caster, casters: int = 2, key: str = "robot"
) -> None:
    """Refuse a plant the MJCF builder would build into nonsense (or fail to build), with
    ``casters`` casters of the ``caster`` variant.

    Raises:
        ScenarioError: naming the key and the limit.
    """
    check_ranges(params, key)
    body = model_mod.chassis_body(params, caster, casters)
    if violated((body.mass > 0) & (body.izz > 0)):
        try:  # the builder's own words (one robot here)
            model_mod.chassis_inertial(params, caster, casters)
        except ValueError as exc:
            which = "m_c" if "m_c" in str(exc) else "I_c"
            raise ScenarioError(f"{key}.{which}: {exc} of robot.caster = {caster!r}") from None
    # The whole robot's CoM: the chassis (with its caster parts) at Pc, the wheels at P0.
    x_com = params.m_c * params.d / params.m
    margin = _inside_margin((x_com, 0.0), _support_polygon(params, caster))
    if violated(margin >= SUPPORT_MARGIN * params.b):
        raise ScenarioError(
            f"{key}: the centre of mass (x = {x_com:.4g} m ahead of the axle) is "
            f"{'only ' + format(margin, '.3g') + ' m inside' if margin > 0 else 'outside'} "
            f"the support polygon of the wheels and {caster} casters (needs "
            f"{SUPPORT_MARGIN:g} b = {SUPPORT_MARGIN * params.b:.3g} m); change robot.d, "
            "robot.b or robot.r"
        )


def check_model(params: RobotParams, model: DynamicModel, key: str) -> None:
    """The inertia matrix ``M_v`` of eq. 2 under ``model`` must be positive definite.

    The printed model's ``M_22 = I - m d^2`` turns negative when ``d`` is large against
    ``b``; the law and the analytic plant divide by it.
    """
    coef = params.coefficients(model)
    diag = (coef.m11, coef.m22)
    if violated((diag[0] > 0.0) & (diag[1] > 0.0)):
        raise ScenarioError(
            f"{key}: the {model!r} model's inertia matrix diag{tuple(float(x) for x in diag)} "
            "is not positive definite (I - m d^2 <= 0: d too large for b); use the 'physical' or "
            "'physical_wheels' model"
        )
