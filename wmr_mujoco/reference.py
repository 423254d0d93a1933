"""Reference robots consistent with eq. 4 (``q_r' = S1(q_r) v_r``).

Eq. 4 of the paper defines the reference robot by the same kinematics as the real one
(eq. 1, with the offset ``d``)::

    x_r'   = u_r cos(phi_r) - d w_r sin(phi_r)
    y_r'   = u_r sin(phi_r) + d w_r cos(phi_r)        (eq. 4)
    phi_r' = w_r

A planar path ``p(t) = (x_r(t), y_r(t))`` is the trajectory of the reference robot's
centre of mass Pc. Solving eq. 4 for the velocities gives (``c, s = cos, sin of phi_r``)::

    u_r   =  x_r' c + y_r' s
    d w_r = -x_r' s + y_r' c                          (heading ODE, d > 0)

The second line is an ODE for ``phi_r``. Linearised, ``d dphi' = -u_r dphi``, so it is
stable for forward motion (``u_r > 0``) and ``phi_r`` lags the path tangent. Taking the
tangent as ``phi_r`` instead violates eq. 4 when ``d != 0`` and leaves a steady tracking
error (``docs/modelling.md#reference-heading``). The controllers also need ``v_r'``;
differentiating the two lines above with ``phi_r' = w_r`` gives the closed forms::

    u_r' = p''.(c, s) + d w_r^2
    w_r' = (p''.(-s, c) - w_r u_r) / d

For ``d = 0`` eq. 4 forces ``phi_r`` onto the path tangent, ``phi_r = atan2(y_r', x_r')``,
with ``u_r = |p'|``, ``w_r = (x' y'' - y' x'') / |p'|^2``, ``u_r' = p'.p'' / |p'|`` and
``w_r' = (x' y''' - y' x''') / |p'|^2 - 2 w_r p'.p'' / |p'|^2``, which needs ``p'''``.

:class:`Path` objects give ``p`` and its first three derivatives analytically;
:class:`PathReference` turns a path and ``d`` into a reference robot. ``phi_r`` is
continuous in time (not wrapped to ``(-pi, pi]``): on a circle it grows without bound.

A **soft start** of ``T`` seconds (scenario key ``reference.soft_start``; 0, the default,
is none) starts the reference robot from rest: it runs the same reference on a clock of its
own, ``sigma(t)``, whose rate rises smoothly from 0 to 1 over the first ``T`` seconds
(:func:`soft_start_clock`) and is 1 after, ``sigma = t - T/2``. Every sample is the
reference at ``sigma(t)`` with its velocities scaled by the rate and its accelerations by
the chain rule::

    q_r(t) = q(sigma),   v_r(t) = sigma' v(sigma),   v_r'(t) = sigma'' v(sigma) + sigma'^2 v'(sigma)

so eq. 4 stays exact (``x_r' = sigma' x'(sigma) = u_r cos phi_r - d w_r sin phi_r``, and so
for ``y_r`` and ``phi_r``) for any ``d``: the reference robot drives the same path with the
same heading, only later. The rate ``3 s^2 - 2 s^3`` (``s = t / T``) has a continuous
derivative, so ``v_r'`` has no jump where the ramp ends. What it is for: at t = 0 the
command of eq. 9 is ``u_r cos e3 + k1 (...)``, a step from the robot at rest that the torque
loop answers with a spike (``docs/mujoco.md#start-up-wheel-spin``); from a reference at rest
only the ``k1``, ``k2`` terms of the initial error are left.
"""

from __future__ import annotations

import inspect
import math
from abc import ABC, abstractmethod
from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import singledispatch
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wmr_mujoco.keys import FINITE, NON_NEGATIVE, POSITIVE
from wmr_mujoco.laws.kinematics import heading_rate, reference_velocity, tangent

Array = NDArray[np.float64]

Jet = tuple[float, float, float, float, float, float, float, float]
"""``(x, y, x', y', x'', y'', x''', y''')`` of a path at one time (m, m/s, m/s^2, m/s^3)."""

REFERENCE_KINDS: tuple[str, ...] = ("sinusoid", "circle", "figure_eight", "line", "waypoints")

DEFAULT_STEP_S = 1e-3
"""Grid step (s) of the heading table of :class:`PathReference`."""

_TWO_PI = 2.0 * math.pi
cos, floor, sin = math.cos, math.floor, math.sin


# -- validation helpers ------------------------------------------------------------------
def _point(name: str, value: object) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValueError(f"{name} must be a pair (x, y) of numbers, got {value!r}")
    if len(value) != 2:
        raise ValueError(f"{name} must be a pair (x, y) of numbers, got {value!r}")
    return FINITE.require(f"{name}[0]", value[0]), FINITE.require(f"{name}[1]", value[1])


