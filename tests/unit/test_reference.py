"""Tests of the reference robots (eq. 4): consistency, periodic heading, open-loop tracking."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import pytest

from wmr_mujoco.laws.dynamics import torque
from wmr_mujoco.laws.kinematics import pose_rate
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant.analytic import integrate
from wmr_mujoco.reference import (
    REFERENCE_KINDS,
    PathReference,
    Reference,
    ReferenceSample,
    make_reference,
    sinusoid,
    soft_start_clock,
    waypoints,
)
from wmr_mujoco.sim.kernel import fast

D = 0.3  # the paper's offset (m)
# A winding route with turns well inside 1/d for d = 0.3 m.
WAYPOINTS = [[0.3, 0.5], [1.5, 0.8], [2.5, 2.0], [3.0, 3.5], [4.5, 4.0], [6.0, 3.0]]
KIND_ARGS: dict[str, dict[str, Any]] = {
    "sinusoid": {},
    "circle": {},
    "figure_eight": {},
    "line": {"heading": 0.7},
    "waypoints": {"points": WAYPOINTS},
}
CASES = [(kind, d) for kind in REFERENCE_KINDS for d in (D, 0.0)]
# Times off the 1 ms grid and off the waypoint knots, across several periods and past the
# end of the waypoints (39 s), so lookups in later periods and table extension are covered.
TIMES = np.concatenate([[0.0], np.linspace(0.0123, 95.0, 41) + 1e-4 * math.sqrt(2.0)])


def build(kind: str, d: float, **options: Any) -> PathReference:
    return make_reference(kind, d=d, **KIND_ARGS[kind], **options)


@functools.cache
def shared(kind: str, d: float) -> PathReference:
    """One reference per case for the read-only checks (building waypoints costs ~0.1 s)."""
    return build(kind, d)


def test_kinds_have_arguments() -> None:
    assert set(KIND_ARGS) == set(REFERENCE_KINDS)


@pytest.mark.parametrize(("kind", "d"), CASES)
def test_sample_shapes_and_finite(kind: str, d: float) -> None:
    ref = shared(kind, d)
    assert isinstance(ref, Reference)
    assert ref.name == kind
    for t in TIMES:
        s = ref.sample(float(t))
        assert isinstance(s, ReferenceSample)
        assert s.q.shape == (3,)
        assert s.v.shape == (2,)
        assert s.v_dot.shape == (2,)
        for arr in (s.q, s.v, s.v_dot):
            assert np.all(np.isfinite(arr))
        assert s.v[0] > 0.0  # forward motion
    pts = ref.path(20.0, n=50)
    assert pts.shape == (50, 2)
    np.testing.assert_array_equal(pts[0], ref.sample(0.0).q[:2])


def central_difference(ref: PathReference, attr: str, t: float, eps: float = 1e-5) -> np.ndarray:
    plus = getattr(ref.sample(t + eps), attr)
    minus = getattr(ref.sample(t - eps), attr)
    return (plus - minus) / (2.0 * eps)


@pytest.mark.parametrize(("kind", "d"), CASES)
def test_satisfies_eq4(kind: str, d: float) -> None:
    """q_r' (central differences of the samples) equals S1(q_r) v_r of eq. 1 with the same d."""
    ref = shared(kind, d)
    for t in TIMES[1:]:
        s = ref.sample(float(t))
        expected = pose_rate(s.q[2], s.v[0], s.v[1], d)
        # Truncation ~eps^2 |q'''| ~ 1e-11, rounding ~1e-16 / eps ~ 1e-11, Hermite ~1e-10.
        np.testing.assert_allclose(central_difference(ref, "q", float(t)), expected, atol=1e-8)


@pytest.mark.parametrize(("kind", "d"), CASES)
def test_v_dot_is_derivative_of_v(kind: str, d: float) -> None:
    ref = shared(kind, d)
    for t in TIMES[1:]:
        s = ref.sample(float(t))
        np.testing.assert_allclose(central_difference(ref, "v", float(t)), s.v_dot, atol=1e-8)


