"""The regression of eq. 2 and the least-squares identification, on data of known answer.

The regressor (``wmr_mujoco.laws.identification``) is checked by plugging eq. 2's own
accelerations back in; the fit (``wmr_mujoco.analysis.identify``) by recovering the
parameters of a plant simulated with eq. 2 itself, by saying "not identifiable" where the
data hold no information, and by intervals whose coverage is measured over many noisy
replications (Newey-West against ordinary least squares under correlated residuals).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from wmr_mujoco.analysis.hac import andrews_bandwidth, newey_west
from wmr_mujoco.analysis.identify import (
    MIN_PERIODS,
    IdentifyError,
    batch_entries,
    identify,
    parse_params,
    parse_window,
)
from wmr_mujoco.laws.dynamics import acceleration, physical_coefficients
from wmr_mujoco.laws.identification import THETA, centre_of_mass_offset, regressor, response
from wmr_mujoco.params import RobotParams

ROBOT = RobotParams()
T = 1e-3
finite = st.floats(-3.0, 3.0, allow_nan=False)


@given(u=finite, w=finite, tau_r=st.floats(-20, 20), tau_l=st.floats(-20, 20),
       d=st.floats(0.0, 0.5), m_c=st.floats(10.0, 60.0))  # fmt: skip
def test_eq2_accelerations_satisfy_the_regression(u, w, tau_r, tau_l, d, m_c) -> None:
    p = ROBOT.replace(d=d, m_c=m_c)
    coef = physical_coefficients(p.m, p.I, p.m_c, p.d, p.b, p.r, p.I_w)
    du, dw = acceleration(coef, u, w, tau_r, tau_l)
    phi_u, phi_w = regressor(p.b, p.r, np.array([u]), np.array([w]), np.array([du]),
                             np.array([dw]))  # fmt: skip
    y_u, y_w = response(p.b, p.r, p.I_w, tau_r, tau_l, du, dw)
    theta = np.array([p.m, p.I, p.m_c * p.d, 0.0, 0.0, 0.0])
    assert phi_u[0] @ theta == pytest.approx(y_u, rel=1e-12, abs=1e-9)
    assert phi_w[0] @ theta == pytest.approx(y_w, rel=1e-12, abs=1e-9)
    assert centre_of_mass_offset(p.m_c * p.d, p.m, p.m_w) == pytest.approx(d, abs=1e-15)


def test_damping_and_bias_enter_as_torques_on_the_wheels() -> None:
    """A wheel damping beta and a torque bias act as the torque ``bias - beta omega`` on
    each wheel that the log does not hold: eq. 2 driven by it satisfies the regression."""
    p, beta, bias = ROBOT, 0.2, (0.3, -0.1)
    coef = physical_coefficients(p.m, p.I, p.m_c, p.d, p.b, p.r, p.I_w)
    u, w, tau_r, tau_l = 0.7, -0.4, 5.0, 2.0
    omega_r, omega_l = (u + p.b * w) / p.r, (u - p.b * w) / p.r
    du, dw = acceleration(coef, u, w, tau_r + bias[0] - beta * omega_r,
                          tau_l + bias[1] - beta * omega_l)  # fmt: skip
    phi_u, phi_w = regressor(p.b, p.r, np.array([u]), np.array([w]), np.array([du]),
                             np.array([dw]))  # fmt: skip
    y = response(p.b, p.r, p.I_w, tau_r, tau_l, du, dw)
    theta = np.array([p.m, p.I, p.m_c * p.d, beta, *bias])
    assert [phi_u[0] @ theta, phi_w[0] @ theta] == pytest.approx(list(y), rel=1e-12)
    assert THETA == ("m", "I", "c", "damping", "bias_right", "bias_left")


# --------------------------------------------------------------------------- the fit
def simulate(
    p: RobotParams,
    n: int,
    *,
    beta: float = 0.0,
    bias: tuple[float, float] = (0.0, 0.0),
    turning: bool = True,
    noise: float = 0.0,
    rho: float = 0.0,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Signals of a plant that obeys eq. 2 exactly (explicit Euler at ``T``, the torques held
    over a period, as the forward difference reads them), driven by smooth random torques;
    ``noise`` adds AR(1) noise of coefficient ``rho`` to the logged torques (a torque
    measurement's error: it enters the response, not the motion)."""
    rng = np.random.default_rng(seed)
    coef = physical_coefficients(p.m, p.I, p.m_c, p.d, p.b, p.r, p.I_w)
    t = np.arange(n) * T
    k = rng.uniform(0.5, 3.0, size=(4, 2))
    common = 6 * np.sin(k[0, 0] * t) + 3 * np.sin(k[1, 0] * t + 1.0)
    diff = 4 * np.sin(k[2, 0] * t + 0.3) + 2 * np.cos(k[3, 0] * t) if turning else 0 * t
    tau = np.column_stack([common + diff, common - diff])
    e = np.zeros((n, 2))
    for i in range(1, n):
        e[i] = rho * e[i - 1] + noise * rng.normal(size=2)
    v = np.zeros((n, 2))
    v[0] = (0.3, 0.1 if turning else 0.0)
    for i in range(n - 1):
        u, w = v[i]
        wr, wl = (u + p.b * w) / p.r, (u - p.b * w) / p.r
        du, dw = acceleration(coef, u, w, tau[i, 0] + bias[0] - beta * wr,
                              tau[i, 1] + bias[1] - beta * wl)  # fmt: skip
        v[i + 1] = (u + T * du, w + T * dw)
    wheel = np.column_stack([(v[:, 0] + p.b * v[:, 1]) / p.r, (v[:, 0] - p.b * v[:, 1]) / p.r])
    truth = np.tile([p.m, p.I, p.d], (n, 1))
    return {"t": t, "v": v, "tau": tau + e, "tau_d": np.zeros((n, 2)), "wheel_speed": wheel,
            "truth": truth, "d_hat": np.full(n, -0.1)}  # fmt: skip