# -- paths -------------------------------------------------------------------------------
class Path(ABC):
    """A planar path ``p(t)`` of the reference robot's Pc with analytic derivatives.

    Subclasses implement :meth:`jet` with scalar ``math`` (it runs on every control step) and
    set:

    Attributes:
        name: the reference kind, e.g. ``"sinusoid"``.
        period: ``T`` (s) with ``p'(t + T) = p'(t)`` for all t, or ``None``. The heading ODE
            only sees ``p'``, so a periodic ``p'`` is what makes a periodic ``phi_r`` possible
            (the paper's sinusoid drifts in x but has a 10 s periodic ``p'``).
        end_time: time (s) after which the path is a straight line at constant velocity
            (``p'' = 0``); ``0`` for a line, the last waypoint's time for waypoints. Ignored
            for periodic paths.
    """

    name: str
    period: float | None = None
    end_time: float = 0.0

    @abstractmethod
    def jet(self, t: float) -> Jet:
        """``(x, y, x', y', x'', y'', x''', y''')`` at time ``t >= 0`` (s), SI units."""

    def evaluate(self, t: ArrayLike) -> Array:
        """``[p, p', p'', p''']`` at the times ``t``, shape ``t.shape + (4, 2)``.

        A loop over :meth:`jet`: meant for plotting and tests, not for inner loops.
        """
        times = np.asarray(t, dtype=float)
        flat = np.array([self.jet(float(ti)) for ti in times.ravel()], dtype=float)
        return flat.reshape((*times.shape, 4, 2))


class SinusoidPath(NamedTuple):
    """``(x0 + vx t, y0 + amplitude sin(omega t))`` (m, m/s, m, m, rad/s)."""

    x0: float
    vx: float
    y0: float
    amplitude: float
    omega: float


class CirclePath(NamedTuple):
    """The circle of ``radius`` about ``(cx, cy)`` at angular ``rate``, from ``phase``."""

    cx: float
    cy: float
    radius: float
    rate: float
    phase: float


class FigureEightPath(NamedTuple):
    """The lemniscate ``(cx + a sin wt, cy + a/2 sin 2wt)``."""

    cx: float
    cy: float
    amplitude: float
    omega: float


class LinePath(NamedTuple):
    """The line from ``(x0, y0)`` at velocity ``(vx, vy)``."""

    x0: float
    y0: float
    vx: float
    vy: float


class SplinePath(NamedTuple):
    """A cubic spline in time through waypoints, then a straight line (:class:`_Spline`).

    Attributes:
        knots: the knot times (s).
        coef: ``coef[i] = (y0x, y0y, bx, by, cx, cy, ex, ey)`` of the cubic on
            ``[knots[i], knots[i+1]]``.
        end: position and velocity ``(x, y, x', y')`` at the last knot.
        end_time: the last knot's time (s).
    """

    knots: Any
    coef: Any
    end: Any
    end_time: float


def sinusoid_jet(p: SinusoidPath, t: float) -> Jet:
    """The sinusoid ``(x0 + vx t, y0 + a sin(w t))``."""
    x0, vx, y0, a, w = p.x0, p.vx, p.y0, p.amplitude, p.omega
    s, c = sin(w * t), cos(w * t)
    aw = a * w
    return (x0 + vx * t, y0 + a * s, vx, aw * c, 0.0, -aw * w * s, 0.0, -aw * w * w * c)


def circle_jet(p: CirclePath, t: float) -> Jet:
    """The circle of radius r about (cx, cy) at angular rate k."""
    cx, cy, r, k, phase = p.cx, p.cy, p.radius, p.rate, p.phase
    theta = phase + k * t
    c, s = cos(theta), sin(theta)
    rk, rk2, rk3 = r * k, r * k * k, r * k * k * k
    return (cx + r * c, cy + r * s, -rk * s, rk * c, -rk2 * c, -rk2 * s, rk3 * s, -rk3 * c)


def figure_eight_jet(p: FigureEightPath, t: float) -> Jet:
    """The lemniscate ``(cx + a sin wt, cy + a/2 sin 2wt)``."""
    cx, cy, a, w = p.cx, p.cy, p.amplitude, p.omega
    s1, c1 = sin(w * t), cos(w * t)
    s2, c2 = sin(2.0 * w * t), cos(2.0 * w * t)
    aw, aw2, aw3 = a * w, a * w * w, a * w * w * w
    return (
        cx + a * s1,
        cy + 0.5 * a * s2,
        aw * c1,
        aw * c2,
        -aw2 * s1,
        -2.0 * aw2 * s2,
        -aw3 * c1,
        -4.0 * aw3 * c2,
    )


def line_jet(p: LinePath, t: float) -> Jet:
    """The line from (x0, y0) at velocity (vx, vy)."""
    x0, y0, vx, vy = p.x0, p.y0, p.vx, p.vy
    return (x0 + vx * t, y0 + vy * t, vx, vy, 0.0, 0.0, 0.0, 0.0)


def spline_jet(p: SplinePath, t: float) -> Jet:
    """The waypoint spline (:class:`_Spline`): ``coef[i]`` on ``[knots[i], knots[i+1]]``."""
    knots, end = p.knots, p.end
    if t >= p.end_time:
        dt = t - p.end_time
        return (end[0] + end[2] * dt, end[1] + end[3] * dt, end[2], end[3], 0.0, 0.0, 0.0, 0.0)
    # bisect_right(knots, t) - 1, clipped at 0, written out so that it also compiles.
    lo, hi = 0, len(knots)
    while lo < hi:
        mid = (lo + hi) // 2
        if t < knots[mid]:
            hi = mid
        else:
            lo = mid + 1
    i = max(lo - 1, 0)
    tau = t - knots[i]
    c = p.coef[i]
    y0x, y0y, bx, by, cx, cy, ex, ey = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    return (
        y0x + (bx + (cx + ex * tau) * tau) * tau,
        y0y + (by + (cy + ey * tau) * tau) * tau,
        bx + (2.0 * cx + 3.0 * ex * tau) * tau,
        by + (2.0 * cy + 3.0 * ey * tau) * tau,
        2.0 * cx + 6.0 * ex * tau,
        2.0 * cy + 6.0 * ey * tau,
        6.0 * ex,
        6.0 * ey,
    )


