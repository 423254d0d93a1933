"""The controller-paper measures of the summary (IAE, ISE, ITAE, the control energy and the
absolute work, settling times and overshoots after each event, the chattering's spectrum) on
rows whose answer is known in closed form, through the same accumulation a run uses, in
Python and compiled."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray

from wmr_mujoco.signals import COLUMNS, WIDTH
from wmr_mujoco.sim.events import scenario_events
from wmr_mujoco.sim.kernel import fast
from wmr_mujoco.sim.metrics import Event, RunMetrics, accumulate
from wmr_mujoco.sim.performance import (
    CHATTERING_CUTOFF_HZ,
    SETTLING_BAND_M,
    SETTLING_BAND_RAD,
    chattering_spectrum,
)
from wmr_mujoco.sim.summary import Metrics

DT = 1e-3
Array = NDArray[np.float64]
Shape = Callable[[Array], Array]

ACCUMULATORS = {"python": accumulate, "compiled": fast(accumulate)}


def _rows(
    duration: float,
    *,
    ex: Shape = np.zeros_like,
    ey: Shape = np.zeros_like,
    h: Shape = np.zeros_like,
    tau: tuple[Shape, Shape] = (np.zeros_like, np.zeros_like),
    omega: tuple[float, float] = (0.0, 0.0),
) -> Array:
    """Rows of ``duration`` s at ``DT``: the reference at the origin heading 0, Pc at
    ``-(ex, ey)`` (so the error from Pc to the reference is ``(ex, ey)``), the heading at
    ``-h``, the torques and constant wheel speeds given."""
    t = np.arange(round(duration / DT)) * DT
    rows = np.zeros((len(t), WIDTH))
    rows[:, COLUMNS["t"]] = t[:, None]
    pose = COLUMNS["pose"].start
    rows[:, pose], rows[:, pose + 1], rows[:, pose + 2] = -ex(t), -ey(t), -h(t)
    tau0 = COLUMNS["tau"].start
    omega0 = COLUMNS["wheel_speed"].start
    for j in range(2):
        rows[:, tau0 + j] = tau[j](t)
        rows[:, omega0 + j] = omega[j]
    return rows


def _metrics(
    rows: Array, accumulator: str, events: tuple[Event, ...] = (), chunk: int = 777
) -> Metrics:
    """The summary of ``rows`` fed in chunks of ``chunk`` (as a population's loop does)."""
    m = RunMetrics(DT, events=events, accumulator=ACCUMULATORS[accumulator])
    for lo in range(0, len(rows), chunk):
        m.add(rows[lo : lo + chunk])
    return m.summary(planned_duration=len(rows) * DT, complete=True)


@pytest.mark.parametrize("accumulator", list(ACCUMULATORS))
def test_integral_errors_of_decaying_exponentials(accumulator: str) -> None:
    """e = 2 exp(-t/3) m: IAE = 2 * 3, ISE = 4 * 3/2, ITAE = 2 * 3^2; h = 0.5 exp(-t/2) rad:
    IAE = 1, ISE = 0.25, ITAE = 2. The sums over the rows are rectangles of the control
    period: within T (1e-3 s) of the integrals, so rel 1e-3."""
    m = _metrics(
        _rows(100.0, ex=lambda t: 2.0 * np.exp(-t / 3.0), h=lambda t: 0.5 * np.exp(-t / 2.0)),
        accumulator,
    )
    assert m.position_error_iae_m_s == pytest.approx(6.0, rel=1e-3)
    assert m.position_error_ise_m2_s == pytest.approx(6.0, rel=1e-3)
    assert m.position_error_itae_m_s2 == pytest.approx(18.0, rel=1e-3)
    assert m.heading_error_iae_rad_s == pytest.approx(1.0, rel=1e-3)
    assert m.heading_error_ise_rad2_s == pytest.approx(0.25, rel=1e-3)
    assert m.heading_error_itae_rad_s2 == pytest.approx(2.0, rel=1e-3)
    # The sum itself, exactly: a geometric series of ratio q = exp(-T/3).
    n, q = 100_000, math.exp(-DT / 3.0)
    assert m.position_error_iae_m_s == pytest.approx(2.0 * DT * (1 - q**n) / (1 - q), rel=1e-9)


@pytest.mark.parametrize("accumulator", list(ACCUMULATORS))
def test_control_energy_and_absolute_work_of_sinusoids(accumulator: str) -> None:
    """tau = (3 sin 2 pi t, 4 cos 2 pi t) N m over 10 periods: int tau_R^2 + tau_L^2 =
    (9 + 16) * 10/2 = 125 N^2 m^2 s; at omega = (2, -1) rad/s the absolute work is
    10 (3 * 2 + 4 * 1) * 2/pi = 200/pi J (the mean of |sin| is 2/pi)."""
    two_pi = 2.0 * math.pi
    rows = _rows(
        10.0,
        tau=(lambda t: 3.0 * np.sin(two_pi * t), lambda t: 4.0 * np.cos(two_pi * t)),
        omega=(2.0, -1.0),
    )
    m = _metrics(rows, accumulator)
    assert m.torque_energy_N2m2_s == pytest.approx(125.0, rel=1e-9)
    assert m.absolute_work_J == pytest.approx(200.0 / math.pi, rel=1e-5)


@pytest.mark.parametrize("accumulator", list(ACCUMULATORS))
def test_chattering_frequency_and_power_above_the_cut_off(accumulator: str) -> None:
    """tau = 5 + sin(2 pi 3 t) + 0.2 sin(2 pi 40 t) on the right wheel, a 0.48 Hz sinusoid
    on the left: over the last 10 s the right's content above 10 Hz is the 40 Hz line of
    mean square 0.2^2 / 2 = 0.02 N^2 m^2 (the offset and the 3 Hz line lie below); the left
    has no dominant frequency above it and next to no power."""
    two_pi = 2.0 * math.pi
    rows = _rows(
        30.0,
        tau=(
            lambda t: 5.0 + np.sin(two_pi * 3.0 * t) + 0.2 * np.sin(two_pi * 40.0 * t),
            lambda t: np.sin(two_pi * 0.48 * t),
        ),
    )
    m = _metrics(rows, accumulator)
    assert m.chattering_cutoff_Hz == CHATTERING_CUTOFF_HZ == 10.0
    assert m.chattering_frequency_Hz.right == pytest.approx(40.0, abs=0.1)  # bins of 0.1 Hz
    assert m.chattering_power_N2m2.right == pytest.approx(0.02, rel=1e-6)
    assert math.isnan(m.chattering_frequency_Hz.left)
    assert m.chattering_power_N2m2.left < 1e-9


def test_the_spectrum_is_that_of_the_samples_given() -> None:
    """Off a bin (40.5 Hz over 10 s is on one, 40.55 is not) the Hann window keeps the power
    within 1 %; fewer than three samples or a cut-off at Nyquist have no answer."""
    t = np.arange(10_000) * DT
    freq, power = chattering_spectrum(0.3 * np.sin(2 * math.pi * 40.55 * t), DT)
    assert freq == pytest.approx(40.55, abs=0.1)
    assert power == pytest.approx(0.045, rel=1e-2)
    assert all(math.isnan(v) for v in chattering_spectrum(np.ones(1), DT))
    assert all(math.isnan(v) for v in chattering_spectrum(np.zeros(2), DT))  # Hann of 2: 0
    assert all(math.isnan(v) for v in chattering_spectrum(t, DT, cutoff_hz=500.0))


@pytest.mark.parametrize("accumulator", list(ACCUMULATORS))
def test_settling_after_the_start_and_after_a_release(accumulator: str) -> None:
    """From the start e = 0.6 exp(-t) m enters its 0.1 m band at ln 6 s, h = 0.5 exp(-t/2)
    its 0.1 rad band at 2 ln 5 s; a release at 5 s puts the error back at 0.3 exp(-(t-5)),
    in the band ln 3 s after it, the heading staying in. Monotone: no overshoot. Sampled at
    T = 1 ms: each within T."""
    assert SETTLING_BAND_M == 0.1 and SETTLING_BAND_RAD == 0.1

    def ex(t: Array) -> Array:
        return np.where(t < 5.0, 0.6 * np.exp(-t), 0.3 * np.exp(-(t - 5.0)))

    rows = _rows(12.0, ex=ex, h=lambda t: 0.5 * np.exp(-t / 2.0))
    m = _metrics(rows, accumulator, (Event(5.0, "release"),))
    assert m.event_times_s.start == 0.0 and m.event_times_s.release == 5.0
    assert math.isnan(m.event_times_s.collision) and math.isnan(m.event_times_s.patch)
    assert m.position_settling_time_s.start == pytest.approx(math.log(6.0), abs=DT)
    assert m.heading_settling_time_s.start == pytest.approx(2.0 * math.log(5.0), abs=DT)
    assert m.position_settling_time_s.release == pytest.approx(math.log(3.0), abs=DT)
    assert m.heading_settling_time_s.release == 0.0
    assert m.position_overshoot.start == 0.0 and m.position_overshoot.release == 0.0
    assert m.heading_overshoot.start == 0.0
    assert math.isnan(m.position_settling_time_s.collision)


@pytest.mark.parametrize("accumulator", list(ACCUMULATORS))
def test_overshoot_of_a_damped_oscillation(accumulator: str) -> None:
    """e = e0 exp(-a t) cos(w t) along a diagonal: after its largest value e0 at t = 0 it
    swings furthest past zero at w t* = pi - atan(a / w), by exp(-a t*) w / sqrt(a^2 + w^2)
    of e0 (sampled at 1 ms: within 1e-5). The heading, a step not yet settled at the end
    (h = 0.2 rad throughout), has no settling time."""
    a, w, e0 = 0.8, 2.0, 0.5
    t_star = (math.pi - math.atan(a / w)) / w
    want = math.exp(-a * t_star) * w / math.hypot(a, w)

    def along(t: Array) -> Array:
        return e0 * np.exp(-a * t) * np.cos(w * t) / math.sqrt(2.0)

    rows = _rows(15.0, ex=along, ey=along, h=lambda t: np.full_like(t, 0.2))
    m = _metrics(rows, accumulator)
    assert m.position_overshoot.start == pytest.approx(want, abs=1e-5)
    assert math.isnan(m.heading_settling_time_s.start)
    assert m.heading_overshoot.start == 0.0


def test_the_scenario_events_come_from_what_it_declares() -> None:
    """The bundled scenarios' events: the payload's release, the impulse's start, the
    reference point's entry into the ice patch (read off the scenario, so they follow it)."""
    from wmr_mujoco import config, runner
    from wmr_mujoco.config import reference_for

    def events(name: str) -> tuple[Event, ...]:
        scn = config.load(name)
        ph = scn.physics
        reference = reference_for(scn)
        return scenario_events(duration=scn.sim.duration, control_dt=scn.sim.control_dt,
                               disturbance=runner.build_disturbance(scn), payload=ph.payload,
                               regions=ph.ground.regions, reference=reference)  # fmt: skip

    drop = config.load("payload-drop").physics.payload
    assert drop is not None
    assert events("payload-drop") == (Event(drop.release_time, "release"),)
    assert [e.kind for e in events("collision")] == ["collision"]
    patch = events("ice-patch")
    assert patch and {e.kind for e in patch} == {"patch"}
    scn = config.load("ice-patch")
    region = scn.physics.ground.regions[0]
    k = round(patch[0].t / scn.sim.control_dt)
    xy = reference_for(scn).path(k * scn.sim.control_dt, k + 1)
    (x0, x1), (y0, y1) = region.x, region.y
    assert x0 <= xy[-1, 0] <= x1 and y0 <= xy[-1, 1] <= y1  # inside at the entry ...
    assert not (x0 <= xy[-2, 0] <= x1 and y0 <= xy[-2, 1] <= y1)  # ... not the step before
    assert events("paper-disturbance") == ()
