"""The measures controller papers report, as the summary computes them.

- Integral measures (IAE, ISE, ITAE of the tracking errors, the control energy and the
  absolute work of the torques) are running sums over the rows (:func:`~wmr_mujoco.sim.
  metrics.accumulate`): each row stands for its control period ``T``, so an integral is
  ``sum f(t_k) T`` and ITAE ``sum t_k |e_k| T`` (the rule the RMS metrics and
  ``duration_s = n T`` follow).
- Settling time and overshoot after each scenario event (:func:`track_event`, per row, into
  the event's :data:`EVENT_STATE` numbers) are streaming too: an event's window runs from
  its time to the next event or the end of the run, and only its latest numbers are kept.
  The settling time is the time from the event to the first row from which the error stays
  within its band (:data:`SETTLING_BAND_M`, :data:`SETTLING_BAND_RAD`) up to the window's
  end; NaN if the last row of the window is outside. The overshoot is that of the recovery
  from the window's largest error ``p`` (a vector for the position: Pc to the reference
  point): the largest excursion past zero the other way after it, ``max(-e . p / |p|)``, as
  a fraction of ``|p|``. For a step from ``e0`` at the event to 0 (the start from an
  offset), ``p = e0`` and this is the classical overshoot.
- The chattering's spectrum (:func:`chattering_spectrum`) is taken over the last 10 s of the
  torques, which the ring of the "last 10 s" metrics keeps.

Each is checked on signals with a known answer in ``tests/unit/test_performance.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

SETTLING_BAND_M = 0.1
"""Band (m) of the position settling time: a sixth of the paper's 0.6 m initial error, above
the +-0.08 m ripple the paper's sinusoid ``tau_d`` leaves under its controller."""

SETTLING_BAND_RAD = 0.1
"""Band (rad) of the heading settling time (the heading error's ripple under the paper's
``tau_d`` is about 0.08 rad)."""

CHATTERING_CUTOFF_HZ = 10.0
"""Cut-off (Hz) above which the torques' content counts as chattering: twenty times the
paper's disturbance (3 rad/s, 0.48 Hz) and a hundred times its reference's period (10 s),
below the Nyquist frequency of every control period up to 50 ms."""

LEAKAGE = 1e-9
"""Power above the cut-off, as a fraction of the whole, under which a torque has no dominant
frequency there: what the window's leakage of a slow torque puts above it (a 0.48 Hz
sinusoid over 10 s leaves 1e-12 of its power above 10 Hz)."""

EVENT_STATE = 9
"""Numbers kept per event: rows taken; since when the position and the heading error have
stayed in their bands (NaN: outside at the last row); the largest position error
``(ex, ey, |e|)`` and the excursion past it; the largest heading error and the excursion past
it."""


def new_event_state(n: int) -> Array:
    """The state of ``n`` events before any row."""
    state = np.zeros((n, EVENT_STATE))
    state[:, 1:3] = np.nan
    return state


def track_event(s: Array, t: float, ex: float, ey: float, e: float, h: float) -> None:
    """Take one row of an event's window into its state ``s`` ``(EVENT_STATE,)``: time ``t``
    (s), position error ``(ex, ey)`` from Pc to the reference point and its length ``e``
    (m), heading error ``h`` (rad)."""
    s[0] += 1.0
    if not e <= SETTLING_BAND_M:  # NaN counts as outside
        s[1] = np.nan
    elif math.isnan(s[1]):
        s[1] = t
    if not abs(h) <= SETTLING_BAND_RAD:
        s[2] = np.nan
    elif math.isnan(s[2]):
        s[2] = t
    if e > s[5]:
        s[3], s[4], s[5], s[6] = ex, ey, e, 0.0
    elif s[5] > 0.0:
        past = -(ex * s[3] + ey * s[4]) / s[5]
        s[6] = max(s[6], past)
    if abs(h) > abs(s[7]):
        s[7], s[8] = h, 0.0
    elif s[7] != 0.0:
        past = -h if s[7] > 0.0 else h
        s[8] = max(s[8], past)


def event_measures(s: Array, t_event: float) -> tuple[float, float, float, float]:
    """``(position settling time, heading settling time, position overshoot, heading
    overshoot)`` of an event at ``t_event`` (s) from its state ``s``; NaN without rows."""
    if s[0] == 0.0:
        return math.nan, math.nan, math.nan, math.nan
    pos_over = s[6] / s[5] if s[5] > 0.0 else 0.0
    head_over = s[8] / abs(s[7]) if s[7] != 0.0 else 0.0
    return float(s[1] - t_event), float(s[2] - t_event), float(pos_over), float(head_over)


def chattering_spectrum(
    x: Array, dt: float, cutoff_hz: float = CHATTERING_CUTOFF_HZ
) -> tuple[float, float]:
    """The dominant frequency (Hz) of ``x`` ``(n,)`` sampled every ``dt`` (s) above
    ``cutoff_hz``, and the mean square of its part above it (unit of ``x`` squared).

    The spectrum is that of ``x`` with its mean removed under a Hann window (so that the
    slow motion a window of a run cuts off mid-period does not leak above the cut-off), its
    one-sided bins ``2 |X_k|^2`` divided by ``n sum(w^2)``: by Parseval they add up to the mean
    square of ``x``. NaN and NaN for fewer than three samples (a window of two is zero), a
    non-finite sample or a cut-off not below the Nyquist frequency; NaN and that power when
    it is at most :data:`LEAKAGE` of the whole."""
    n = len(x)
    if n < 3 or not 0.0 < cutoff_hz < 0.5 / dt or not np.all(np.isfinite(x)):
        return math.nan, math.nan
    w = np.hanning(n)
    power = np.abs(np.fft.rfft((x - np.mean(x)) * w)) ** 2
    freq = np.fft.rfftfreq(n, dt)
    weight = np.full(len(power), 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    square = weight * power / (n * float(np.sum(w * w)))
    above = freq > cutoff_hz
    total = float(np.sum(square[above]))
    if total <= LEAKAGE * float(np.sum(square)):
        return math.nan, total
    return float(freq[above][int(np.argmax(square[above]))]), total