@singledispatch
def path_jet(path: Any, t: float) -> Jet:
    """The jet of a built-in path's shape (:class:`SinusoidPath` ... :class:`SplinePath`) at
    time ``t``: what the compiled reference sampler evaluates."""
    raise TypeError(f"not a built-in path: {type(path).__name__}")


path_jet.register(SinusoidPath, sinusoid_jet)
path_jet.register(CirclePath, circle_jet)
path_jet.register(FigureEightPath, figure_eight_jet)
path_jet.register(LinePath, line_jet)
path_jet.register(SplinePath, spline_jet)


class _Sinusoid(Path):
    def __init__(self, x0: float, vx: float, y0: float, amplitude: float, omega: float) -> None:
        self.name = "sinusoid"
        self.shape = SinusoidPath(x0, vx, y0, amplitude, omega)
        self.period = _TWO_PI / omega

    def jet(self, t: float) -> Jet:
        return sinusoid_jet(self.shape, t)


class _Circle(Path):
    def __init__(
        self, center: tuple[float, float], radius: float, speed: float, phase: float
    ) -> None:
        self.name = "circle"
        rate = speed / radius
        self.shape = CirclePath(center[0], center[1], radius, rate, phase)
        self.period = _TWO_PI / rate

    def jet(self, t: float) -> Jet:
        return circle_jet(self.shape, t)


class _FigureEight(Path):
    def __init__(self, center: tuple[float, float], amplitude: float, period: float) -> None:
        self.name = "figure_eight"
        self.shape = FigureEightPath(center[0], center[1], amplitude, _TWO_PI / period)
        self.period = period

    def jet(self, t: float) -> Jet:
        return figure_eight_jet(self.shape, t)


class _Line(Path):
    def __init__(self, start: tuple[float, float], heading: float, speed: float) -> None:
        self.name = "line"
        self.shape = LinePath(
            start[0], start[1], speed * math.cos(heading), speed * math.sin(heading)
        )
        self.end_time = 0.0

    def jet(self, t: float) -> Jet:
        return line_jet(self.shape, t)


class _Spline(Path):
    """Natural cubic spline through waypoints in time, then a straight line.

    The natural end condition (``p'' = 0`` at both ends) makes the straight continuation
    after the last waypoint C2, so ``phi_r`` and ``v_r`` stay smooth there.
    """

    def __init__(self, points: Array, speed: float) -> None:
        self.name = "waypoints"
        chords = np.hypot(*np.diff(points, axis=0).T)
        knots = np.concatenate([[0.0], np.cumsum(chords / speed)])
        h = np.diff(knots)
        n = len(points)
        # Second derivatives M at the knots: the classic tridiagonal system with M_0 = M_n = 0.
        m = np.zeros((n, 2))
        if n > 2:
            A = np.zeros((n - 2, n - 2))
            idx = np.arange(n - 2)
            A[idx, idx] = 2.0 * (h[:-1] + h[1:])
            A[idx[1:], idx[:-1]] = h[1:-1]
            A[idx[:-1], idx[1:]] = h[1:-1]
            slopes = np.diff(points, axis=0) / h[:, None]
            m[1:-1] = np.linalg.solve(A, 6.0 * np.diff(slopes, axis=0))
        # p = y_i + b tau + c tau^2 + e tau^3 on [t_i, t_i+1], tau = t - t_i.
        b = np.diff(points, axis=0) / h[:, None] - h[:, None] * (2.0 * m[:-1] + m[1:]) / 6.0
        c = m[:-1] / 2.0
        e = np.diff(m, axis=0) / (6.0 * h[:, None])
        coef = [(*points[i], *b[i], *c[i], *e[i]) for i in range(n - 1)]
        self.end_time = float(knots[-1])
        hl = float(h[-1])
        y0x, y0y, bx, by, cx, cy, ex, ey = coef[-1]
        end = (
            y0x + (bx + (cx + ex * hl) * hl) * hl,
            y0y + (by + (cy + ey * hl) * hl) * hl,
            bx + (2.0 * cx + 3.0 * ex * hl) * hl,
            by + (2.0 * cy + 3.0 * ey * hl) * hl,
        )
        # Python lists: scalar indexing of lists is several times cheaper than of arrays.
        self.shape = SplinePath(knots.tolist(), coef, end, self.end_time)

    def jet(self, t: float) -> Jet:
        return spline_jet(self.shape, t)


def sinusoid(
    *,
    x0: float = 0.3,
    vx: float = 0.2,
    y0: float = 0.5,
    amplitude: float = 0.25,
    omega: float = 0.2 * math.pi,
) -> Path:
    """The paper's path ``x_r = vx t + x0``, ``y_r = y0 + amplitude sin(omega t)``.

    Defaults are the paper's ``x_r = 0.2 t + 0.3``, ``y_r = 0.5 + 0.25 sin(0.2 pi t)``.

    Args:
        x0, y0: position at t = 0 (m).
        vx: forward speed along x (m/s), > 0.
        amplitude: lateral amplitude (m).
        omega: angular frequency (rad/s), > 0; ``p'`` has period ``2 pi / omega`` (10 s).
    """
    return _Sinusoid(
        FINITE.require("x0", x0),
        POSITIVE.require("vx", vx),
        FINITE.require("y0", y0),
        FINITE.require("amplitude", amplitude),
        POSITIVE.require("omega", omega),
    )


