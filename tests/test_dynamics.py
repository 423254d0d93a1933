"""The analytic model (eqs. 1-3) against closed-form solutions and conservation laws."""

from __future__ import annotations

import numpy as np
import pytest

from wmr_mujoco import dynamics
from wmr_mujoco.params import DYNAMIC_MODELS, DynamicModel, RobotParams

PAPER = RobotParams()
DT = 1e-3


def test_kinematics_satisfies_rolling_constraint() -> None:
    """Eq. 1 has no lateral velocity of P0, for any pose and velocity (batched)."""
    rng = np.random.default_rng(0)
    q = rng.uniform(-5, 5, size=(1000, 3))
    v = rng.uniform(-3, 3, size=(1000, 2))
    for d in (0.0, 0.3, 1.7):
        q_dot = dynamics.kinematics(q, v, d)
        assert q_dot.shape == (1000, 3)
        np.testing.assert_allclose(dynamics.lateral_slip(q, q_dot, d), 0.0, atol=1e-12)
        # ... and the forward speed of P0 along the heading is u.
        phi = q[:, 2]
        p0_dot = q_dot[:, :2] + d * q_dot[:, 2:3] * np.stack([np.sin(phi), -np.cos(phi)], -1)
        forward = p0_dot[:, 0] * np.cos(phi) + p0_dot[:, 1] * np.sin(phi)
        np.testing.assert_allclose(forward, v[:, 0], atol=1e-12)


def test_lateral_slip_detects_sideways_motion() -> None:
    # Pure sideways velocity of Pc at phi = 0 and no rotation: P0 slips at 0.4 m/s.
    assert dynamics.lateral_slip([0, 0, 0], [0, 0.4, 0], 0.3) == pytest.approx(0.4)


