"""The summary metrics of a run, accumulated block by block as the rows are written.

:class:`RunMetrics` is fed consecutive blocks of rows (:mod:`wmr_mujoco.signals`) and
keeps only running sums, maxima and, for the "last 10 s" metrics, a ring of the trailing
10 s of the four errors they need, so a run's summary costs no memory proportional to its
length. The sums live in :class:`MetricSums` arrays that :func:`accumulate` updates; it is
a plain function of arrays, so a population's step loop runs it compiled, in the thread
that stepped the run (:func:`wmr_mujoco.sim.loop.run_chunk`), and a Python plugin's run or
``wmr compare`` (on logged rows) run it as Python: the same code and the same numbers. Its
sums are those of numpy over each block (a block's total by pairwise summation, its
columns' sums in row order), which is what the summaries have always been.

Metrics (the ``summary.json`` keys of ``wmr run``; "last10s" is the final 10 s of simulated
time, wheel pairs ``[right, left]``):

- ``position_error_rms_m``, ``position_error_rms_last10s_m``: RMS distance between Pc and
  the reference point (m);
- ``heading_error_rms_last10s_rad``: RMS of the wrapped ``phi_r - phi``;
- ``velocity_error_rms``: RMS of ``v* - v`` per channel ``{"u", "w"}``;
- ``tau_d_hat_error_rms_last10s_Nm``: RMS of ``tau_d - tau_d_hat`` (eq. 24's ``tau_d~``);
- ``d_hat_final_m``; ``torque_peak_Nm``: max ``|tau|``; ``chattering_index``: mean
  ``|tau(k) - tau(k-1)|`` per control step (N m/step).

Slip and the physics beyond the paper (``docs/physics.md#slip``; zero on the analytic plant):

- ``slip_ratio_rms``, ``slip_ratio_peak``, ``slip_ratio_time_above_s`` (``[right, left]``):
  RMS and peak of each wheel's longitudinal slip ratio, and the time it exceeds
  :data:`SLIP_RATIO_THRESHOLD` in magnitude;
- ``lateral_slip_rms_m_s``, ``lateral_slip_peak_m_s``, ``lateral_slip_time_above_s``: the
  same of the lateral slip velocity at the contacts (threshold :data:`SLIP_VELOCITY_THRESHOLD`);
- ``constraint_residual_rms_m_s``, ``constraint_residual_peak_m_s``,
  ``constraint_residual_time_above_s``: of the nonholonomic constraint's residual (the
  lateral velocity of P0, signal ``slip``), same threshold;
- ``slip_thresholds``: those thresholds; ``d_true_final_m``, ``m_true_final_kg``: the true
  ``d`` and ``m`` at the end (a payload changes them; compare with ``d_hat_final_m``);
  ``motor_current_peak_A``: max ``|i|`` of each motor (0 without motors).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.signals import COLUMNS

Array = NDArray[np.float64]

LAST_S = 10.0
"""Length (s) of the final window of the "last10s" metrics."""

SLIP_RATIO_THRESHOLD = 0.1
"""A wheel counts as slipping while ``|slip ratio| > 0.1`` (10 %): a rolling ideal wheel
stays below 1e-3 once started, a spinning or locked one near 1."""

SLIP_VELOCITY_THRESHOLD = 0.01
"""Lateral slip (m/s) above which the contacts count as sliding sideways: the rolling robot
reads about ``u w dt`` (under 1e-3 m/s at the paper's speeds and dt = 1 ms)."""

_T = COLUMNS["t"].start
_X, _Y, _PHI = COLUMNS["pose"].start, COLUMNS["pose"].start + 1, COLUMNS["pose"].start + 2
_XR, _YR, _PHIR = COLUMNS["q_r"].start, COLUMNS["q_r"].start + 1, COLUMNS["q_r"].start + 2
_TAU, _TAU_D, _TAU_D_HAT = COLUMNS["tau"].start, COLUMNS["tau_d"].start, COLUMNS["tau_d_hat"].start
_V, _V_STAR, _D_HAT = COLUMNS["v"].start, COLUMNS["v_star"].start, COLUMNS["d_hat"].start
_RATIO, _SLIP_LAT = COLUMNS["slip_ratio"].start, COLUMNS["slip_velocity"].start + 2
_SLIP, _TRUTH, _CURRENT = (
    COLUMNS["slip"].start,
    COLUMNS["truth"].start,
    COLUMNS["motor_current"].start,
)
_SLIP_LIMITS = (SLIP_RATIO_THRESHOLD, SLIP_RATIO_THRESHOLD, SLIP_VELOCITY_THRESHOLD,
                SLIP_VELOCITY_THRESHOLD)  # fmt: skip
_PI = math.pi
_TWO_PI = 2.0 * math.pi

WINDOW_COLUMNS = ("t", "position_error", "heading_error", "tau_d_error_right", "tau_d_error_left")
"""What the ring of the last 10 s keeps of each row."""


class MetricSums(NamedTuple):
    """The running sums of one run's metrics, updated in place by :func:`accumulate`.

    Attributes:
        counts: ``(3,)`` rows taken, rows in the ring, the ring's next slot.
        pos_sq: ``(1,)`` sum of squared position errors.
        vel_sq: ``(2,)`` sums of squared velocity errors ``[u, w]``.
        chatter: ``(2,)`` sums of ``|tau(k) - tau(k-1)|``.
        peak: ``(2,)`` largest ``|tau|``.
        last_tau: ``(2,)`` the torques of the last row taken.
        slip_sq, slip_peak, slip_above: ``(4,)`` of ``|slip ratio|`` (right, left), the
            lateral slip velocity and the constraint residual: sums of squares, maxima,
            rows above their thresholds.
        current_peak: ``(2,)`` largest ``|motor current|``.
        last: ``(4,)`` ``d_hat`` and the true ``m, I, d`` of the last row taken.
        window: ``(rows, 5)`` the ring of the last 10 s (:data:`WINDOW_COLUMNS`).
    """

    counts: NDArray[np.int64]
    pos_sq: Array
    vel_sq: Array
    chatter: Array
    peak: Array
    last_tau: Array
    slip_sq: Array
    slip_peak: Array
    slip_above: Array
    current_peak: Array
    last: Array
    window: Array


def window_rows(control_dt: float) -> int:
    """Rows the ring keeps: the last 10 s at ``control_dt`` (s), and two to spare."""
    return math.ceil(LAST_S / control_dt) + 2


def new_sums(control_dt: float) -> MetricSums:
    """Empty sums for a run at the control period ``control_dt`` (s)."""
    nan = np.full(4, np.nan)
    return MetricSums(np.zeros(3, np.int64), np.zeros(1), np.zeros(2), np.zeros(2),
                      np.zeros(2), np.zeros(2), np.zeros(4), np.zeros(4), np.zeros(4),
                      np.zeros(2), nan, np.empty((window_rows(control_dt), 5)))  # fmt: skip


def _leaf_sum(x: Array, lo: int, n: int) -> float:
    """A block of at most 128 of numpy's pairwise sum: eight running sums, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += x[i]
        return res
    r0, r1, r2, r3 = x[lo], x[lo + 1], x[lo + 2], x[lo + 3]
    r4, r5, r6, r7 = x[lo + 4], x[lo + 5], x[lo + 6], x[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0, r1, r2, r3 = r0 + x[j], r1 + x[j + 1], r2 + x[j + 2], r3 + x[j + 3]
        r4, r5, r6, r7 = r4 + x[j + 4], r5 + x[j + 5], r6 + x[j + 6], r7 + x[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += x[lo + i]
        i += 1
    return res


def pairwise_sum(x: Array, lo: int, n: int) -> float:
    """``x[lo : lo + n]``'s sum as numpy adds a contiguous block: halves (cut at a multiple
    of eight) summed separately and added, down to blocks of 128 (:func:`_leaf_sum`).
    Written with an explicit stack of the halves, in numpy's order, so that it compiles."""
    if n <= 128:
        return _leaf_sum(x, lo, n)
    starts = np.empty(192, np.int64)
    sizes = np.empty(192, np.int64)
    opened = np.zeros(192, np.bool_)
    values = np.empty(64)
    starts[0], sizes[0], opened[0] = lo, n, False
    top, held = 1, 0
    while top > 0:
        top -= 1
        a, m = starts[top], sizes[top]
        if m <= 128:
            values[held] = _leaf_sum(x, a, m)
            held += 1
        elif opened[top]:  # both halves are summed: the first under the second
            values[held - 2] = values[held - 2] + values[held - 1]
            held -= 1
        else:
            half = m // 2
            half -= half % 8
            opened[top] = True
            top += 1
            starts[top], sizes[top], opened[top] = a + half, m - half, False
            top += 1
            starts[top], sizes[top], opened[top] = a, half, False
            top += 1
    return values[0]


