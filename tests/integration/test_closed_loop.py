"""Closed loop: controllers, disturbances, measurement and the runner.

Every test states its known truth and tolerance. Durations are as short as the claim
allows; the analytic plant is used where MuJoCo adds nothing to the claim.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from wmr_mujoco import config, runner
from wmr_mujoco.control import (
    BUILTIN_CONTROLLERS,
    ControllerSpec,
    KinematicGains,
    TorqueGains,
    make_controller,
)
from wmr_mujoco.disturbances import Constant, Impulse, Noise, Scaled, Sinusoid, Step, Sum
from wmr_mujoco.laws.codes import DHatLaw, parse
from wmr_mujoco.laws.kinematics import pose_rate
from wmr_mujoco.laws.tracking import d_hat_rate, error_rate, tracking_error
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant import AnalyticPlant, MujocoPlant
from wmr_mujoco.reference import make_reference
from wmr_mujoco.sim import MujocoControlCallback, SimOptions, SimResult, simulate

P = RobotParams()


def run_analytic(
    spec: ControllerSpec | None = None,
    disturbance=None,
    *,
    duration: float = 30.0,
    dt: float = 1e-3,
    params: RobotParams = P,
) -> SimResult:
    return simulate(
        AnalyticPlant(params, timestep=dt),
        make_controller(spec or ControllerSpec()),
        make_reference("sinusoid", d=params.d),
        disturbance or Constant(),
        SimOptions(duration=duration, dt=dt, control_dt=dt),
    )


def window_rms(result: SimResult, t0: float, t1: float) -> float:
    sig = result.signals
    assert sig is not None
    sel = (sig.t >= t0) & (sig.t < t1)
    err = np.hypot(*(sig.pose[sel, :2] - sig.q_r[sel, :2]).T)
    return float(np.sqrt(np.mean(err**2)))


# ---------------------------------------------------------------- pieces against the paper
def test_error_rate_is_the_derivative_of_eq5():
    """Eq. 6 equals the numerical derivative of eq. 5 along eq. 1 and eq. 4 motions."""
    d = 0.3
    ref = make_reference("sinusoid", d=d)
    q = np.array([0.1, 0.2, 0.3])
    v = np.array([0.15, 0.2])
    t, h = 3.0, 1e-6

    def e_at(dt_: float) -> np.ndarray:
        qq = q + dt_ * np.array(pose_rate(q[2], *v, d))
        s = ref.sample(t + dt_)
        return np.array(tracking_error(*qq, *s.q))

    s = ref.sample(t)
    e = tracking_error(*q, *s.q)
    numeric = (e_at(h) - e_at(-h)) / (2 * h)
    np.testing.assert_allclose(error_rate(e, *v, *s.v, d), numeric, atol=1e-7)


def test_corrected_d_hat_law_makes_eq11_hold():
    """With the corrected eq. 10 and perfect velocity tracking, W1' equals eq. 11 exactly.

    W1 of eq. 7 is differentiated numerically along eq. 6 with u = u*, w = w* (eq. 9);
    the printed law fails the same check (docs/errata.md#eq-10-sign).
    """
    d, k1, k2 = 0.3, 0.1, 0.1
    rng = np.random.default_rng(3)

    def w1(e: np.ndarray, d_hat: float) -> float:
        e1, e2, e3 = e
        return (
            0.5 * (e1 + d * (1 - math.cos(e3))) ** 2
            + 0.5 * (e2 - d * math.sin(e3)) ** 2
            + (1 - math.cos(e3))
            + 0.5 * (d - d_hat) ** 2
        )

    mismatch = {}
    for law in ("corrected", "printed"):
        worst = 0.0
        for _ in range(50):
            e = rng.normal(scale=0.3, size=3)
            d_hat = float(rng.uniform(-0.5, 1.0))
            u_r, w_r = float(rng.uniform(0.1, 0.5)), float(rng.normal(scale=0.3))
            c3, s3 = math.cos(e[2]), math.sin(e[2])
            u = u_r * c3 + k1 * (e[0] + d_hat * (1 - c3))
            w = w_r + u_r * (e[1] - d_hat * s3) + k2 * s3
            de = np.array(error_rate(tuple(e), u, w, u_r, w_r, d))  # true d in the plant
            dd = d_hat_rate(DHatLaw(parse(DHatLaw, law)), e[2], u, u_r)
            h = 1e-6
            numeric = (w1(e + h * de, d_hat + h * dd) - w1(e - h * de, d_hat - h * dd)) / (2 * h)
            eq11 = -k1 * (e[0] + d_hat * (1 - c3)) ** 2 - k2 * s3**2
            worst = max(worst, abs(numeric - eq11))
        mismatch[law] = worst
    assert mismatch["corrected"] < 1e-6
    assert mismatch["printed"] > 1e-3


def test_disturbance_kinds():
    assert Sinusoid()(0.0) == pytest.approx((0.0, 10.0))
    assert Sinusoid()(0.5) == pytest.approx((10 * math.sin(1.5), 10 * math.cos(1.5)))
    assert Step((1.0, 2.0), start=1.0)(0.99) == (0.0, 0.0)
    assert Step((1.0, 2.0), start=1.0)(1.0) == (1.0, 2.0)
    imp = Impulse((5.0, 5.0), start=1.0, duration=0.1)
    assert imp(0.999) == (0.0, 0.0) and imp(1.05) == (5.0, 5.0) and imp(1.1) == (0.0, 0.0)
    total = Scaled(Sum([Constant((1.0, -1.0)), Step((2.0, 2.0), start=0.0)]), 0.5)
    assert total(3.0) == pytest.approx((1.5, 0.5))
    a, b = Noise((2.0, 2.0), 5.0, seed=4), Noise((2.0, 2.0), 5.0, seed=4)
    ts = np.linspace(0, 200, 20001)
    va = np.array([a(t) for t in ts])
    assert np.array_equal(va, np.array([b(t) for t in ts]))  # seeded
    assert np.std(va, axis=0) == pytest.approx([2.0, 2.0], rel=0.25)
    # Band-limited: almost no power above the bandwidth.
    spec = np.abs(np.fft.rfft(va[:, 0])) ** 2
    freqs = np.fft.rfftfreq(len(ts), ts[1] - ts[0])
    assert spec[freqs > 6.0].sum() < 0.01 * spec.sum()


# ---------------------------------------------------------------- closed-loop claims
@pytest.mark.parametrize("plant", ["analytic", "mujoco"])
def test_no_disturbance_tracking_errors_decay(plant):
    """Without disturbance the last 10 s error is far below (< 10 %) the first 10 s."""
    scn = config.load("paper-nominal", ["sim.duration=40"])
    result = runner.run(scn, plant=plant).result
    assert not result.diverged
    first, last = window_rms(result, 0, 10), window_rms(result, 30, 40)
    assert last < 0.1 * first, (first, last)


@pytest.mark.parametrize(("plant", "tol"), [("analytic", 0.01), ("mujoco", 0.05)])
def test_constant_disturbance_is_estimated(plant, tol):
    """A constant tau_d = (3, -2) N m: tau_d_hat converges to it (known truth).

    On MuJoCo the estimate also absorbs the small model error between MuJoCo and the
    controller's nominal model, hence the looser tolerance.
    """
    scn = config.load(
        "paper-nominal",
        [
            "sim.duration=60",
            'disturbance.terms=[{kind = "constant", value = [3.0, -2.0]}]',
        ],
    )
    result = runner.run(scn, plant=plant).result
    assert not result.diverged
    np.testing.assert_allclose(result.signals.tau_d_hat[-1], [3.0, -2.0], atol=tol)


def test_printed_d_hat_law_runs_away_when_started_above_d():
    """d_hat(0) = 1 m > d = 0.3 m: printed eq. 10 lets d_hat and the error grow; corrected holds."""
    out = {}
    for law in ("printed", "corrected"):
        spec = ControllerSpec(kinematic=KinematicGains(d_hat_law=law, d_hat0=1.0))
        out[law] = run_analytic(spec, duration=60.0)
    corrected, printed = out["corrected"], out["printed"]
    assert window_rms(corrected, 50, 60) < 0.1
    assert window_rms(printed, 50, 60) > 1.0
    assert printed.signals.d_hat[-1] > 1.0  # ran further away from d = 0.3


def test_printed_law_looks_fine_when_started_below_d():
    """The trap of the typo: from d_hat(0) = 0 < d the printed law tracks well."""
    spec = ControllerSpec(kinematic=KinematicGains(d_hat_law="printed", d_hat0=0.0))
    assert window_rms(run_analytic(spec, duration=60.0), 50, 60) < 0.1


def test_classic_smc_chatters_more_than_adaptive_smc():
    """Under the paper's tau_d, sgn(s) switching gives a much larger chattering index."""
    chat = {}
    for typ in ("asmc", "smc"):
        res = run_analytic(ControllerSpec(type=typ), Sinusoid(), duration=20.0)
        assert not res.diverged
        chat[typ] = np.mean(np.abs(np.diff(res.signals.tau, axis=0)))
    assert chat["smc"] > 10 * chat["asmc"], chat


def test_default_realisation_is_dt_consistent():
    """The implicit e_v'' realisation gives the same metrics at dt = 0.5, 1, 2 ms (within 2 %)."""
    metrics = []
    for dt in (0.5e-3, 1e-3, 2e-3):
        res = run_analytic(disturbance=Sinusoid(), duration=30.0, dt=dt)
        s = res.summary
        assert not s["diverged"]
        metrics.append(
            [
                s["position_error_rms_m"],
                s["position_error_rms_last10s_m"],
                s["heading_error_rms_last10s_rad"],
                *s["tau_d_hat_error_rms_last10s_Nm"],
            ]
        )
    m = np.array(metrics)
    np.testing.assert_allclose(m, np.broadcast_to(m[1], m.shape), rtol=0.02)


def test_naive_realisation_diverges_and_the_runner_reports_it():
    """Previous-step finite differences of e_v diverge within a second."""
    res = run_analytic(ControllerSpec(torque=TorqueGains(realisation="naive")), duration=5.0)
    assert res.diverged
    assert res.divergence_reason
    assert res.signals.t[-1] < 1.0
    summary = res.summary
    assert summary["diverged"] is True


@pytest.mark.parametrize("realisation", ["implicit", "drop", "filtered"])
def test_stable_realisations_agree(realisation):
    """The stable realisations give position errors within 5 mm RMS of each other."""
    res = run_analytic(ControllerSpec(torque=TorqueGains(realisation=realisation)), Sinusoid())
    ref = run_analytic(disturbance=Sinusoid())
    assert not res.diverged
    assert abs(res.summary["position_error_rms_m"] - ref.summary["position_error_rms_m"]) < 5e-3


def test_torque_saturation_is_respected():
    res = run_analytic(ControllerSpec(torque=TorqueGains(tau_max=8.0)), Sinusoid(), duration=5.0)
    assert np.max(np.abs(res.signals.tau)) <= 8.0 + 1e-12
    assert np.max(np.abs(res.signals.tau)) == pytest.approx(8.0)  # it did bind


@pytest.mark.parametrize("typ", sorted(BUILTIN_CONTROLLERS))
@pytest.mark.parametrize("plant", ["analytic", "mujoco"])
def test_every_controller_tracks_and_is_finite(typ, plant):
    """Every built-in controller on both plants: finite signals, bounded error after 20 s."""
    scn = config.load("paper-disturbance", ["sim.duration=20", f"controller.type={typ}"])
    result = runner.run(scn, plant=plant).result
    assert not result.diverged
    assert result.signals is not None
    for name, arr in result.signals.items():
        assert np.all(np.isfinite(arr)), name
    assert window_rms(result, 15, 20) < 0.2


def test_same_seed_same_numbers_and_other_seed_differs():
    """Sensor noise is seeded: same seed -> bit-identical run; another seed differs."""
    sets = [
        "sim.duration=3",
        "sim.sensor.pose_noise=[0.001, 0.001, 0.002]",
        "sim.sensor.velocity_noise=[0.005, 0.005]",
    ]
    runs = [
        runner.run(config.load("paper-disturbance", [*sets, f"sim.seed={s}"])).result
        for s in (7, 7, 8)
    ]
    for name in runs[0].signals:
        assert np.array_equal(runs[0].signals[name], runs[1].signals[name]), name
    assert not np.array_equal(runs[0].signals.tau, runs[2].signals.tau)


def test_measurement_delay_shifts_what_the_controller_sees():
    scn = config.load("paper-disturbance", ["sim.duration=1", "sim.sensor.delay=0.005"])
    res = runner.run(scn, plant="analytic").result
    # The measured pose at step k is the true pose at step k - 5.
    np.testing.assert_array_equal(res.signals["pose_meas"][10:], res.signals.pose[5:-5])


def test_control_period_must_be_whole_number_of_physics_steps():
    with pytest.raises(ValueError, match="whole"):
        simulate(
            AnalyticPlant(P, timestep=1e-3),
            make_controller(ControllerSpec()),
            make_reference("sinusoid", d=P.d),
            Constant(),
            SimOptions(duration=1.0, dt=1e-3, control_dt=2.5e-3),
        )


def test_control_period_of_several_physics_steps_runs():
    res = run_analytic(disturbance=Sinusoid(), duration=10.0)
    scn = config.load("paper-disturbance", ["sim.duration=10", "sim.control_dt=0.002"])
    slow = runner.run(scn, plant="analytic").result
    assert len(slow) == len(res) // 2
    assert slow.summary["position_error_rms_m"] == pytest.approx(
        res.summary["position_error_rms_m"], rel=0.05
    )


def test_disturbance_reaches_the_mujoco_wheels_not_the_controller():
    """A constant tau_d on the MuJoCo plant is seen in the result, never given to the controller."""
    scn = config.load(
        "paper-nominal",
        ["sim.duration=2", 'disturbance.terms=[{kind = "constant", value = [4.0, 4.0]}]'],
    )
    parts = runner.build(scn, plant="mujoco")
    seen = []

    class Spy:
        name = "spy"

        def __init__(self, inner):
            self.inner = inner

        def reset(self, dt):
            self.inner.reset(dt)

        def compute(self, t, pose, v, ref):
            seen.append((t, pose, v))
            return self.inner.compute(t, pose, v, ref)

        def adaptive_state(self):
            return self.inner.adaptive_state()

    res = simulate(parts.plant, Spy(parts.controller), parts.reference, parts.disturbance, scn.sim)
    assert np.all(res.signals.tau_d == 4.0)
    assert all(len(args) == 3 for args in seen)  # time, pose, velocity: nothing else
    # The estimator found the disturbance from its effect alone.
    assert np.all(res.signals.tau_d_hat[-1] > 1.0)


def test_controller_as_mujoco_control_callback_matches_the_runner():
    """The controller installed with mujoco.set_mjcb_control gives the runner's rows exactly:
    the callback runs the step loop's own first half of a period."""
    scn = config.load("paper-disturbance", ["sim.duration=1"])
    expected = runner.run(scn, plant="mujoco").result.signals
    assert expected is not None
    parts = runner.build(scn, plant="mujoco")
    plant = parts.plant
    assert isinstance(plant, MujocoPlant)
    plant.reset(scn.sim.pose0, scn.sim.v0)
    rows = []
    cb = MujocoControlCallback(plant, parts.controller, parts.reference, parts.disturbance)
    with cb:
        for _ in range(expected.n):
            mujoco.mj_step(plant.model, plant.data)
            rows.append(cb.row.copy())
    assert cb.calls == expected.n
    np.testing.assert_array_equal(np.array(rows), expected.rows)


def test_adaptive_state_is_inspectable():
    ctrl = make_controller(ControllerSpec())
    ctrl.reset(1e-3)
    state = ctrl.adaptive_state()
    assert state["d_hat"] == 0.0
    assert state["tau_d_hat"] == [0.0, 0.0]
    assert state["integral_e_v"] == [0.0, 0.0]


def test_unknown_controller_names_the_choices():
    with pytest.raises(ValueError, match="asmc"):
        make_controller(ControllerSpec(type="nope"))
