"""The controller-paper measures (``wmr_mujoco.analysis.performance``) on signals whose
answer is known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_mujoco.analysis.performance import (
    absolute_power,
    chattering_spectrum,
    control_energy,
    iae,
    ise,
    itae,
    overshoot,
    settling_time,
)

T = np.linspace(0.0, 100.0, 1_000_001)  # long enough that every tail is below 1e-12


def test_integral_errors_of_a_decaying_exponential() -> None:
    """e = 2 exp(-t/3): IAE = 2 * 3, ISE = 4 * 3/2, ITAE = 2 * 3^2."""
    e = 2.0 * np.exp(-T / 3.0)
    assert iae(T, e) == pytest.approx(6.0, rel=1e-6)
    assert ise(T, e) == pytest.approx(6.0, rel=1e-6)
    assert itae(T, e) == pytest.approx(18.0, rel=1e-6)
    assert iae(T, -e) == iae(T, e)
    # From t0 = 3: int (t - 3) 2 exp(-t/3) dt = 18 / e.
    assert itae(T, e, t0=3.0) == pytest.approx(18.0 / math.e, rel=1e-5)
    both = np.column_stack([e, -e])  # the components of a vector error add up
    assert iae(T, both) == pytest.approx(12.0, rel=1e-6)
    assert itae(T, both) == pytest.approx(36.0, rel=1e-6)


def test_control_energy_and_absolute_power_of_constant_torques() -> None:
    t = np.linspace(0.0, 2.0, 201)
    tau = np.tile([3.0, -4.0], (len(t), 1))
    omega = np.tile([1.0, 2.0], (len(t), 1))
    assert control_energy(t, tau) == pytest.approx(2.0 * (9 + 16), rel=1e-12)
    assert absolute_power(t, tau, omega) == pytest.approx(2.0 * (3 + 8), rel=1e-12)
    with pytest.raises(ValueError, match="differ in shape"):
        absolute_power(t, tau, omega[:, :1])


def test_settling_time_of_a_first_order_step() -> None:
    """y = 1 - exp(-(t - 5)/2) after a step at t = 5: within 2 % after 2 ln 50 s."""
    y = np.where(T < 5.0, 0.0, 1.0 - np.exp(-(T - 5.0) / 2.0))
    assert settling_time(T, y, t0=5.0, final=1.0, band=0.02) == pytest.approx(
        2.0 * math.log(50.0), abs=2e-4
    )
    assert overshoot(T, y, t0=5.0, initial=0.0, final=1.0) == 0.0
    assert math.isnan(settling_time(T[:60_000], y[:60_000], t0=5.0, final=1.0, band=0.02))


def test_overshoot_of_an_underdamped_second_order_step() -> None:
    """Damping 0.3: overshoot exp(-pi zeta / sqrt(1 - zeta^2)), also for a step down."""
    zeta, wn = 0.3, 2.0
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * T) * (np.cos(wd * T) + zeta / math.sqrt(1 - zeta**2)
                                       * np.sin(wd * T))  # fmt: skip
    want = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert overshoot(T, y, t0=0.0, initial=0.0, final=1.0) == pytest.approx(want, rel=1e-6)
    assert overshoot(T, 3.0 - 2.0 * y, t0=0.0, initial=3.0, final=1.0) == pytest.approx(
        want, rel=1e-6
    )
    # The 2 % envelope exp(-zeta wn t) / sqrt(1 - zeta^2) bounds the settling time.
    bound = -math.log(0.02 * math.sqrt(1 - zeta**2)) / (zeta * wn)
    assert 0.8 * bound < settling_time(T, y, t0=0.0, final=1.0, band=0.02) <= bound


def test_chattering_spectrum_finds_the_dominant_frequency_and_the_power_above() -> None:
    """7 Hz of amplitude 1 and 120 Hz of amplitude 0.1 sampled at 1 kHz for 10 s (whole
    periods): dominant 7 Hz, power above 50 Hz 0.01 / 1.01 of the total."""
    t = np.arange(10_000) * 1e-3
    tau = 5.0 + np.sin(2 * np.pi * 7 * t) + 0.1 * np.sin(2 * np.pi * 120 * t)
    dominant, above = chattering_spectrum(t, tau, cutoff_hz=50.0)
    assert dominant == pytest.approx(7.0, abs=0.1)
    assert above == pytest.approx(0.01 / 1.01, rel=1e-6)
    assert chattering_spectrum(t, np.full_like(t, 2.0), cutoff_hz=50.0)[1] == 0.0
    with pytest.raises(ValueError, match="must lie in"):
        chattering_spectrum(t, tau, cutoff_hz=600.0)
    with pytest.raises(ValueError, match="uniformly"):
        chattering_spectrum(np.r_[t[:-1], t[-1] + 0.5], tau, cutoff_hz=50.0)