def circle(
    *,
    center: Sequence[float] = (0.0, 0.0),
    radius: float = 1.0,
    speed: float = 0.2,
    phase: float = -0.5 * math.pi,
) -> Path:
    """Counter-clockwise circle ``p = center + radius (cos th, sin th)``.

    ``th = phase + (speed / radius) t``.

    The default phase starts the path at ``center + (0, -radius)`` with its tangent along +x,
    the heading of a robot starting at ``(0, 0, 0)``.

    Args:
        center: ``(x, y)`` of the centre (m).
        radius: m, > 0. With an offset ``d`` the reference robot needs ``radius > d``.
        speed: path speed of Pc (m/s), > 0.
        phase: polar angle of the start point (rad).
    """
    return _Circle(
        _point("center", center),
        POSITIVE.require("radius", radius),
        POSITIVE.require("speed", speed),
        FINITE.require("phase", phase),
    )


def figure_eight(
    *,
    center: Sequence[float] = (0.0, 0.0),
    amplitude: float = 1.0,
    period: float = 40.0,
) -> Path:
    """Lemniscate of Gerono ``x = cx + a sin(W t)``, ``y = cy + (a/2) sin(2 W t)``.

    ``W = 2 pi / period``.

    Starts at ``center`` heading at 45 degrees; the first lobe (x > cx) is clockwise, the second
    counter-clockwise. With the defaults the speed is 0.16 to 0.22 m/s and the smallest radius
    of curvature is ``a`` (1 m, at the lobe tips).

    Args:
        center: ``(x, y)`` of the crossing point (m).
        amplitude: ``a``, half the width along x (m), > 0; the height is ``a``.
        period: time of one full figure (s), > 0.
    """
    return _FigureEight(
        _point("center", center),
        POSITIVE.require("amplitude", amplitude),
        POSITIVE.require("period", period),
    )


def line(*, start: Sequence[float] = (0.3, 0.5), heading: float = 0.0, speed: float = 0.2) -> Path:
    """Straight line ``p = start + speed t (cos heading, sin heading)``.

    Args:
        start: ``(x, y)`` at t = 0 (m).
        heading: direction of travel (rad).
        speed: m/s, > 0.
    """
    return _Line(
        _point("start", start), FINITE.require("heading", heading), POSITIVE.require("speed", speed)
    )


def waypoints(*, points: ArrayLike, speed: float = 0.2) -> Path:
    """A C2 path through ``points`` at roughly constant speed, then straight on.

    A natural cubic spline in time with knot times ``cumsum(chord length) / speed``, so the
    path speed is close to ``speed`` (exactly, for collinear points). After the last point the
    path continues along the final tangent at constant velocity, so the reference is defined
    for all ``t >= 0``.

    Args:
        points: ``(n, 2)`` waypoints (m), ``n >= 2``, consecutive points distinct; the first is
            the position at t = 0.
        speed: nominal path speed (m/s), > 0.
    """
    try:
        pts = np.array(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"points must be an (n, 2) array of numbers, got {points!r}") from exc
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got shape {pts.shape}")
    if len(pts) < 2:
        raise ValueError(f"points needs at least 2 waypoints, got {len(pts)}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points must be finite")
    if np.any(np.hypot(*np.diff(pts, axis=0).T) == 0.0):
        raise ValueError("points: consecutive waypoints must differ")
    return _Spline(pts, POSITIVE.require("speed", speed))


# -- reference robots --------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class ReferenceSample:
    """The reference robot at one time.

    Attributes:
        q: ``(3,)`` ``(x_r, y_r, phi_r)``: pose of the reference robot's Pc (m, m, rad);
            ``phi_r`` is continuous in time, not wrapped.
        v: ``(2,)`` ``(u_r, w_r)``: forward speed of its P0 and yaw rate (m/s, rad/s).
        v_dot: ``(2,)`` ``(u_r', w_r')`` (m/s^2, rad/s^2).
    """

    q: Array
    v: Array
    v_dot: Array

    def row(self) -> Row:
        """The sample as the 7 floats ``(x_r, y_r, phi_r, u_r, w_r, u_r', w_r')`` the step
        loop passes a controller (a row of its reference block)."""
        return (*self.q.tolist(), *self.v.tolist(), *self.v_dot.tolist())

    @classmethod
    def from_row(cls, row: Sequence[float]) -> ReferenceSample:
        """The sample of a row of 7 floats (:meth:`row`)."""
        return cls(np.array(row[0:3]), np.array(row[3:5]), np.array(row[5:7]))


Row = tuple[float, float, float, float, float, float, float]
"""A reference sample as the step loop holds it: ``(x_r, y_r, phi_r, u_r, w_r, u_r', w_r')``."""


def sample_row(reference: Reference, t: float) -> Row:
    """The reference at ``t`` (s) as a :data:`Row`: a :class:`PathReference`'s own floats, or
    any :class:`Reference`'s sample."""
    fast = getattr(reference, "sample_tuple", None)
    return fast(t) if fast is not None else reference.sample(t).row()


@runtime_checkable
class Reference(Protocol):
    """A reference robot of eq. 4: what the controllers track."""

    name: str

    def sample(self, t: float) -> ReferenceSample:
        """The reference at time ``t >= 0`` (s)."""
        ...

    def path(self, t_end: float, n: int = 500) -> Array:
        """``(n, 2)`` points ``(x_r, y_r)`` (m) at ``linspace(0, t_end, n)``, for plotting."""
        ...