PLANT = ROBOT.replace(m_c=37.0, I_c=21.0, d=0.17)


def test_the_fit_recovers_every_parameter_of_a_plant_that_obeys_eq2() -> None:
    sig = simulate(PLANT, 4000, beta=0.15, bias=(0.4, -0.25))
    names = parse_params("m,I,d,damping,bias")
    result = identify(sig, ROBOT, T, params=names)
    want = {"m": PLANT.m, "I": PLANT.I, "d": PLANT.d, "damping": 0.15, "bias_right": 0.4,
            "bias_left": -0.25}  # fmt: skip
    assert list(result.estimates) == list(want)
    for name, value in want.items():
        e = result.estimates[name]
        assert e.estimate == pytest.approx(value, rel=1e-7, abs=1e-8), name
        assert e.identified, (name, e.note)
    assert result.excitation_sufficient and result.condition_number < 100
    assert result.estimates["d"].adaptive == -0.1
    assert result.held == {}


def test_parameters_not_estimated_are_held_at_the_scenarios_values() -> None:
    """With ``d`` held at a wrong value the fit of ``m`` and ``I`` absorbs the error; held at
    the true one it finds them again."""
    sig = simulate(PLANT, 3000)
    right = identify(sig, PLANT, T, params=("m", "I"))
    assert right.held["d"] == PLANT.d
    assert right.estimates["m"].estimate == pytest.approx(PLANT.m, rel=1e-8)
    wrong = identify(sig, PLANT.replace(d=0.4), T, params=("m", "I"))
    assert abs(wrong.estimates["I"].estimate - PLANT.I) > 1e-3


def test_a_run_that_never_turns_identifies_m_but_says_I_and_d_are_not_identifiable() -> None:
    sig = simulate(PLANT, 3000, turning=False)
    result = identify(sig, ROBOT, T)
    assert result.estimates["m"].identified
    assert result.estimates["m"].estimate == pytest.approx(PLANT.m, rel=1e-8)
    for name in ("I", "d"):
        e = result.estimates[name]
        assert not e.identified and "not identifiable" in e.note, (name, e.note)
        assert math.isnan(e.estimate) and e.covered is None
    assert not result.excitation_sufficient


def test_a_window_too_short_identifies_nothing_and_says_why() -> None:
    sig = simulate(PLANT, 3000)
    short = identify(sig, ROBOT, T, window=(1.0, 1.0 + (MIN_PERIODS - 1) * T))
    for e in short.estimates.values():
        assert not e.identified and "window too short" in e.note
    enough = identify(sig, ROBOT, T, window=(1.0, 1.0 + (MIN_PERIODS + 1) * T))
    assert all(e.identified for e in enough.estimates.values())


def test_slipping_periods_are_left_out() -> None:
    sig = simulate(PLANT, 3000)
    spun = {**sig, "wheel_speed": sig["wheel_speed"].copy(), "tau": sig["tau"].copy()}
    spun["wheel_speed"][1000:1010, 0] += 20.0  # a wheel spins: the rolling law fails there
    spun["tau"][1000:1010, 0] += 50.0  # ... and its torque goes into the spin, not the motion
    result = identify(spun, ROBOT, T)
    assert result.slipping == 11
    assert result.estimates["m"].estimate == pytest.approx(PLANT.m, rel=1e-8)


# --------------------------------------------------------------------------- intervals
def test_the_long_run_covariance_is_the_bartlett_sum() -> None:
    rng = np.random.default_rng(3)
    g = rng.normal(size=(300, 3)).cumsum(axis=0) * 0.1 + rng.normal(size=(300, 3))
    lag = 7
    want = g.T @ g
    for k in range(1, lag + 1):
        gamma = g[k:].T @ g[:-k]
        want += (1 - k / (lag + 1)) * (gamma + gamma.T)
    assert newey_west(g, lag) == pytest.approx(want, rel=1e-10)


