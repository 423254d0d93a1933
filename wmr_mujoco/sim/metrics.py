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

The metrics, their units, windows and meanings are declared once, in
:class:`wmr_mujoco.sim.summary.Metrics`; :meth:`RunMetrics.summary` returns one. The measures
controller papers report (IAE, ISE, ITAE, energies, settling time and overshoot after each
scenario event, the chattering's spectrum) are computed as :mod:`wmr_mujoco.sim.performance`
says.

Memory per run: the ring holds :func:`window_rows` rows of :data:`WINDOW_COLUMNS` (10 002
rows of 7 floats at the paper's 1 ms: 0.56 MB), the ring of the last 20 s twice as many of
:data:`TRAIL_COLUMNS` (0.32 MB), the events :data:`~wmr_mujoco.sim.
performance.EVENT_STATE` floats each; the rest is a few dozen floats.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.signals import COLUMNS
from wmr_mujoco.sim.performance import (
    CHATTERING_CUTOFF_HZ,
    SETTLING_BAND_M,
    SETTLING_BAND_RAD,
    chattering_spectrum,
    event_measures,
    new_event_state,
    track_event,
)
from wmr_mujoco.sim.summary import (
    EVENT_KINDS,
    Channels,
    Events,
    Metrics,
    SettlingBands,
    SlipThresholds,
    Wheels,
)

Array = NDArray[np.float64]

LAST_S = 10.0
"""Length (s) of the final window of the "last10s" metrics, and of the window before it."""

START_UP_S = 2.0
"""The start-up (s) of ``start_up_slip_time_s``: the paper's initial error is taken up by
a torque spike within 0.1 s, which spins the wheels for up to some 0.2 s on MuJoCo's floor;
a run whose wheels keep spinning after it diverges within about 1.3 s."""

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
_OMEGA = COLUMNS["wheel_speed"].start
_SLIP_LIMITS = (SLIP_RATIO_THRESHOLD, SLIP_RATIO_THRESHOLD, SLIP_VELOCITY_THRESHOLD,
                SLIP_VELOCITY_THRESHOLD)  # fmt: skip
_PI = math.pi
_TWO_PI = 2.0 * math.pi

WINDOW_COLUMNS = (
    "t",
    "position_error",
    "heading_error",
    "tau_d_error_right",
    "tau_d_error_left",
    "tau_right",
    "tau_left",
)
"""What the ring of the last 10 s keeps of each row."""

TRAIL_COLUMNS = ("t", "position_error")
"""What the ring of the last 20 s (the "last10s" window and the one before) keeps of each
row."""


class MetricSums(NamedTuple):
    """The running sums of one run's metrics, updated in place by :func:`accumulate`.

    Attributes:
        counts: ``(4,)`` rows taken, rows in the ring, the ring's next slot, the event whose
            window the last row was in.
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
        window: ``(rows, 7)`` the ring of the last 10 s (:data:`WINDOW_COLUMNS`).
        integrals: ``(8,)`` sums over the rows of ``|e|``, ``e^2``, ``t |e|`` of the position
            error, the same of the heading error, ``sum tau^2`` and ``sum |tau omega|``.
        trail: ``(2 rows, 2)`` the ring of the last 20 s (:data:`TRAIL_COLUMNS`), its next
            slot the rows taken modulo its length.
        start_up_above: ``(2,)`` rows of the start-up (:data:`START_UP_S`) with
            ``|slip ratio|`` above its threshold (right, left).
        event_t: ``(events,)`` the times (s) of the scenario's events, in order, the start
            first.
        events: ``(events, EVENT_STATE)`` each event's state
            (:func:`~wmr_mujoco.sim.performance.track_event`).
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
    integrals: Array
    event_t: Array
    events: Array
    trail: Array
    start_up_above: Array


def window_rows(control_dt: float) -> int:
    """Rows the ring keeps: the last 10 s at ``control_dt`` (s), and two to spare."""
    return math.ceil(LAST_S / control_dt) + 2


def new_sums(control_dt: float, event_times: tuple[float, ...] = (0.0,)) -> MetricSums:
    """Empty sums for a run at the control period ``control_dt`` (s) whose events happen at
    ``event_times`` (s, increasing, the start first)."""
    nan = np.full(4, np.nan)
    n = len(event_times)
    return MetricSums(np.zeros(4, np.int64), np.zeros(1), np.zeros(2), np.zeros(2),
                      np.zeros(2), np.zeros(2), np.zeros(4), np.zeros(4), np.zeros(4),
                      np.zeros(2), nan, np.empty((window_rows(control_dt), 7)), np.zeros(8),
                      np.array(event_times, dtype=float), new_event_state(n),
                      np.empty((2 * window_rows(control_dt), 2)), np.zeros(2))  # fmt: skip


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
    return float(res)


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
    return float(values[0])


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
    if rows[0, _T] < START_UP_S:
        for j in range(2):
            above = 0
            for i in range(k):
                if rows[i, _T] < START_UP_S and abs(rows[i, _RATIO + j]) > SLIP_RATIO_THRESHOLD:
                    above += 1
            sums.start_up_above[j] += above
    last = sums.last
    last[0] = rows[k - 1, _D_HAT]
    for j in range(3):
        last[1 + j] = rows[k - 1, _TRUTH + j]
    window = sums.window
    size = window.shape[0]
    trail = sums.trail
    for i in range(k):
        slot = counts[2]
        window[slot, 0] = rows[i, _T]
        window[slot, 1] = np.hypot(rows[i, _X] - rows[i, _XR], rows[i, _Y] - rows[i, _YR])
        behind = (counts[0] + i) % trail.shape[0]
        trail[behind, 0] = window[slot, 0]
        trail[behind, 1] = window[slot, 1]
        window[slot, 2] = (rows[i, _PHIR] - rows[i, _PHI] + _PI) % _TWO_PI - _PI
        window[slot, 3] = rows[i, _TAU_D] - rows[i, _TAU_D_HAT]
        window[slot, 4] = rows[i, _TAU_D + 1] - rows[i, _TAU_D_HAT + 1]
        window[slot, 5] = rows[i, _TAU]
        window[slot, 6] = rows[i, _TAU + 1]
        counts[2] = slot + 1 if slot + 1 < size else 0
    counts[1] = min(counts[1] + k, size)
    counts[0] += k
    _integrate_and_track(sums, rows)


def _integrate_and_track(sums: MetricSums, rows: Array) -> None:
    """The integral measures and the events' states of the next rows
    (:mod:`wmr_mujoco.sim.performance`)."""
    acc = sums.integrals
    event_t = sums.event_t
    j = sums.counts[3]
    for i in range(rows.shape[0]):
        t = rows[i, _T]
        ex, ey = rows[i, _XR] - rows[i, _X], rows[i, _YR] - rows[i, _Y]
        e = np.hypot(ex, ey)
        h = (rows[i, _PHIR] - rows[i, _PHI] + _PI) % _TWO_PI - _PI
        acc[0] += abs(e)
        acc[1] += e * e
        acc[2] += t * abs(e)
        acc[3] += abs(h)
        acc[4] += h * h
        acc[5] += t * abs(h)
        tr, tl = rows[i, _TAU], rows[i, _TAU + 1]
        acc[6] += tr * tr + tl * tl
        acc[7] += abs(tr * rows[i, _OMEGA]) + abs(tl * rows[i, _OMEGA + 1])
        while j + 1 < event_t.shape[0] and t >= event_t[j + 1] - 1e-9:
            j += 1
        track_event(sums.events[j], t, ex, ey, e, h)
    sums.counts[3] = j


def _rms(x: Array) -> Array:
    return np.sqrt(np.mean(np.square(x), axis=0)) if len(x) else np.full(x.shape[1:], np.nan)


def _pair(x: Array) -> Wheels:
    return Wheels(float(x[0]), float(x[1]))


class Event(NamedTuple):
    """A scenario event: its time (s) and kind (one of
    :data:`~wmr_mujoco.sim.summary.EVENT_KINDS`)."""

    t: float
    kind: str


class RunMetrics:
    """Accumulates the summary metrics of one run from its rows, block by block.

    Args:
        control_dt: the control period (s): the time between rows.
        events: the scenario's events after the start
            (:func:`~wmr_mujoco.sim.events.scenario_events`), in any order; the start (t = 0)
            is always the first.
        accumulator: what :meth:`add` runs, :func:`accumulate` or the same compiled
            (``wmr_mujoco.sim.kernel.fast(accumulate)``).

    A run's step loop fills :attr:`sums` itself (:func:`~wmr_mujoco.sim.loop.run_chunk`);
    :meth:`add` is for rows from elsewhere (a log).
    """

    def __init__(
        self,
        control_dt: float,
        *,
        events: Sequence[Event] = (),
        accumulator: Callable[[MetricSums, Array], None] = accumulate,
    ) -> None:
        for e in events:
            if e.kind not in EVENT_KINDS[1:] or not (math.isfinite(e.t) and e.t >= 0.0):
                raise ValueError(f"not a scenario event after the start: {e}")
        self.control_dt = float(control_dt)
        self.events = (Event(0.0, "start"), *sorted(events, key=lambda e: e.t))
        self.sums = new_sums(control_dt, tuple(e.t for e in self.events))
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

    def _trail(self) -> Array:
        """The ring of the last 20 s in time order."""
        ring = self.sums.trail
        n, size = self.n, ring.shape[0]
        if n < size:
            return ring[:n]
        return np.concatenate([ring[n % size :], ring[: n % size]])

    def _events(self) -> tuple[Events, Events, Events, Events, Events]:
        """Per kind of event: the settling times and overshoots (the worst over the kind's
        events; a settling time that never came is the worst), and the first event's time."""
        worst: dict[str, list[float]] = {}
        first: dict[str, float] = {}
        for e, state in zip(self.events, self.sums.events, strict=True):
            measures = event_measures(state, e.t)
            first.setdefault(e.kind, e.t)
            if e.kind not in worst:
                worst[e.kind] = list(measures)
                continue
            for i, m in enumerate(measures):
                held = worst[e.kind][i]
                worst[e.kind][i] = m if math.isnan(m) or m > held else held
        nan = [math.nan] * 4
        per = [Events(*(worst.get(k, nan)[i] for k in EVENT_KINDS)) for i in range(4)]
        return (*per, Events(*(first.get(k, math.nan) for k in EVENT_KINDS)))  # type: ignore[return-value]

    def summary(
        self,
        *,
        planned_duration: float,
        complete: bool,
        wall_time_s: float = math.nan,
    ) -> Metrics:
        """The metrics of the rows taken so far.

        Args:
            planned_duration: the run's ``sim.duration`` (s).
            complete: whether the run ran to its end (else it stopped after the last row).
            wall_time_s: the wall-clock time of the run (s), for the real-time factor.
        """
        s = self.sums
        n = self.n
        dt = self.control_dt
        win = self._window()
        t = win[:, 0]
        t_end = planned_duration if complete else (float(t[-1]) + dt if n else 0.0)
        # The last 10 s (t increases), as the first row at or after t_end - 10 s.
        last = win[int(np.searchsorted(t, t_end - LAST_S - 1e-9, side="left")) :]
        # The 10 s before them likewise, from the ring of the last 20 s.
        trail = self._trail()
        tt = trail[:, 0]
        cut = int(np.searchsorted(tt, t_end - LAST_S - 1e-9, side="left"))
        before = trail[int(np.searchsorted(tt, t_end - 2.0 * LAST_S - 1e-9, side="left")) : cut]
        sim_time = n * dt
        nan2 = np.full(2, np.nan)
        vel_rms = np.sqrt(s.vel_sq / n) if n else nan2
        chatter = s.chatter / (n - 1) if n > 1 else nan2
        slip_rms = np.sqrt(s.slip_sq / n) if n else np.full(4, np.nan)
        slip_peak = s.slip_peak if n else np.full(4, np.nan)
        above = s.slip_above * dt
        tau_d_rms = _rms(last[:, 3:5])
        integrals = s.integrals * dt if n else np.full(8, np.nan)
        spectra = [chattering_spectrum(last[:, 5 + j], dt) for j in range(2)]
        settle_pos, settle_head, over_pos, over_head, times = self._events()
        return Metrics(
            position_error_rms_m=math.sqrt(s.pos_sq[0] / n) if n else math.nan,
            position_error_rms_last10s_m=float(_rms(last[:, 1])) if n else math.nan,
            position_error_rms_before_last10s_m=float(_rms(before[:, 1])),
            heading_error_rms_last10s_rad=float(_rms(last[:, 2])) if n else math.nan,
            velocity_error_rms=Channels(float(vel_rms[0]), float(vel_rms[1])),
            tau_d_hat_error_rms_last10s_Nm=_pair(tau_d_rms),
            d_hat_final_m=float(s.last[0]) if n else math.nan,
            torque_peak_Nm=_pair(s.peak) if n else _pair(nan2),
            chattering_index=_pair(chatter),
            slip_ratio_rms=_pair(slip_rms[:2]),
            slip_ratio_peak=_pair(slip_peak[:2]),
            slip_ratio_time_above_s=_pair(above[:2]),
            start_up_slip_time_s=_pair(s.start_up_above * dt),
            lateral_slip_rms_m_s=float(slip_rms[2]),
            lateral_slip_peak_m_s=float(slip_peak[2]),
            lateral_slip_time_above_s=float(above[2]),
            constraint_residual_rms_m_s=float(slip_rms[3]),
            constraint_residual_peak_m_s=float(slip_peak[3]),
            constraint_residual_time_above_s=float(above[3]),
            slip_thresholds=SlipThresholds(SLIP_RATIO_THRESHOLD, SLIP_VELOCITY_THRESHOLD),
            d_true_final_m=float(s.last[3]),
            m_true_final_kg=float(s.last[1]),
            motor_current_peak_A=_pair(s.current_peak) if n else _pair(nan2),
            position_error_iae_m_s=float(integrals[0]),
            position_error_ise_m2_s=float(integrals[1]),
            position_error_itae_m_s2=float(integrals[2]),
            heading_error_iae_rad_s=float(integrals[3]),
            heading_error_ise_rad2_s=float(integrals[4]),
            heading_error_itae_rad_s2=float(integrals[5]),
            torque_energy_N2m2_s=float(integrals[6]),
            absolute_work_J=float(integrals[7]),
            chattering_frequency_Hz=Wheels(spectra[0][0], spectra[1][0]),
            chattering_power_N2m2=Wheels(spectra[0][1], spectra[1][1]),
            chattering_cutoff_Hz=CHATTERING_CUTOFF_HZ,
            position_settling_time_s=settle_pos,
            heading_settling_time_s=settle_head,
            position_overshoot=over_pos,
            heading_overshoot=over_head,
            settling_bands=SettlingBands(SETTLING_BAND_M, SETTLING_BAND_RAD),
            event_times_s=times,
            wall_time_s=float(wall_time_s),
            real_time_factor=sim_time / wall_time_s if wall_time_s > 0 else math.nan,
        )