def soft_start_clock(t: float, ramp: float) -> tuple[float, float, float]:
    """The reference's own clock under a soft start of ``ramp`` s (module docstring):
    ``(sigma, sigma', sigma'')`` at time ``t`` (s, 1, 1/s); ``ramp > 0``.

    ``sigma' = 3 s^2 - 2 s^3`` with ``s = t / ramp`` up to ``ramp``, then 1; ``sigma`` its
    integral, ``ramp (s^3 - s^4 / 2)``, then ``t - ramp / 2``."""
    if t >= ramp:
        return t - 0.5 * ramp, 1.0, 0.0
    s = t / ramp
    s2 = s * s
    return ramp * s2 * s * (1.0 - 0.5 * s), s2 * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s) / ramp


def slowed(
    sample: tuple[float, float, float, float, float, float, float], rate: float, accel: float
) -> tuple[float, float, float, float, float, float, float]:
    """A reference sample ``(x_r, y_r, phi_r, u_r, w_r, u_r', w_r')`` taken at ``sigma`` on
    a clock of rate ``sigma' = rate`` and ``sigma'' = accel``: the pose as it is, the
    velocities times the rate, the accelerations by the chain rule (module docstring)."""
    x, y, phi, u, w, u_dot, w_dot = sample
    rate2 = rate * rate
    return x, y, phi, rate * u, rate * w, accel * u + rate2 * u_dot, accel * w + rate2 * w_dot


def reference_from_jet(
    jet: Jet,
    t: float,
    period: float,
    turn: float,
    inv_h: float,
    h: float,
    d: float,
    inv_d: float,
    phis: Sequence[float] | Array,
    ws: Sequence[float] | Array,
) -> tuple[float, float, float, float, float, float, float]:
    """The reference robot of eq. 4 at ``t``, from the path's ``jet`` and the heading table.

    Returns ``(x_r, y_r, phi_r, u_r, w_r, u_r', w_r')`` (:meth:`PathReference.sample`).
    ``period`` is 0 unless the table covers one period and repeats (``turn``: the heading
    gained per period); ``phis``/``ws`` are the nodes' ``phi_r`` and ``w_r`` at steps of
    ``h = 1 / inv_h`` s, covering ``t`` (the caller extends them).
    """
    x, y, dx, dy, ddx, ddy, dddx, dddy = jet
    if period > 0.0:
        n_periods = floor(t / period)
        local = t - n_periods * period
        offset = n_periods * turn
    else:
        local, offset = t, 0.0
    pos = local * inv_h
    k = int(pos)
    if k + 1 >= len(phis):  # rounding at the end of a period
        k = len(phis) - 2
    if d > 0.0:
        # Cubic Hermite on [t_k, t_k+1] with slopes w_r = phi_r' (an O(h^4) interpolant).
        s = pos - k
        s2 = s * s
        s3 = s2 * s
        phi = (
            (2.0 * s3 - 3.0 * s2 + 1.0) * phis[k]
            + (s3 - 2.0 * s2 + s) * h * ws[k]
            + (3.0 * s2 - 2.0 * s3) * phis[k + 1]
            + (s3 - s2) * h * ws[k + 1]
            + offset
        )
    else:
        tan = tangent(dx, dy)
        phi = tan + _TWO_PI * round((phis[k] + offset - tan) / _TWO_PI)
    u, w, u_dot, w_dot = reference_velocity(phi, dx, dy, ddx, ddy, dddx, dddy, d, inv_d)
    return x, y, phi, u, w, u_dot, w_dot


class ReferenceTable(NamedTuple):
    """A built-in path and the heading table of its reference robot, as numbers (what
    :func:`reference_block` samples; :meth:`PathReference.compiled`).

    Attributes:
        path: the path's shape (:class:`SinusoidPath` ... :class:`SplinePath`).
        period, turn, inv_h, h, d, inv_d, phis, ws: the table's arguments of
            :func:`reference_from_jet`.
        soft_start: the soft start's ramp (s), 0 for none (:func:`soft_start_clock`).
    """

    path: Any
    period: float
    turn: float
    inv_h: float
    h: float
    d: float
    inv_d: float
    phis: Array
    ws: Array
    soft_start: float


def reference_block(table: ReferenceTable, k0: int, dt: float, out: Any) -> None:
    """``out[i] = reference at (k0 + i) dt`` for every row of ``out`` ``(n, 7)``, compiled:
    the built-in path's jet (:func:`path_jet`) and the heading table."""
    tb = table
    soft = tb.soft_start > 0.0
    for i in range(out.shape[0]):
        t = (k0 + i) * dt
        rate = accel = 0.0
        if soft:
            t, rate, accel = soft_start_clock(t, tb.soft_start)
        jet = path_jet(tb.path, t)
        r = reference_from_jet(jet, t, tb.period, tb.turn, tb.inv_h, tb.h, tb.d, tb.inv_d,
                               tb.phis, tb.ws)  # fmt: skip
        if soft:
            r = slowed(r, rate, accel)
        for j in range(7):
            out[i, j] = r[j]


