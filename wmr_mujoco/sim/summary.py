"""The summary of a run, declared once: every key of ``summary.json`` with its unit, label,
components and window, and the typed, frozen objects that hold the values.

:class:`Metrics` is the declaration of the summary metrics: one field per metric, in the
order ``summary.json`` writes them, each declared with :func:`metric` (unit, label, meaning,
window, where it shows). A field's type gives its components: a float is a scalar, a
:class:`Wheels` the pair ``[right, left]``, a :class:`Channels` ``{u, w}``, an
:class:`Events` one value per kind of scenario event. :class:`RunSummary` is a whole
``summary.json``: how the run ended (its fields declared the same way) and its
:class:`Metrics`. From these two follow, as :data:`SIGNALS` drives the rows,

- :data:`METRICS` and :data:`SUMMARY_KEYS`: one :class:`MetricSpec` per metric or key;
- the JSON of a run (:meth:`RunSummary.as_json`), its flat columns (:func:`flatten`, the
  batch store's and ``results.csv``'s), :data:`COLUMNS`;
- the tables that show metrics (``wmr run``'s summary, the reproduction report, the batch
  plots, ``wmr compare``'s differences, ``wmr stress``'s heat maps, ``wmr tune``'s objective
  terms): the metrics whose :attr:`MetricSpec.shows` names the table.

Adding a metric is one field here and the code that computes it
(:mod:`wmr_mujoco.sim.metrics`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

Show = Literal["table", "plot", "objective", "compare", "stress", "rank"]
"""Where a metric shows: ``table`` the summary tables (``wmr run``, the reproduction
report), ``plot`` a batch's figures, ``objective`` a ``wmr tune`` objective term,
``compare`` the closed-loop differences of ``wmr compare``, ``stress`` ``wmr stress``'s
heat maps; ``rank`` the one metric that ranks runs (:data:`RANK`: a batch's worst run,
``wmr stress``'s tables and its break criterion)."""


class Wheels(NamedTuple):
    """A pair per wheel, written ``[right, left]``."""

    right: float
    left: float


class Channels(NamedTuple):
    """A pair per velocity channel, written ``{"u": .., "w": ..}``."""

    u: float
    w: float


class Events(NamedTuple):
    """One value per kind of scenario event, written ``{"start": .., ...}``; NaN (``null``)
    where the run has no event of that kind. The kinds
    (:func:`wmr_mujoco.sim.events.scenario_events`):

    - ``start``: the start of the run, ``t = 0``;
    - ``release``: the payload's release (``payload.release``);
    - ``collision``: the start of an ``impulse`` disturbance term;
    - ``patch``: the reference point's entry into a friction region (``ground.regions``).
    """

    start: float
    release: float
    collision: float
    patch: float


class SlipThresholds(NamedTuple):
    """The thresholds of the slip times, written ``{"ratio": .., "velocity_m_s": ..}``."""

    ratio: float
    velocity_m_s: float


class SettlingBands(NamedTuple):
    """The bands of the settling times, written ``{"position_m": .., "heading_rad": ..}``."""

    position_m: float
    heading_rad: float


EVENT_KINDS: tuple[str, ...] = Events._fields
"""The kinds of scenario event, in :class:`Events` order."""

_LISTS: tuple[type, ...] = (Wheels,)
"""Pairs written as JSON lists; the other pairs are objects keyed by component."""


@dataclass(frozen=True)
class MetricSpec:
    """One key of ``summary.json``.

    Attributes:
        name: the key.
        unit: its SI unit (``1`` for a ratio, ``""`` for words and flags).
        label: a short name for tables (``position error RMS``).
        doc: what it is, for the reference docs.
        window: the part of the run it covers: ``run``, ``last 10 s``, ``10 s before the
            last 10 s``, ``first 2 s``, ``end``, ``each event`` (from each scenario event to
            the next), ``wall clock``, or ``""``.
        components: the names of its components (``("right", "left")``), ``()`` for one value.
        listed: its components are written as a list (else as an object).
        shows: the tables it shows in (:data:`Show`).
        always: every run writes it (else only some runs: ``plugin_failure``).
    """

    name: str
    unit: str
    label: str
    doc: str
    window: str = ""
    components: tuple[str, ...] = ()
    listed: bool = False
    shows: frozenset[str] = frozenset()
    always: bool = True

    @property
    def columns(self) -> tuple[str, ...]:
        """Its flat columns (the batch store's): ``name_<component>``, or ``name``."""
        return tuple(f"{self.name}_{c}" for c in self.components) or (self.name,)

    @property
    def title(self) -> str:
        """The label with its window, components and unit: a table's row or column head."""
        window = f", {self.window}" if self.window not in ("", "run", "end", "wall clock") else ""
        parts: dict[tuple[str, ...], str] = {("right", "left"): " [R, L]", ("u", "w"): " [u, w]"}
        comps = parts.get(self.components, f" [{', '.join(self.components)}]")
        unit = f" ({self.unit})" if self.unit and self.unit != "1" else ""
        return f"{self.label}{window}{comps if self.components else ''}{unit}"


def metric(
    unit: str,
    label: str,
    doc: str,
    *,
    window: str = "run",
    shows: tuple[Show, ...] = (),
    always: bool = True,
    default: Any = dataclasses.MISSING,
) -> Any:
    """A field of :class:`Metrics` or :class:`RunSummary`: the declaration of one key."""
    info = {"unit": unit, "label": label, "doc": doc, "window": window,
            "shows": frozenset(shows), "always": always}  # fmt: skip
    return field(default=default, metadata={"metric": info})


LAST = "last 10 s"
BEFORE_LAST = "10 s before the last 10 s"
START_UP = "first 2 s"
EVENT = "each event"

_ESTIMATE: tuple[Show, ...] = ("table", "plot", "objective", "compare")


@dataclass(frozen=True)
class Metrics:
    """The summary metrics of a run (:mod:`wmr_mujoco.sim.metrics` computes them); NaN
    where a run has too few rows for one. "Position error" is the distance between Pc and
    the reference point, "heading error" the wrapped ``phi_r - phi``."""

    position_error_rms_m: float = metric(
        "m",
        "position error RMS",
        "RMS position error over the whole run",
        shows=("table", "objective", "compare"),
    )
    position_error_rms_last10s_m: float = metric(
        "m",
        "position error RMS",
        "RMS position error over the last 10 s",
        window=LAST,
        shows=("table", "plot", "objective", "compare", "stress", "rank"),
    )
    position_error_rms_before_last10s_m: float = metric(
        "m",
        "position error RMS",
        "RMS position error over the 10 s before the last 10 s "
        "(`null` for a run of 10 s or less): with a payload released 10 s before the end, the "
        "error while it is carried",
        window=BEFORE_LAST,
        shows=("table", "compare"),
    )
    heading_error_rms_last10s_rad: float = metric(
        "rad",
        "heading error RMS",
        "RMS of `phi_r - phi`, wrapped to `[-pi, pi)`, over the last 10 s",
        window=LAST,
        shows=("table", "objective", "compare"),
    )
    velocity_error_rms: Channels = metric(
        "m/s, rad/s",
        "velocity error RMS",
        "RMS of `v* - v` over the whole run",
        shows=("table", "objective", "compare"),
    )
    tau_d_hat_error_rms_last10s_Nm: Wheels = metric(
        "N m",
        "tau_d estimate error RMS",
        "RMS of `tau_d - tau_d_hat` over the last 10 s",
        window=LAST,
        shows=_ESTIMATE,
    )
    d_hat_final_m: float = metric(
        "m",
        "d_hat at the end",
        "`d_hat` at the end of the run",
        window="end",
        shows=("table", "objective", "compare"),
    )
    torque_peak_Nm: Wheels = metric(
        "N m",
        "peak torque",
        "largest `abs(tau)` of the run",
        shows=("table", "plot", "objective", "compare", "stress"),
    )
    chattering_index: Wheels = metric(
        "N m/step",
        "chattering index",
        "mean `abs(tau(k) - tau(k-1))` per control step",
        shows=("table", "plot", "objective", "compare", "stress"),
    )
    slip_ratio_rms: Wheels = metric(
        "1",
        "slip ratio RMS",
        "RMS of each wheel's longitudinal slip ratio (0 on the "
        "analytic plant; [physics.md](physics.md#slip))",
    )
    slip_ratio_peak: Wheels = metric(
        "1", "slip ratio peak", "largest `abs` of each wheel's slip ratio"
    )
    slip_ratio_time_above_s: Wheels = metric(
        "s", "time slipping", "time each wheel's `abs(slip ratio)` exceeds `slip_thresholds.ratio`"
    )
    start_up_slip_time_s: Wheels = metric(
        "s",
        "time slipping",
        "that time within the start-up, the first 2 s (the wheel spin "
        "of the paper's initial error, [mujoco.md](mujoco.md#start-up-wheel-spin))",
        window=START_UP,
    )
    lateral_slip_rms_m_s: float = metric(
        "m/s", "lateral slip RMS", "RMS of the lateral slip velocity at the wheel contacts"
    )
    lateral_slip_peak_m_s: float = metric("m/s", "lateral slip peak", "its largest `abs`")
    lateral_slip_time_above_s: float = metric(
        "s", "time sliding sideways", "time it exceeds `slip_thresholds.velocity_m_s`"
    )
    constraint_residual_rms_m_s: float = metric(
        "m/s",
        "constraint residual RMS",
        "RMS of the nonholonomic constraint's residual, the lateral velocity of P0",
    )
    constraint_residual_peak_m_s: float = metric(
        "m/s", "constraint residual peak", "its largest `abs`"
    )
    constraint_residual_time_above_s: float = metric(
        "s", "time off the constraint", "time it exceeds `slip_thresholds.velocity_m_s`"
    )
    slip_thresholds: SlipThresholds = metric(
        "1, m/s", "slip thresholds", "the thresholds of the times above", window=""
    )
    d_true_final_m: float = metric(
        "m",
        "true d at the end",
        "the true `d` at the end (a payload changes it; compare with `d_hat_final_m`)",
        window="end",
    )
    m_true_final_kg: float = metric(
        "kg", "true m at the end", "the true `m` at the end", window="end"
    )
    motor_current_peak_A: Wheels = metric(
        "A", "peak motor current", "largest `abs` of each motor's current (0 without motors)"
    )
    position_error_iae_m_s: float = metric(
        "m s",
        "position error IAE",
        "integral of the absolute position error, `sum |e| T` over the control steps",
        shows=("objective", "compare", "stress"),
    )
    position_error_ise_m2_s: float = metric(
        "m^2 s",
        "position error ISE",
        "integral of the squared position error, `sum e^2 T`",
        shows=("objective", "compare"),
    )
    position_error_itae_m_s2: float = metric(
        "m s^2",
        "position error ITAE",
        "integral of the time-weighted absolute position "
        "error, `sum t |e| T`: what is left late weighs more than the transient",
        shows=("objective", "compare"),
    )
    heading_error_iae_rad_s: float = metric(
        "rad s",
        "heading error IAE",
        "integral of the absolute heading error",
        shows=("objective", "compare"),
    )
    heading_error_ise_rad2_s: float = metric(
        "rad^2 s",
        "heading error ISE",
        "integral of the squared heading error",
        shows=("objective", "compare"),
    )
    heading_error_itae_rad_s2: float = metric(
        "rad s^2",
        "heading error ITAE",
        "integral of the time-weighted absolute heading error",
        shows=("objective", "compare"),
    )
    torque_energy_N2m2_s: float = metric(
        "N^2 m^2 s",
        "control energy",
        "integral of `tau_right^2 + tau_left^2` (the torques applied)",
        shows=("objective", "compare", "stress"),
    )
    absolute_work_J: float = metric(
        "J",
        "absolute work",
        "integral of `abs(tau_right omega_right) + abs(tau_left "
        "omega_left)` at the wheel speeds `omega`: the work the torques do, braking counted "
        "as spent",
        shows=("objective", "compare"),
    )
    chattering_frequency_Hz: Wheels = metric(
        "Hz",
        "chattering frequency",
        "the dominant frequency of `tau` above "
        "`chattering_cutoff_Hz` over the last 10 s (`null` when that part holds at most 1e-9 "
        "of the power: a slow torque's leakage)",
        window=LAST,
        shows=("compare",),
    )
    chattering_power_N2m2: Wheels = metric(
        "N^2 m^2",
        "chattering power",
        "the mean square of the part of `tau` above "
        "`chattering_cutoff_Hz` over the last 10 s (its spectrum, mean removed)",
        window=LAST,
        shows=("objective", "compare", "stress"),
    )
    chattering_cutoff_Hz: float = metric(
        "Hz", "chattering cut-off", "the cut-off of the two above", window=""
    )
    position_settling_time_s: Events = metric(
        "s",
        "position settling time",
        "time from the event until the position error "
        "stays within `settling_bands.position_m` up to the next event or the end; `null` if "
        "it does not (or no such event: see `event_times_s`); the worst over events of a kind",
        window=EVENT,
        shows=("objective", "compare"),
    )
    heading_settling_time_s: Events = metric(
        "s",
        "heading settling time",
        "the same of the heading error and `settling_bands.heading_rad`",
        window=EVENT,
        shows=("objective", "compare"),
    )
    position_overshoot: Events = metric(
        "1",
        "position overshoot",
        "after the event's largest position error (the vector "
        "from Pc to the reference point), the largest excursion of Pc past the reference "
        "point the other way, as a fraction of it (a step's classical overshoot)",
        window=EVENT,
        shows=("objective", "compare"),
    )
    heading_overshoot: Events = metric(
        "1",
        "heading overshoot",
        "the same of the heading error",
        window=EVENT,
        shows=("objective", "compare"),
    )
    settling_bands: SettlingBands = metric(
        "m, rad", "settling bands", "the bands of the settling times", window=""
    )
    event_times_s: Events = metric(
        "s",
        "event times",
        "when the first event of each kind happened (`null`: none in the run's planned duration)",
        window="",
    )
    wall_time_s: float = metric(
        "s",
        "wall-clock time",
        "wall-clock time of the simulation; depends on the machine",
        window="wall clock",
    )
    real_time_factor: float = metric(
        "1", "real-time factor", "simulated time over wall-clock time", window="wall clock",
        shows=("table",))  # fmt: skip


@dataclass(frozen=True)
class RunSummary:
    """A run's ``summary.json``: how it ended and its :class:`Metrics`."""

    scenario: str | None = metric("", "scenario", "the scenario's name", window="")
    plant: str = metric("", "plant", "`mujoco` or `analytic`", window="", default="mujoco")
    duration_s: float = metric(
        "s",
        "duration",
        "simulated time actually run: shorter than planned if the run diverged or was interrupted",
        default=math.nan,
    )
    diverged: bool = metric(
        "",
        "diverged",
        "whether the run stopped early: a non-finite state or torque, a "
        "MuJoCo warning, or a bound exceeded (`sim.max_position_error`, `sim.max_torque`)",
        window="",
        default=False,
    )
    divergence_reason: str | None = metric(
        "", "why it diverged", "why, in words (`null` otherwise)", window="", default=None
    )
    interrupted: bool = metric(
        "",
        "interrupted",
        "whether the run was cut short by Ctrl-C or a signal",
        window="",
        default=False,
    )
    metrics: Metrics | None = None
    plugin_failure: str | None = metric(
        "",
        "plugin failure",
        "a run its controller plugin's failure ended: the line naming "
        "the plugin, the control step and what it did "
        "([robustness.md](robustness.md#controller-plugins-are-untrusted))",
        window="",
        always=False,
        default=None,
    )
    log_error: str | None = metric(
        "", "log error", "a run whose log could not be written to its end: why", window="",
        always=False, default=None)  # fmt: skip

    def as_json(self) -> dict[str, object]:
        """``summary.json``: its keys in declaration order, non-finite numbers as ``None``;
        ``scenario`` only when known, ``plugin_failure`` and ``log_error`` only when set."""
        out: dict[str, object] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "metrics":
                if value is not None:
                    out.update(_metrics_json(value))
            elif value is not None or (f.metadata["metric"]["always"] and f.name != "scenario"):
                out[f.name] = _json_value(value)
        return out

    def columns(self) -> dict[str, object]:
        """Its flat columns (:func:`flatten` of :meth:`as_json`)."""
        return flatten(self.as_json())


def _json_value(value: object) -> object:
    if isinstance(value, tuple) and hasattr(value, "_fields"):
        if isinstance(value, _LISTS):
            return [_finite(v) for v in value]
        return {k: _finite(v) for k, v in zip(value._fields, value, strict=True)}
    return _finite(value)


def _finite(v: object) -> object:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _metrics_json(m: Metrics) -> Iterator[tuple[str, object]]:
    for f in dataclasses.fields(m):
        yield f.name, _json_value(getattr(m, f.name))


def _specs(cls: type) -> tuple[MetricSpec, ...]:
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        info = f.metadata.get("metric")
        if info is None:
            continue
        kind = hints[f.name]
        comps: tuple[str, ...] = getattr(kind, "_fields", ())
        out.append(MetricSpec(f.name, info["unit"], info["label"], info["doc"], info["window"],
                              comps, kind in _LISTS, info["shows"], info["always"]))  # fmt: skip
    return tuple(out)


METRICS: tuple[MetricSpec, ...] = _specs(Metrics)
"""Every summary metric (a field of :class:`Metrics`), in ``summary.json`` order."""

_RUN: tuple[MetricSpec, ...] = _specs(RunSummary)

SUMMARY_KEYS: tuple[MetricSpec, ...] = (
    *(s for s in _RUN if s.always),
    *METRICS,
    *(s for s in _RUN if not s.always),
)
"""Every key of ``summary.json`` in the order a run writes them: how it ended, the metrics,
then the keys only some runs write (:attr:`MetricSpec.always` false)."""

SPECS: Mapping[str, MetricSpec] = {s.name: s for s in SUMMARY_KEYS}
"""Each key's spec by name."""

COLUMNS: tuple[str, ...] = tuple(c for s in SUMMARY_KEYS if s.always for c in s.columns)
"""The flat columns of every summary (the batch store's, ``results.csv``'s), in order."""

TIMING_COLUMNS: tuple[str, ...] = tuple(
    c for s in METRICS if s.window == "wall clock" for c in s.columns
)
"""Columns that measure the machine, not the run: they differ between executors."""


def showing(where: Show) -> tuple[MetricSpec, ...]:
    """The metrics that show in ``where``, in declaration order."""
    return tuple(s for s in METRICS if where in s.shows)


RANK: MetricSpec = next(s for s in METRICS if "rank" in s.shows)
"""The metric that ranks runs: the tracking error over the last 10 s."""


def worst_of(row: Mapping[str, Any], spec: MetricSpec) -> float:
    """The largest magnitude of ``spec``'s columns in the flat ``row`` (:func:`flatten`): of
    both wheels, both channels, and for a per-event metric of every event the run had (its
    ``event_times_s`` column set); NaN if a column is missing or not a finite number, and
    ``inf`` for an event without a value (a settling time that never came)."""
    vals = []
    for comp, col in zip(spec.components or ("",), spec.columns, strict=True):
        v = row.get(col)
        if spec.window == EVENT:
            if row.get(f"event_times_s_{comp}") is None:
                continue  # no such event in the run
            if v is None:
                return math.inf
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return math.nan
        vals.append(abs(float(v)))
    return max(vals) if vals else math.nan


def flatten(summary: Mapping[str, Any]) -> dict[str, object]:
    """A summary's JSON -> flat columns: ``[right, left]`` -> ``_right``/``_left``, objects ->
    ``_<key>``, other lists -> ``_<i>``, booleans -> 0/1, non-finite numbers -> ``None``.
    Keys it does not declare (a measure a job adds) are flattened the same way."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if isinstance(value, dict):
            for k, v in value.items():
                out[f"{key}_{k}"] = column_value(v)
        elif isinstance(value, (list, tuple)):
            names = ("right", "left") if len(value) == 2 else [str(i) for i in range(len(value))]
            for name, v in zip(names, value, strict=True):
                out[f"{key}_{name}"] = column_value(v)
        else:
            out[key] = column_value(value)
    return out


def column_value(v: Any) -> Any:
    """One value as a column holds it (:func:`flatten`)."""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return v


_SHOW_ORDER: tuple[Show, ...] = ("table", "plot", "objective", "compare", "stress", "rank")


def rows_for_docs() -> list[tuple[str, str, str, str, str, str]]:
    """``(key, unit, components, window, shows, meaning)`` of every key of ``summary.json``,
    in order (the reference docs' table): components as ``[right, left]`` (a list) or
    ``{u, w}`` (an object), the tables it shows in (:data:`Show`) comma-separated."""
    out = []
    for s in SUMMARY_KEYS:
        comps = ""
        if s.components:
            inner = ", ".join(s.components)
            comps = f"[{inner}]" if s.listed else f"{{{inner}}}"
        shows = ", ".join(w for w in _SHOW_ORDER if w in s.shows)
        out.append((s.name, s.unit, comps, s.window, shows, s.doc))
    return out