@pytest.mark.parametrize("model", DYNAMIC_MODELS)
def test_straight_line_closed_form(model: DynamicModel) -> None:
    """Equal constant torques from rest: ``u(t) = 2 tau t / (r M11)``, w = 0, heading kept."""
    tau, n = 1.5, 3000
    traj = dynamics.simulate(np.zeros(5), lambda t, x: (tau, tau), DT, n, PAPER, model)
    t = traj.time
    u_exact = 2 * tau * t / (PAPER.r * PAPER.M(model)[0, 0])
    np.testing.assert_allclose(traj.states[:, 3], u_exact, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(traj.states[:, 4], 0.0, atol=1e-15)
    np.testing.assert_allclose(traj.states[:, 0], 0.5 * u_exact * t, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(traj.states[:, 1:3], 0.0, atol=1e-15)


@pytest.mark.parametrize("model", DYNAMIC_MODELS)
def test_pure_spin_closed_form_d0(model: DynamicModel) -> None:
    """d = 0, opposite torques: ``w(t) = 2 b tau t / (r M22)``, u = 0, Pc = P0 stays put."""
    p = PAPER.replace(d=0.0)
    tau, n = 0.5, 3000
    traj = dynamics.simulate(np.zeros(5), lambda t, x: (tau, -tau), DT, n, p, model)
    w_exact = 2 * p.b * tau * traj.time / (p.r * p.M(model)[1, 1])
    np.testing.assert_allclose(traj.states[:, 4], w_exact, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(traj.states[:, 2], 0.5 * w_exact * traj.time, rtol=1e-9)
    np.testing.assert_allclose(traj.states[:, [0, 1, 3]], 0.0, atol=1e-15)


@pytest.mark.parametrize("model", ["physical", "physical_wheels"])
def test_spin_with_offset_pushes_forward(model: DynamicModel) -> None:
    """d > 0: ``M11 u' = m_c d w^2`` (NOTES) so a spin from rest drives P0 forward.

    Early on ``w ~ a t`` with ``a = 2 b tau / (r M22)``, so ``u ~ m_c d a^2 t^3 / (3 M11)``.
    """
    tau, n = 0.5, 200
    traj = dynamics.simulate(np.zeros(5), lambda t, x: (tau, -tau), DT, n, PAPER, model)
    M11, M22 = np.diag(PAPER.M(model))
    a = 2 * PAPER.b * tau / (PAPER.r * M22)
    t = traj.time[1:]
    u = traj.states[1:, 3]
    assert np.all(u > 0)
    np.testing.assert_allclose(u, PAPER.m_c * PAPER.d * a**2 * t**3 / (3 * M11), rtol=1e-3)
    # The printed model (C = 0) has no such push.
    printed = dynamics.simulate(np.zeros(5), lambda t, x: (tau, -tau), DT, n, PAPER, "printed")
    np.testing.assert_allclose(printed.states[:, 3], 0.0, atol=1e-15)


def _smooth_torque(t: float, x: np.ndarray) -> tuple[float, float]:
    return (2.0 + 3.0 * np.sin(1.3 * t), -1.0 + 4.0 * np.cos(0.7 * t))


@pytest.mark.parametrize("model", DYNAMIC_MODELS)
@pytest.mark.parametrize("d", [0.0, 0.3])
def test_energy_balance(model: DynamicModel, d: float) -> None:
    """Work of the wheel torques = change of kinetic energy (C does no work: v^T C v = 0).

    The power is integrated per RK4 step with Simpson's rule on the held torque (measured
    agreement ~1e-15; the stated tolerance is 1e-9 relative at dt = 1 ms).
    Every model balances with its own M (the printed one too: it has C = 0, constant M);
    the printed model's defect is in which M, tested below.
    """
    p = PAPER.replace(d=d)
    n = 2000
    traj = dynamics.simulate([0.0, 0.0, 0.0, 0.2, -0.1], _smooth_torque, DT, n, p, model)
    v0, v1 = traj.states[:-1, 3:], traj.states[1:, 3:]
    # Midpoint velocity of each step from a half step with the same held torque.
    mid = np.array(
        [
            dynamics.rk4_step(x, tau, (0.0, 0.0), DT / 2, p, model)[3:]
            for x, tau in zip(traj.states[:-1], traj.torques, strict=True)
        ]
    )
    power = [dynamics.input_power(v, traj.torques, p) for v in (v0, mid, v1)]
    work = float(np.sum(DT / 6 * (power[0] + 4 * power[1] + power[2])))
    energy = dynamics.kinetic_energy(traj.states, p, model)
    delta = float(energy[-1] - energy[0])
    assert abs(delta) > 1.0  # the test means something: the robot gains energy
    assert work == pytest.approx(delta, rel=1e-9)
    # The balance is sharp enough to tell the models apart: the energy of another M misses it.
    if d > 0:
        other: DynamicModel = "printed" if model != "printed" else "physical"
        e_other = dynamics.kinetic_energy(traj.states, p, other)
        assert abs(work - float(e_other[-1] - e_other[0])) > 1e-3 * abs(work)


def test_printed_and_physical_differ_only_when_d_nonzero() -> None:
    rng = np.random.default_rng(1)
    v = rng.uniform(-2, 2, size=(100, 2))
    tau = rng.uniform(-5, 5, size=(100, 2))
    p0 = PAPER.replace(d=0.0)
    np.testing.assert_allclose(
        dynamics.acceleration(v, tau, 0.0, p0, "printed"),
        dynamics.acceleration(v, tau, 0.0, p0, "physical"),
        rtol=1e-14,
        atol=1e-14,
    )
    a_printed = dynamics.acceleration(v, tau, 0.0, PAPER, "printed")
    a_physical = dynamics.acceleration(v, tau, 0.0, PAPER, "physical")
    # Both components differ (M22 = I - m d^2 vs I, and the Coriolis terms), for every sample.
    assert np.all(np.linalg.norm(a_printed - a_physical, axis=-1) > 1e-3)
    assert np.all(np.abs(a_printed - a_physical).max(axis=0) > 0.1)


def test_disturbance_enters_like_torque() -> None:
    """Eq. 16: tau_d is added to tau before B."""
    v, tau, tau_d = np.array([0.3, -0.2]), np.array([1.0, 2.0]), np.array([-0.5, 0.7])
    for model in DYNAMIC_MODELS:
        np.testing.assert_allclose(
            dynamics.acceleration(v, tau, tau_d, PAPER, model),
            dynamics.acceleration(v, tau + tau_d, 0.0, PAPER, model),
            rtol=1e-15,
        )


@pytest.mark.parametrize("model", DYNAMIC_MODELS)
@pytest.mark.parametrize("d", [0.0, 0.3])
def test_inverse_dynamics_inverts_acceleration(model: DynamicModel, d: float) -> None:
    p = PAPER.replace(d=d)
    rng = np.random.default_rng(2)
    v = rng.uniform(-2, 2, size=(50, 2))
    tau = rng.uniform(-5, 5, size=(50, 2))
    v_dot = dynamics.acceleration(v, tau, 0.0, p, model)
    np.testing.assert_allclose(dynamics.inverse_dynamics(v, v_dot, p, model), tau, rtol=1e-12)
    # and the other way round
    np.testing.assert_allclose(
        dynamics.acceleration(v, dynamics.inverse_dynamics(v, tau, p, model), 0.0, p, model),
        tau,
        rtol=1e-12,
        atol=1e-12,
    )


def test_uncertainty_eq17() -> None:
    nominal = PAPER.replace(m_c=25.0)
    tau = np.array([1.0, -2.0])
    delta = dynamics.uncertainty(tau, 0.0, PAPER, nominal, "printed")
    np.testing.assert_allclose(
        PAPER.E1("printed") @ tau, nominal.E1("printed") @ tau + delta, rtol=1e-14
    )
    np.testing.assert_allclose(dynamics.uncertainty(tau, 0.0, PAPER, PAPER), 0.0, atol=0)