class PathReference:
    """The reference robot of eq. 4 whose Pc follows ``path`` exactly.

    For ``d > 0`` the heading ``phi_r`` solves the heading ODE
    ``d phi_r' = -x_r' sin(phi_r) + y_r' cos(phi_r)`` (module docstring). It is integrated
    once with classic RK4 on a fixed grid (``step_s``, 1 ms by default; smaller if
    ``d / max|p'|`` calls for it) and evaluated between grid nodes by cubic Hermite
    interpolation with the node slopes ``phi_r' = w_r``; ``u_r, w_r, u_r', w_r'`` then follow
    in closed form from ``phi_r`` and the analytic ``p', p''``. That makes ``x_r', y_r'`` of
    eq. 4 exact for the returned ``phi_r`` and ``phi_r' = w_r`` accurate to the
    interpolation error (about 1e-10 rad/s at 1 ms). For ``d = 0`` ``phi_r`` is the path
    tangent, evaluated exactly; the grid only keeps it continuous across +-pi.

    The grid is deterministic (its nodes are ``k * step``) and extended on demand, so
    :meth:`sample` gives the same value for a given ``t`` whatever was asked before.

    Args:
        path: the path of Pc.
        d: offset from the axle midpoint P0 forward to Pc (m), >= 0.
        phi0: initial heading ``phi_r(0)``. For ``d = 0`` eq. 4 fixes it to the tangent, so
            only the strings are accepted (and all mean the tangent). For ``d > 0``:

            - ``"periodic"``: the periodic orbit of the heading ODE; needs ``path.period``.
              The fixed point of the one-period map is found by the secant method. The
              heading table then covers one period and repeats (plus the path's net turns).
            - ``"tangent"``: the path tangent ``atan2(y_r'(0), x_r'(0))``; the heading then
              converges to the periodic orbit (if any) at the rate ``u_r / d``.
            - ``"auto"`` (default): ``"periodic"`` for periodic paths, ``"tangent"`` otherwise
              (for a line the tangent *is* the steady state).
            - a number (rad).
        step_s: grid step (s) of the heading table, > 0.
        horizon_s: precompute the table up to this time (s) at construction instead of
            lazily; it is still extended beyond on demand.
        soft_start: start from rest over this time (s), 0 for none (module docstring).

    Raises:
        ValueError: on bad arguments, if there is no periodic heading orbit, or if the
            reference robot would have to drive backwards (``u_r <= 0``: path curvature
            too high for ``d``). For non-periodic paths the check covers the curved part
            (up to ``path.end_time``) at construction; for periodic paths started off the
            orbit it is made as the table is extended.
    """

    def __init__(
        self,
        path: Path,
        d: float,
        *,
        phi0: str | float = "auto",
        step_s: float = DEFAULT_STEP_S,
        horizon_s: float | None = None,
        soft_start: float = 0.0,
    ) -> None:
        if not isinstance(path, Path):
            raise ValueError(f"path must be a Path, got {path!r}")
        self.soft_start = NON_NEGATIVE.require("soft_start", soft_start)
        self.curve = path
        self.name = path.name
        self.d = NON_NEGATIVE.require("d", d)
        step = POSITIVE.require("step_s", step_s)
        if horizon_s is not None:
            horizon_s = NON_NEGATIVE.require("horizon_s", horizon_s)
        if isinstance(phi0, str):
            if phi0 not in ("auto", "periodic", "tangent"):
                raise ValueError(
                    f"phi0 must be 'auto', 'periodic', 'tangent' or a number, got {phi0!r}"
                )
            if phi0 == "periodic" and path.period is None:
                raise ValueError(f"phi0='periodic' needs a periodic path; {path.name} is not")
        else:
            phi0 = FINITE.require("phi0", phi0)
            if self.d == 0.0:
                raise ValueError("phi0 cannot be chosen when d = 0: the heading is the tangent")

        if self.d > 0.0:
            # RK4 on d phi' = -u phi + ... is accurate only for h u / d well below 1.
            step = min(step, 0.25 * self.d / self._max_speed())
        self._inv_d = 1.0 / self.d if self.d > 0.0 else 0.0
        self._h = self._inv_h = 0.0  # set by _set_step below
        _, _, dx0, dy0, *_ = path.jet(0.0)
        tangent0 = math.atan2(dy0, dx0)

        self._phi: array[float] = array("d")  # phi_r at the nodes k * step (rad)
        self._w: array[float] = array("d")  # w_r = phi_r' at the nodes (rad/s)
        self._period: float | None = None  # set when the table covers one period and repeats
        self._turn = 0.0  # phi_r(t + T) - phi_r(t) on the periodic orbit (rad)
        if path.period is not None and (phi0 in ("auto", "periodic") or self.d == 0.0):
            n = math.ceil(path.period / step - 1e-9)
            self._set_step(path.period / n)  # a whole number of steps per period
            velocities = self._velocities(0, n)
            start = tangent0 if self.d == 0.0 else self._periodic_heading(tangent0, velocities)
            self._start(start)
            self._extend(n, velocities)
            self._turn = _TWO_PI * round((self._phi[-1] - self._phi[0]) / _TWO_PI)
            self._period = path.period
        else:
            self._set_step(step)
            self._start(tangent0 if isinstance(phi0, str) or self.d == 0.0 else phi0)
            # Non-periodic paths are straight after end_time, where u_r only grows: building
            # the table that far checks u_r > 0 for all t at construction.
            horizon = max(horizon_s or 0.0, 0.0 if path.period is not None else path.end_time)
            self._ensure(horizon)
        self.phi0: float = self._phi[0]
        """The initial heading ``phi_r(0)`` actually used (rad)."""

    def _set_step(self, h: float) -> None:
        self._h = h
        self._inv_h = 1.0 / h

    # -- construction --------------------------------------------------------------------
    def _max_speed(self) -> float:
        """An estimate of ``max |p'|`` (m/s) over the part of the path that differs."""
        span = self.curve.period if self.curve.period is not None else self.curve.end_time
        times = np.linspace(0.0, span, 2001)
        jets = self.curve.evaluate(times)
        return max(float(np.max(np.hypot(jets[:, 1, 0], jets[:, 1, 1]))), 1e-9)

    def _velocities(self, k0: int, n: int) -> tuple[list[float], list[float]]:
        """``p'`` at ``(k0 + j/2) h``, ``j = 0..2n``: the nodes and midpoints (RK4 stages)."""
        h = self._h
        jet = self.curve.jet
        vx: list[float] = []
        vy: list[float] = []
        for j in range(2 * n + 1):
            jt = jet((k0 + 0.5 * j) * h)
            vx.append(jt[2])
            vy.append(jt[3])
        return vx, vy

    def _integrate(
        self, phi: float, vx: list[float], vy: list[float], out: list[float] | None = None
    ) -> float:
        """RK4 of the heading ODE over ``len(vx) // 2`` steps; returns the final ``phi_r``.

        With ``out``, the node values ``phi_r`` are appended to it (the start excluded).
        """
        h, inv_d = self._h, self._inv_d
        for j in range(0, len(vx) - 1, 2):
            ax, ay, mx, my, bx, by = vx[j], vy[j], vx[j + 1], vy[j + 1], vx[j + 2], vy[j + 2]
            k1 = heading_rate(phi, ax, ay, inv_d)
            k2 = heading_rate(phi + 0.5 * h * k1, mx, my, inv_d)
            k3 = heading_rate(phi + 0.5 * h * k2, mx, my, inv_d)
            k4 = heading_rate(phi + h * k3, bx, by, inv_d)
            phi += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if out is not None:
                out.append(phi)
        return phi

    def _periodic_heading(self, guess: float, velocities: tuple[list[float], list[float]]) -> float:
        """Fixed point of the one-period map of the heading ODE (modulo the path's turns)."""
        vx, vy = velocities

        def residual(phi: float) -> float:
            return self._integrate(phi, vx, vy) - phi

        # The flow contracts at the rate u_r / d, so one map iteration from the tangent is
        # already close; the net turn count (0 for sinusoid and figure-eight, 1 for a circle)
        # is read off that first iteration, then the secant method polishes the fixed point.
        r0 = residual(guess)
        turn = _TWO_PI * round(r0 / _TWO_PI)
        a, fa = guess, r0 - turn
        b = a + fa
        fb = residual(b) - turn
        for _ in range(50):
            if abs(fb) < 1e-13 or fb == fa:
                break
            a, fa, b = b, fb, b - fb * (b - a) / (fb - fa)
            fb = residual(b) - turn
        if not abs(fb) < 1e-9:
            raise ValueError(
                f"no periodic heading orbit for path {self.curve.name} with d = {self.d} m "
                f"(residual {fb:.3g} rad); is the path curvature above 1/d?"
            )
        return b

    def _start(self, phi0: float) -> None:
        """Store the first node, ``phi_r(0) = phi0``."""
        _, _, vx, vy, *_ = self.curve.jet(0.0)
        self._store([phi0], [vx], [vy], 0)

    def _extend(self, n: int, velocities: tuple[list[float], list[float]] | None = None) -> None:
        """Extend the table by ``n`` RK4 steps (``velocities`` from :meth:`_velocities`)."""
        k0 = len(self._phi) - 1
        vx, vy = velocities if velocities is not None else self._velocities(k0, n)
        phis: list[float] = []
        self._integrate_nodes(self._phi[-1], vx, vy, phis)
        self._store(phis, vx[2::2], vy[2::2], k0 + 1)

    def _integrate_nodes(
        self, phi: float, vx: list[float], vy: list[float], out: list[float]
    ) -> None:
        if self.d > 0.0:
            self._integrate(phi, vx, vy, out)
        else:
            # d = 0: the tangent, unwrapped against the previous node.
            for j in range(2, len(vx), 2):
                tan = tangent(vx[j], vy[j])
                prev = out[-1] if out else phi
                out.append(tan + _TWO_PI * round((prev - tan) / _TWO_PI))

    def _store(self, phis: list[float], vx: list[float], vy: list[float], k_first: int) -> None:
        for j, phi in enumerate(phis):
            ax, ay = vx[j], vy[j]
            if self.d > 0.0:
                u = ax * math.cos(phi) + ay * math.sin(phi)
                w = heading_rate(phi, ax, ay, self._inv_d)
                if not u > 0.0:
                    raise ValueError(
                        f"the reference robot on path {self.curve.name} with d = {self.d} m "
                        f"would drive backwards at t = {(k_first + j) * self._h:.3f} s "
                        f"(u_r = {u:.3g} m/s): the path curvature is too high for d"
                    )
            else:
                speed2 = ax * ax + ay * ay
                if not speed2 > 0.0:
                    raise ValueError(
                        f"path {self.curve.name} stops at t = {(k_first + j) * self._h:.3f} s: "
                        "the heading is undefined for d = 0"
                    )
                w = 0.0  # not used for d = 0 (sample() evaluates the tangent exactly)
            self._phi.append(phi)
            self._w.append(w)

    def _ensure(self, t: float) -> None:
        """Extend the table so that it covers ``[0, t]`` (plus one step)."""
        needed = int(t * self._inv_h) + 2
        have = len(self._phi)
        if needed > have:
            # Grow geometrically: amortised cost per sample stays O(1) for a long run.
            self._extend(max(needed - have, have, 1000))

    # -- evaluation ----------------------------------------------------------------------
    def sample(self, t: float) -> ReferenceSample:
        """The reference at time ``t >= 0`` (s): pose (eq. 4), velocity and acceleration.

        Cost: a few microseconds (one path evaluation, a table lookup, three small arrays);
        the first call past the end of a lazily built table extends it, doubling its length.
        """
        x, y, phi, u, w, u_dot, w_dot = self.sample_tuple(t)
        return ReferenceSample(np.array((x, y, phi)), np.array((u, w)), np.array((u_dot, w_dot)))

    def sample_tuple(self, t: float) -> tuple[float, float, float, float, float, float, float]:
        """:meth:`sample` as plain floats ``(x_r, y_r, phi_r, u_r, w_r, u_r', w_r')``."""
        if not 0.0 <= t < math.inf:
            raise ValueError(f"t must be finite and >= 0, got {t!r}")
        if self._period is None and int(t * self._inv_h) + 1 >= len(self._phi):
            self._ensure(t)
        if self.soft_start > 0.0:
            t, rate, accel = soft_start_clock(t, self.soft_start)
            return slowed(reference_from_jet(self.curve.jet(t), t, *self._table()), rate, accel)
        return reference_from_jet(self.curve.jet(t), t, *self._table())

    def _table(self) -> tuple[Any, ...]:
        """The heading table's arguments of :func:`reference_from_jet` after ``jet`` and ``t``."""
        period = 0.0 if self._period is None else self._period
        return (period, self._turn, self._inv_h, self._h, self.d, self._inv_d, self._phi, self._w)

    @property
    def compilable(self) -> bool:
        """Whether the path is a built-in one, whose jet :func:`path_jet` computes."""
        return type(getattr(self.curve, "shape", None)) in path_jet.registry

    def compiled(self, t_end: float) -> ReferenceTable:
        """Everything :func:`reference_block` needs to sample up to ``t_end`` (s) compiled.

        Extends the heading table to cover ``t_end`` first; the table's arrays are copies.
        """
        if not self.compilable:
            raise TypeError(f"path {type(self.curve).__name__} has no compiled jet")
        if self._period is None and int(t_end * self._inv_h) + 1 >= len(self._phi):
            self._ensure(t_end)
        shape = self.curve.shape  # type: ignore[attr-defined]
        if isinstance(shape, SplinePath):  # arrays, where Python indexes lists faster
            shape = SplinePath(
                np.asarray(shape.knots, dtype=np.float64),
                np.asarray(shape.coef, dtype=np.float64),
                np.asarray(shape.end, dtype=np.float64),
                float(shape.end_time),
            )
        period, turn, inv_h, h, d, inv_d, _, _ = self._table()
        return ReferenceTable(
            shape, period, turn, inv_h, h, d, inv_d,
            np.array(self._phi, dtype=np.float64), np.array(self._w, dtype=np.float64),
            self.soft_start,
        )  # fmt: skip

    def path(self, t_end: float, n: int = 500) -> Array:
        """``(n, 2)`` points ``(x_r, y_r)`` (m) at ``linspace(0, t_end, n)``, for plotting."""
        t_end = NON_NEGATIVE.require("t_end", t_end)
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            raise ValueError(f"n must be an integer >= 2, got {n!r}")
        times = np.linspace(0.0, t_end, n)
        if self.soft_start > 0.0:
            times = np.array([soft_start_clock(float(t), self.soft_start)[0] for t in times])
        return self.curve.evaluate(times)[:, 0, :]