def test_the_long_run_variance_of_an_ar1_series_is_found() -> None:
    """AR(1) with coefficient 0.8 and unit innovations: long-run variance 1 / (1 - 0.8)^2 =
    25, the variance 1 / (1 - 0.64) = 2.8 only."""
    rng = np.random.default_rng(11)
    e = rng.normal(size=200_000)
    x = np.empty_like(e)
    x[0] = e[0]
    for k in range(1, len(e)):
        x[k] = 0.8 * x[k - 1] + e[k]
    g = x[:, None]
    lag = andrews_bandwidth(g)
    assert 20 < lag < 200
    assert newey_west(g, lag)[0, 0] / len(x) == pytest.approx(25.0, rel=0.1)
    assert newey_west(g, 0)[0, 0] / len(x) == pytest.approx(1 / 0.36, rel=0.05)


def test_newey_west_intervals_cover_about_95_percent_where_ols_ones_do_not() -> None:
    """Noise on the logged torques, AR(1) with rho = 0.95 (a correlation time of 20 periods):
    over 150 replications of 4 s the HAC intervals hold the true m 88-99 % of the time, the
    OLS ones well under that. (Over 2 s, 100 correlation times, HAC holds it 85 % of the
    time: Newey-West intervals are known to run narrow in short samples.)"""
    hac = ols = 0
    reps = 150
    for seed in range(reps):
        sig = simulate(PLANT, 4000, noise=0.05, rho=0.95, seed=seed)
        e = identify(sig, PLANT, T, params=("m", "I")).estimates["m"]
        hac += abs(e.estimate - PLANT.m) <= 1.959963984540054 * e.se
        ols += abs(e.estimate - PLANT.m) <= 1.959963984540054 * e.se_ols
    assert 0.88 <= hac / reps <= 0.99, hac
    assert ols / reps < 0.6, ols


# --------------------------------------------------------------------------- input
def test_windows_and_parameters_are_parsed_or_refused() -> None:
    assert parse_window(None) == (None, None)
    assert parse_window("10:") == (10.0, None)
    assert parse_window(":30") == (None, 30.0)
    assert parse_window(" 1.5 : 2 ") == (1.5, 2.0)
    for bad in ("10", "a:b", "1:2:3", "nan:3", "1:inf"):
        with pytest.raises(IdentifyError, match="--window"):
            parse_window(bad)
    assert parse_params(None) == ("m", "I", "d")
    assert parse_params("d,m,bias") == ("m", "d", "bias_right", "bias_left")
    for bad in ("", ",", "m,mass"):
        with pytest.raises(IdentifyError, match="--params"):
            parse_params(bad)


@pytest.mark.parametrize(
    ("window", "needle"),
    [((2.0, 2.0), "zero length"), ((2.0, 1.0), "ends before it starts"),
     ((-1.0, 2.0), "outside the log"), ((1.0, 3.5), "outside the log"),
     ((1.0, 1.0005), "no whole control period")],
)  # fmt: skip
def test_a_window_outside_the_log_or_of_zero_length_is_refused(window, needle) -> None:
    sig = simulate(PLANT, 3000)  # 0 to 3 s
    with pytest.raises(IdentifyError, match=needle):
        identify(sig, ROBOT, T, window=window)
    assert identify(sig, ROBOT, T, window=(0.0, 3.0)).periods == 2999


def test_rows_holding_nan_are_refused_naming_the_signal_and_the_time() -> None:
    sig = simulate(PLANT, 3000)
    sig["v"][1500, 1] = math.nan
    with pytest.raises(IdentifyError, match=r"signal 'v' is not finite in 1 row.*t = 1\.5 s"):
        identify(sig, ROBOT, T)
    assert identify(sig, ROBOT, T, window=(0.0, 1.4)).estimates["m"].identified


def test_batch_entries_name_each_estimate_with_its_unit() -> None:
    sig = simulate(PLANT, 3000)
    out = batch_entries(sig, ROBOT, T)
    assert out["identify_m_kg"] == pytest.approx(PLANT.m, rel=1e-8)
    assert out["identify_d_error_m"] == pytest.approx(0.0, abs=1e-9)
    assert out["identify_I_identified"] is True and out["identify_d_covered"] in (True, False)
    assert set(out) >= {"identify_condition_number", "identify_I_ci95_kgm2", "identify_d_m"}
    assert batch_entries(None, ROBOT, T) == {}
    sig["tau"][:] = math.nan
    assert "is not finite" in batch_entries(sig, ROBOT, T)["identify_error"]
