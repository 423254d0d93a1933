"""The measures controller papers report, as pure functions of sampled signals.

Integral error measures of a tracking error ``e(t)`` (IAE, ISE, ITAE), the control energy
of the wheel torques, settling time and overshoot after a step or an event, and the
frequency content of the chattering. Each takes numpy arrays of samples (time first, SI
units) and returns floats; nothing here knows a run, a log or the summary, so that the
summary's declaration can compute them wherever it computes its metrics. Integrals are by
the trapezoidal rule over the given samples.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "absolute_power",
    "chattering_spectrum",
    "control_energy",
    "iae",
    "ise",
    "itae",
    "overshoot",
    "settling_time",
]

Array = NDArray[np.float64]


def _integral(t: Array, y: Array) -> float:
    """``int y dt`` by the trapezoidal rule; ``y`` of shape ``(n,)`` or ``(n, k)`` (summed)."""
    dt = np.diff(t)
    mid = 0.5 * (y[1:] + y[:-1])
    if mid.ndim > 1:
        mid = mid.sum(axis=tuple(range(1, mid.ndim)))
    return float(dt @ mid)


def _arrays(t: ArrayLike, y: ArrayLike) -> tuple[Array, Array]:
    t_, y_ = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if t_.ndim != 1 or len(t_) != len(y_) or len(t_) < 2:
        raise ValueError(f"expected n >= 2 times and n samples, got {t_.shape} and {y_.shape}")
    return t_, y_


def iae(t: ArrayLike, e: ArrayLike) -> float:
    """Integral of the absolute error, ``int |e| dt`` (unit of ``e`` times s); components
    of a multi-column ``e`` are summed."""
    t_, e_ = _arrays(t, e)
    return _integral(t_, np.abs(e_))


def ise(t: ArrayLike, e: ArrayLike) -> float:
    """Integral of the squared error, ``int e^2 dt`` (unit of ``e`` squared times s)."""
    t_, e_ = _arrays(t, e)
    return _integral(t_, e_**2)


def itae(t: ArrayLike, e: ArrayLike, *, t0: float | None = None) -> float:
    """Integral of the time-weighted absolute error, ``int (t - t0) |e| dt`` from ``t0``
    (default: the first sample), which weighs what is left late against the transient."""
    t_, e_ = _arrays(t, e)
    start = float(t_[0]) if t0 is None else t0
    keep = t_ >= start
    weight = (t_[keep] - start).reshape(-1, *([1] * (e_.ndim - 1)))
    return _integral(t_[keep], weight * np.abs(e_[keep]))


def control_energy(t: ArrayLike, tau: ArrayLike) -> float:
    """``int sum_j tau_j^2 dt`` (N^2 m^2 s) of the wheel torques ``tau`` ``(n, 2)``."""
    t_, tau_ = _arrays(t, tau)
    return _integral(t_, tau_**2)


def absolute_power(t: ArrayLike, tau: ArrayLike, omega: ArrayLike) -> float:
    """``int sum_j |tau_j omega_j| dt`` (J): the work the wheel torques ``tau`` (N m) do at
    the wheel speeds ``omega`` (rad/s), each ``(n, 2)``, counting braking as spent."""
    t_, tau_ = _arrays(t, tau)
    omega_ = np.asarray(omega, dtype=float)
    if omega_.shape != tau_.shape:
        raise ValueError(f"tau {tau_.shape} and omega {omega_.shape} differ in shape")
    return _integral(t_, np.abs(tau_ * omega_))


def settling_time(
    t: ArrayLike,
    y: ArrayLike,
    *,
    t0: float,
    final: float,
    band: float,
) -> float:
    """Time (s) after ``t0`` from which ``|y - final| <= band`` holds to the last sample;
    NaN if it never does (still outside the band at the end)."""
    t_, y_ = _arrays(t, y)
    after = t_ >= t0
    outside = np.abs(y_[after] - final) > band
    if not outside.any():
        return 0.0
    last = int(np.flatnonzero(outside)[-1])
    times = t_[after]
    if last + 1 >= len(times):
        return math.nan
    return float(times[last + 1] - t0)


def overshoot(t: ArrayLike, y: ArrayLike, *, t0: float, initial: float, final: float) -> float:
    """Largest excursion of ``y`` beyond ``final`` after ``t0``, in the direction of the step
    from ``initial``, as a fraction of the step ``|final - initial|`` (0 without one)."""
    t_, y_ = _arrays(t, y)
    step = final - initial
    if step == 0:
        raise ValueError("overshoot: initial and final values are the same")
    beyond = (y_[t_ >= t0] - final) * math.copysign(1.0, step)
    return max(0.0, float(beyond.max())) / abs(step)


def chattering_spectrum(t: ArrayLike, tau: ArrayLike, *, cutoff_hz: float) -> tuple[float, float]:
    """The dominant frequency (Hz) of the torque ``tau`` ``(n,)`` sampled uniformly at ``t``,
    mean removed, and the fraction of its power above ``cutoff_hz``.

    Raises:
        ValueError: samples not uniformly spaced, or ``cutoff_hz`` not below Nyquist.
    """
    t_, tau_ = _arrays(t, tau)
    dt = np.diff(t_)
    if not np.allclose(dt, dt[0], rtol=1e-6, atol=0.0):
        raise ValueError("chattering_spectrum: samples must be uniformly spaced")
    nyquist = 0.5 / float(dt[0])
    if not 0 < cutoff_hz < nyquist:
        raise ValueError(f"cutoff_hz {cutoff_hz} must lie in (0, {nyquist:g}) Hz")
    power = np.abs(np.fft.rfft(tau_ - tau_.mean())) ** 2
    freq = np.fft.rfftfreq(len(tau_), float(dt[0]))
    total = float(power[1:].sum())
    if total == 0.0:
        return math.nan, 0.0
    dominant = float(freq[1 + int(np.argmax(power[1:]))])
    return dominant, float(power[freq > cutoff_hz].sum()) / total