# -- factory -----------------------------------------------------------------------------
_PATHS: dict[str, Callable[..., Path]] = {
    "sinusoid": sinusoid,
    "circle": circle,
    "figure_eight": figure_eight,
    "line": line,
    "waypoints": waypoints,
}
_REFERENCE_OPTIONS = ("phi0", "step_s", "horizon_s", "soft_start")


def make_reference(kind: str, d: float, **kwargs: Any) -> PathReference:
    """Build the reference robot of eq. 4 for a path kind of :data:`REFERENCE_KINDS`.

    ``kwargs`` are the keyword arguments of the path constructor (:func:`sinusoid`,
    :func:`circle`, :func:`figure_eight`, :func:`line`, :func:`waypoints`) plus the options
    ``phi0``, ``step_s``, ``horizon_s``, ``soft_start`` of :class:`PathReference`.

    Raises:
        ValueError: naming the kind or argument on an unknown kind, an unknown argument, or a
            bad value.
    """
    if kind not in _PATHS:
        raise ValueError(f"reference kind must be one of {list(REFERENCE_KINDS)}, got {kind!r}")
    make_path = _PATHS[kind]
    path_args = list(inspect.signature(make_path).parameters)
    unknown = sorted(set(kwargs) - set(path_args) - set(_REFERENCE_OPTIONS))
    if unknown:
        raise ValueError(
            f"unknown argument(s) {unknown} for reference kind {kind!r}; "
            f"valid: {path_args + list(_REFERENCE_OPTIONS)}"
        )
    if kind == "waypoints" and "points" not in kwargs:
        raise ValueError("reference kind 'waypoints' needs the argument 'points'")
    options = {key: kwargs.pop(key) for key in _REFERENCE_OPTIONS if key in kwargs}
    return PathReference(make_path(**kwargs), d, **options)


__all__ = [
    "DEFAULT_STEP_S",
    "REFERENCE_KINDS",
    "Jet",
    "Path",
    "PathReference",
    "Reference",
    "ReferenceSample",
    "circle",
    "figure_eight",
    "line",
    "make_reference",
    "sinusoid",
    "waypoints",
]