def _maximum(a: float, b: float) -> float:
    """``np.maximum``: the larger, NaN if either is."""
    return a if (a >= b or math.isnan(a)) else b


def accumulate(sums: MetricSums, rows: Array) -> None:
    """Take the next consecutive ``(k, WIDTH)`` rows of the run into ``sums``."""
    k = rows.shape[0]
    if k == 0:
        return
    counts = sums.counts
    first = counts[0] == 0
    squares = np.empty(k)
    for i in range(k):
        e = np.hypot(rows[i, _X] - rows[i, _XR], rows[i, _Y] - rows[i, _YR])
        squares[i] = e * e
    sums.pos_sq[0] += 0.0 + pairwise_sum(squares, 0, k)
    for j in range(2):
        vel = 0.0
        chatter = 0.0
        top = rows[0, _TAU + j]
        bottom = top
        current = abs(rows[0, _CURRENT + j])
        previous = rows[0, _TAU + j] if first else sums.last_tau[j]
        for i in range(k):
            ev = rows[i, _V_STAR + j] - rows[i, _V + j]
            vel += ev * ev
            tau = rows[i, _TAU + j]
            if i > 0 or not first:
                chatter += abs(tau - previous)
            previous = tau
            top = _maximum(top, tau)
            bottom = -_maximum(-bottom, -tau)
            current = _maximum(current, abs(rows[i, _CURRENT + j]))
        sums.vel_sq[j] += vel
        sums.chatter[j] += chatter
        sums.peak[j] = _maximum(sums.peak[j], _maximum(top, -bottom))
        sums.last_tau[j] = rows[k - 1, _TAU + j]
        sums.current_peak[j] = _maximum(sums.current_peak[j], current)
    for j in range(4):
        col = _RATIO + j if j < 2 else (_SLIP_LAT if j == 2 else _SLIP)
        sq = 0.0
        top = abs(rows[0, col])
        above = 0
        for i in range(k):
            s = abs(rows[i, col])
            sq += s * s
            top = _maximum(top, s)
            if s > _SLIP_LIMITS[j]:
                above += 1
        sums.slip_sq[j] += sq
        sums.slip_peak[j] = _maximum(sums.slip_peak[j], top)
        sums.slip_above[j] += above
    last = sums.last
    last[0] = rows[k - 1, _D_HAT]
    for j in range(3):
        last[1 + j] = rows[k - 1, _TRUTH + j]
    window = sums.window
    size = window.shape[0]
    for i in range(k):
        slot = counts[2]
        window[slot, 0] = rows[i, _T]
        window[slot, 1] = np.hypot(rows[i, _X] - rows[i, _XR], rows[i, _Y] - rows[i, _YR])
        window[slot, 2] = (rows[i, _PHIR] - rows[i, _PHI] + _PI) % _TWO_PI - _PI
        window[slot, 3] = rows[i, _TAU_D] - rows[i, _TAU_D_HAT]
        window[slot, 4] = rows[i, _TAU_D + 1] - rows[i, _TAU_D_HAT + 1]
        counts[2] = slot + 1 if slot + 1 < size else 0
    counts[1] = min(counts[1] + k, size)
    counts[0] += k