def test_sinusoid_periodic_heading() -> None:
    """The periodic orbit of the paper's sinusoid starts near 0.405 rad, not at the 0.666 rad
    tangent (docs/modelling.md#reference-heading)."""
    ref = make_reference("sinusoid", d=D)
    tangent = math.atan2(0.25 * 0.2 * math.pi, 0.2)
    assert tangent == pytest.approx(0.6658, abs=1e-4)
    assert ref.phi0 == pytest.approx(0.4054, abs=1e-4)
    assert ref.sample(0.0).q[2] == ref.phi0
    # The 10 s period of p' is the period of phi_r.
    for t in (10.0, 20.0, 60.0):
        assert ref.sample(t).q[2] == pytest.approx(ref.phi0, abs=1e-10)
    assert ref.sample(63.7).q[2] == pytest.approx(ref.sample(3.7).q[2], abs=1e-10)
    # Independent check by another code path (a lazily integrated table on the plain 1 ms
    # grid): started on the tangent, the heading ODE contracts by ~5e-4 per period, so after
    # six periods it sits on the same orbit.
    from_tangent = make_reference("sinusoid", d=D, phi0="tangent")
    assert from_tangent.phi0 == pytest.approx(tangent, abs=1e-12)
    for t in (60.0, 63.7, 71.2):
        assert from_tangent.sample(t).q[2] == pytest.approx(ref.sample(t).q[2], abs=1e-9)


def test_circle_periodic_heading_is_analytic() -> None:
    """On a circle of radius R at speed V: sin(tangent - phi_r) = d / R, w_r = V / R."""
    radius, speed = 1.0, 0.2
    ref = make_reference("circle", d=D, radius=radius, speed=speed, phase=0.0)
    lag = math.asin(D / radius)
    for t in (0.0, 7.3, 100.0):
        s = ref.sample(t)
        tangent = 0.5 * math.pi + speed / radius * t
        assert s.q[2] == pytest.approx(tangent - lag, abs=1e-9)
        np.testing.assert_allclose(s.v, [speed * math.cos(lag), speed / radius], atol=1e-9)
        np.testing.assert_allclose(s.v_dot, [0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("d", [D, 0.0])
def test_line_heading_is_constant(d: float) -> None:
    ref = make_reference("line", d=d, heading=0.7, speed=0.3)
    for t in (0.0, 12.3, 150.0):
        s = ref.sample(t)
        np.testing.assert_allclose(s.q[2], 0.7, atol=1e-12)
        np.testing.assert_allclose(s.v, [0.3, 0.0], atol=1e-12)


def test_zero_offset_heading_is_tangent_and_continuous() -> None:
    """d = 0: phi_r = atan2(y', x') modulo 2 pi, unwrapped (a circle turns 2 pi per lap)."""
    ref = make_reference("circle", d=0.0, radius=0.5, speed=0.25, phase=0.0)
    period = 2.0 * math.pi * 0.5 / 0.25
    times = np.linspace(0.0, 3.0 * period, 3001)
    phi = np.array([ref.sample(float(t)).q[2] for t in times])
    np.testing.assert_allclose(phi, 0.5 * math.pi + 0.5 * times, atol=1e-9)
    fig8 = make_reference("figure_eight", d=0.0)
    for t in (1.0, 17.0, 33.0, 79.0):
        jet = fig8.curve.jet(t)
        wrapped = math.remainder(fig8.sample(t).q[2] - math.atan2(jet[3], jet[2]), 2 * math.pi)
        assert abs(wrapped) < 1e-12


def test_waypoints_pass_through_points_at_roughly_constant_speed() -> None:
    path = waypoints(points=WAYPOINTS, speed=0.2)
    chords = np.hypot(*np.diff(np.array(WAYPOINTS), axis=0).T)
    knots = np.concatenate([[0.0], np.cumsum(chords) / 0.2])
    np.testing.assert_allclose(path.evaluate(knots)[:, 0], WAYPOINTS, atol=1e-12)
    jets = path.evaluate(np.linspace(0.0, knots[-1] + 5.0, 4001))
    speed = np.hypot(jets[:, 1, 0], jets[:, 1, 1])
    assert np.all(np.abs(speed / 0.2 - 1.0) < 0.1)  # measured: 0.951 .. 1.077
    # C2 at the inner knots and at the end, where the straight continuation starts.
    for t in knots[1:]:
        before, after = path.evaluate([t - 1e-9, t + 1e-9])[:, :3]
        np.testing.assert_allclose(before, after, atol=1e-8)


def open_loop_error(refs: list[PathReference], params: RobotParams, duration: float) -> np.ndarray:
    """Max Pc position error (m), checked every 10 ms, of the robot fed the reference torques.

    Each reference is integrated by the analytic plant, started exactly on the reference,
    with no disturbance, RK4 at 1 ms, torques held over each step.

    The torque is taken at the step midpoint: holding tau(t_k + h/2) is the midpoint rule
    for the impulse of the varying reference torque, exact to O(h^3) per step, whereas
    holding tau(t_k) makes the robot lag by h/2 (measured on the paper's sinusoid: 7.9 mm
    after 60 s from the step start, 0.8 um from the midpoint).
    """
    dt = 1e-3
    n = round(duration / dt)
    coef = params.coefficients("physical_wheels")
    every = 10
    errors = []
    for r in refs:
        mid = [r.sample((k + 0.5) * dt) for k in range(n)]
        tau = np.array([torque(coef, *s.v, *s.v_dot) for s in mid])
        x0 = np.array([*r.sample(0.0).q, *r.sample(0.0).v, 0.0, 0.0])
        x = fast(integrate)(coef, params.d, dt, x0, tau, np.zeros((n, 2)))[::every, :2]
        assert np.all(np.isfinite(x))
        q_ref = np.array([r.sample(k * dt).q[:2] for k in range(0, n + 1, every)])
        errors.append(float(np.max(np.hypot(*(x - q_ref).T))))
    return np.array(errors)


@pytest.mark.parametrize(("d", "duration"), [(D, 60.0), (0.0, 30.0)])
def test_robot_on_reference_stays_on_it(d: float, duration: float) -> None:
    """Started on the reference, fed its torques, the robot stays within 1 mm.

    Measured (60 s, d = 0.3): sinusoid 8e-7 m, figure-eight 3e-8 m, waypoints 7e-8 m,
    circle and line 1e-11 m. d = 0 runs 30 s to keep the file fast; at 60 s the waypoints
    reach 4e-4 m (p''' jumps at the knots, so w_r' and the torque do too) and the others
    stay below 1e-6 m.
    """
    refs = [build(kind, d) for kind in REFERENCE_KINDS]
    errors = open_loop_error(refs, RobotParams().replace(d=d), duration)
    assert dict(zip(REFERENCE_KINDS, errors.tolist(), strict=True)) == {
        kind: pytest.approx(0.0, abs=1e-3) for kind in REFERENCE_KINDS
    }


def test_tangent_heading_is_inconsistent_for_nonzero_d() -> None:
    """The test above can fail: a robot on the tangent heading with d != 0 is not on eq. 4."""
    ref = make_reference("sinusoid", d=D)
    tangent = make_reference("sinusoid", d=0.0)  # same path, heading = tangent
    s, s_tan = ref.sample(3.0), tangent.sample(3.0)
    q_dot = np.array(pose_rate(s_tan.q[2], s_tan.v[0], s_tan.v[1], D))
    np.testing.assert_array_equal(s.q[:2], s_tan.q[:2])
    assert np.max(np.abs(q_dot[:2] - ref.curve.jet(3.0)[2:4])) > 0.01


@pytest.mark.parametrize(("kind", "d"), CASES)
def test_deterministic_and_independent_of_call_order(kind: str, d: float) -> None:
    first, second = build(kind, d), build(kind, d)
    eager = build(kind, d, horizon_s=100.0)
    late = [first.sample(float(t)) for t in TIMES[::-1]]  # far times first: one big extension
    for t, s_late in zip(TIMES, late[::-1], strict=True):
        for s in (second.sample(float(t)), eager.sample(float(t))):
            np.testing.assert_array_equal(s.q, s_late.q)
            np.testing.assert_array_equal(s.v, s_late.v)
            np.testing.assert_array_equal(s.v_dot, s_late.v_dot)


def test_samples_are_fresh_arrays() -> None:
    ref = make_reference("sinusoid", d=D)
    s = ref.sample(1.0)
    s.q[:] = 0.0
    assert ref.sample(1.0).q[0] == pytest.approx(0.5)


def test_path_constructor_returns_path_of_paper() -> None:
    jet = sinusoid().jet(2.5)
    assert jet[:2] == pytest.approx((0.2 * 2.5 + 0.3, 0.5 + 0.25 * math.sin(0.2 * math.pi * 2.5)))


@pytest.mark.parametrize(
    ("kind", "d", "kwargs", "match"),
    [
        ("spiral", D, {}, "spiral"),
        ("circle", D, {"radius": 0.0}, "radius"),
        ("circle", D, {"speed": -0.1}, "speed"),
        ("circle", D, {"radius": 0.25}, "periodic heading orbit"),  # radius < d
        ("circle", D, {"center": (0.0,)}, "center"),
        ("circle", D, {"radious": 1.0}, "radious"),
        ("sinusoid", D, {"vx": 0.0}, "vx"),
        ("sinusoid", D, {"omega": float("nan")}, "omega"),
        ("sinusoid", D, {"amplitude": True}, "amplitude"),
        ("figure_eight", D, {"period": 0.0}, "period"),
        ("figure_eight", D, {"amplitude": 0.4}, "backwards"),  # tip radius 0.4 m, d = 0.3 m
        ("line", D, {"speed": 0.0}, "speed"),
        ("line", D, {"phi0": "periodic"}, "periodic"),
        ("line", 0.0, {"phi0": 0.1}, "d = 0"),
        ("sinusoid", D, {"phi0": "upright"}, "phi0"),
        ("sinusoid", D, {"step_s": 0.0}, "step_s"),
        ("sinusoid", D, {"horizon_s": -1.0}, "horizon_s"),
        ("sinusoid", -0.1, {}, "d must be"),
        ("waypoints", D, {}, "points"),
        ("waypoints", D, {"points": [[0.0, 0.0]]}, "at least 2"),
        ("waypoints", D, {"points": [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]]}, "differ"),
        ("waypoints", D, {"points": [0.0, 1.0, 2.0]}, "shape"),
        ("waypoints", D, {"points": [[0.0, 0.0], [1.0, 1.0]], "speed": 0.0}, "speed"),
        ("waypoints", D, {"points": [[0, 0], [0.3, 0], [0.3, 0.3], [0, 0.3]]}, "backwards"),
    ],
)
def test_make_reference_errors(kind: str, d: float, kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_reference(kind, d=d, **kwargs)


def test_sample_rejects_negative_time() -> None:
    ref = make_reference("line", d=D)
    for t in (-1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match="t must be"):
            ref.sample(t)
    with pytest.raises(ValueError, match="n must be"):
        ref.path(1.0, n=1)


SOFT = 4.0  # a soft start (s)


@pytest.mark.parametrize(("kind", "d"), CASES)
def test_a_soft_start_keeps_eq4_and_starts_from_rest(kind: str, d: float) -> None:
    """A soft start is the same reference on a clock of its own: at rest at t = 0, eq. 4
    and v_r' = d/dt v_r hold throughout the ramp, and after it the reference is the one
    without a soft start, T/2 later (to the bit: the same samples at the same times)."""
    ref = build(kind, d, soft_start=SOFT)
    plain = shared(kind, d)
    start = ref.sample(0.0)
    np.testing.assert_array_equal(start.q, plain.sample(0.0).q)
    np.testing.assert_array_equal(start.v, [0.0, 0.0])
    np.testing.assert_array_equal(start.v_dot, [0.0, 0.0])  # sigma'' = 0 too: no jump
    for t in [*np.linspace(0.05, SOFT - 0.05, 13), SOFT + 1e-4, *TIMES[TIMES > SOFT]]:
        s = ref.sample(float(t))
        expected = pose_rate(s.q[2], s.v[0], s.v[1], d)
        np.testing.assert_allclose(central_difference(ref, "q", float(t)), expected, atol=1e-8)
        np.testing.assert_allclose(central_difference(ref, "v", float(t)), s.v_dot, atol=1e-7)
        if t >= SOFT:
            later = plain.sample(float(t) - SOFT / 2)
            for a, b in ((s.q, later.q), (s.v, later.v), (s.v_dot, later.v_dot)):
                np.testing.assert_array_equal(a, b)
        else:  # the reference at its own clock, slowed by the clock's rate; forwards
            sigma, rate, _ = soft_start_clock(float(t), SOFT)
            np.testing.assert_allclose(s.v, rate * plain.sample(sigma).v, rtol=1e-12)
            assert s.v[0] > 0.0


def test_a_soft_start_accelerates_smoothly_and_draws_the_same_path() -> None:
    ref = make_reference("line", d=D, soft_start=SOFT)
    speed = 0.2
    for t in (0.5, 1.0, 2.0, 3.0, 3.9):
        s = t / SOFT
        assert ref.sample(t).v[0] == pytest.approx(speed * (3 * s**2 - 2 * s**3), rel=1e-12)
    # The acceleration is continuous where the ramp ends (sigma'' -> 0).
    assert ref.sample(SOFT - 1e-6).v_dot[0] == pytest.approx(0.0, abs=1e-6)
    pts = ref.path(10.0, n=11)  # 10 s of a soft start cover 8 s of the path
    np.testing.assert_allclose(pts[-1], make_reference("line", d=D).sample(8.0).q[:2])
    with pytest.raises(ValueError, match="soft_start must be >= 0"):
        make_reference("line", d=D, soft_start=-1.0)