def _rms(x: Array) -> Array:
    return np.sqrt(np.mean(np.square(x), axis=0)) if len(x) else np.full(x.shape[1:], np.nan)


def _finite_or_none(x: Any) -> Any:
    if isinstance(x, (list, tuple)):
        return [_finite_or_none(v) for v in x]
    if isinstance(x, dict):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


class RunMetrics:
    """Accumulates the summary metrics of one run from its rows, block by block.

    Args:
        control_dt: the control period (s): the time between rows.
        accumulator: what :meth:`add` runs, :func:`accumulate` or the same compiled
            (``wmr_mujoco.sim.kernel.fast(accumulate)``).

    A run's step loop fills :attr:`sums` itself (:func:`~wmr_mujoco.sim.loop.run_chunk`);
    :meth:`add` is for rows from elsewhere (a log).
    """

    def __init__(
        self, control_dt: float, *, accumulator: Callable[[MetricSums, Array], None] = accumulate
    ) -> None:
        self.control_dt = float(control_dt)
        self.sums = new_sums(control_dt)
        self._accumulate = accumulator

    @property
    def n(self) -> int:
        """Rows taken so far."""
        return int(self.sums.counts[0])

    def add(self, rows: Array) -> None:
        """Take the next consecutive ``(k, WIDTH)`` rows of the run."""
        self._accumulate(self.sums, np.ascontiguousarray(rows))

    def _window(self) -> Array:
        """The ring's rows in time order."""
        s = self.sums
        held, nxt = int(s.counts[1]), int(s.counts[2])
        ring = s.window
        if held < ring.shape[0]:
            return ring[:held]
        return np.concatenate([ring[nxt:], ring[:nxt]])

    def summary(
        self,
        *,
        planned_duration: float,
        complete: bool,
        wall_time_s: float = math.nan,
    ) -> dict[str, Any]:
        """The metrics of the rows taken so far (non-finite values become ``None``).

        Args:
            planned_duration: the run's ``sim.duration`` (s).
            complete: whether the run ran to its end (else it stopped after the last row).
            wall_time_s: the wall-clock time of the run (s), for the real-time factor.
        """
        s = self.sums
        n = self.n
        win = self._window()
        t = win[:, 0]
        t_end = planned_duration if complete else (float(t[-1]) + self.control_dt if n else 0.0)
        # The last 10 s (t increases), as the first row at or after t_end - 10 s.
        last = win[int(np.searchsorted(t, t_end - LAST_S - 1e-9, side="left")) :]
        sim_time = n * self.control_dt
        vel_rms = np.sqrt(s.vel_sq / n) if n else np.full(2, np.nan)
        chatter = s.chatter / (n - 1) if n > 1 else np.full(2, np.nan)
        slip_rms = np.sqrt(s.slip_sq / n) if n else np.full(4, np.nan)
        slip_peak = s.slip_peak if n else np.full(4, np.nan)
        above = s.slip_above * self.control_dt
        summary = {
            "position_error_rms_m": math.sqrt(s.pos_sq[0] / n) if n else math.nan,
            "position_error_rms_last10s_m": float(_rms(last[:, 1])) if n else math.nan,
            "heading_error_rms_last10s_rad": float(_rms(last[:, 2])) if n else math.nan,
            "velocity_error_rms": dict(zip(("u", "w"), vel_rms.tolist(), strict=True)),
            "tau_d_hat_error_rms_last10s_Nm": _rms(last[:, 3:5]).tolist(),
            "d_hat_final_m": float(s.last[0]) if n else math.nan,
            "torque_peak_Nm": s.peak.tolist() if n else [math.nan] * 2,
            "chattering_index": chatter.tolist(),
            "slip_ratio_rms": slip_rms[:2].tolist(),
            "slip_ratio_peak": slip_peak[:2].tolist(),
            "slip_ratio_time_above_s": above[:2].tolist(),
            "lateral_slip_rms_m_s": float(slip_rms[2]),
            "lateral_slip_peak_m_s": float(slip_peak[2]),
            "lateral_slip_time_above_s": float(above[2]),
            "constraint_residual_rms_m_s": float(slip_rms[3]),
            "constraint_residual_peak_m_s": float(slip_peak[3]),
            "constraint_residual_time_above_s": float(above[3]),
            "slip_thresholds": {
                "ratio": SLIP_RATIO_THRESHOLD,
                "velocity_m_s": SLIP_VELOCITY_THRESHOLD,
            },
            "d_true_final_m": float(s.last[3]),
            "m_true_final_kg": float(s.last[1]),
            "motor_current_peak_A": s.current_peak.tolist() if n else [math.nan] * 2,
            "wall_time_s": wall_time_s,
            "real_time_factor": sim_time / wall_time_s if wall_time_s > 0 else math.nan,
        }
        return dict(_finite_or_none(summary))
