"""Where each controller breaks (``wmr stress``): every built-in controller over graded
severities of each physical effect the paper's model leaves out, on the batch engine.

Each effect (:data:`EFFECTS`) is one batch (:func:`~wmr_mujoco.sweep.run_batch`): the
scenario (default ``paper-disturbance``, the paper's case i) with the effect's base keys
set, varying ``controller.type`` over :data:`CONTROLLERS` and the effect's key over its
severities, mildest first (the first is the effect absent or harmless). The batches run on
the local pool or a Dask cluster (``--scheduler``), each in its own folder with its own
``results.sqlite``, so ``--resume`` completes a stress run cut short.

The report (:func:`write_report`) reads the batches' stores:

- ``STRESS.md``: per effect a table of the tracking error (RMS of the position error over
  the last 10 s) of each controller at each severity, ``div`` where the run diverged; and
  the **breakdown table**: the first severity at which each controller diverges or its
  error exceeds ``max_error`` (:data:`MAX_ERROR_M` by default), ``holds`` if none;
- ``stress.json``: the same numbers, with peak torque, chattering and status per run;
- ``stress_<metric>.png``: one heat map per effect (controllers by severity) of the
  tracking error, the peak torque, the chattering index and the outcome (ok, error beyond
  ``max_error``, diverged).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmr_mujoco.config import ScenarioError, from_table, load, parse_set
from wmr_mujoco.control import BUILTIN_CONTROLLERS
from wmr_mujoco.outputs import save_figure, write_json, write_text
from wmr_mujoco.sim.summary import RANK, MetricSpec, showing
from wmr_mujoco.sweep import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, BatchOptions, run_batch
from wmr_mujoco.sweep.plan import (
    MAX_RUNS,
    get_dotted,
    overlapping,
    parse_vary,
    plan_runs,
    too_many,
)
from wmr_mujoco.sweep.store import ResultStore

CONTROLLERS: tuple[str, ...] = tuple(BUILTIN_CONTROLLERS)
"""The controllers stressed: every built-in one."""

MAX_ERROR_M = 0.1
"""Tracking error (m, RMS over the last 10 s) beyond which a controller counts as broken
(case i on the flat floor: 0.037 m with the paper's controller)."""

DURATION_S = 60.0
"""Simulated time of each run, the paper's: the tracking error has settled by the last 10 s,
which is when the ice patch is crossed (x = 10-11.5 m, t = 49-57 s) and the payload
released (t = 50 s)."""


@dataclass(frozen=True)
class Effect:
    """One effect, graded.

    Attributes:
        name: its name on the command line (``--effects``).
        key: the scenario key graded.
        severities: its values, mildest first.
        unit: unit of the values.
        label: what the key means, for tables and figures.
        sets: ``KEY=VALUE`` items set first (the effect's context).
        payload: the effect is a payload of ``key`` kg, placed and released as
            :meth:`vary` says: the batch varies the whole ``payload`` table, so that the
            mildest severity is no payload at all (a release of no payload is refused).
    """

    name: str
    key: str
    severities: tuple[Any, ...]
    unit: str
    label: str
    sets: tuple[str, ...] = ()
    payload: bool = False

    def vary(self, duration: float) -> str:
        """The batch's ``--vary`` item for runs of ``duration`` (s)."""
        if not self.payload:
            return f"{self.key}={_values(self.severities)}"
        tables = [
            f"{{mass = {m!r}, position = [{PAYLOAD_X!r}, 0.0], "
            f"release = {RELEASE_AT * duration!r}}}"
            if m > 0
            else f"{{mass = {m!r}}}"
            for m in self.severities
        ]
        return f"payload={','.join(tables)}"

    def severity(self, row: Mapping[str, Any]) -> Any:
        """The severity of a stored run (``None`` if not one of this effect's)."""
        if not self.payload:
            return row.get(self.key)
        try:
            return json.loads(row["payload"])["mass"]
        except (KeyError, TypeError, ValueError):
            return None

    @property
    def keys(self) -> tuple[str, ...]:
        """The scenario keys the effect sets or varies."""
        if self.payload:
            return ("payload",)
        return (self.key, *(s.split("=", 1)[0] for s in self.sets))


PAYLOAD_X = -0.3
"""Where the payload effect places its payload: 0.3 m behind the axle (m)."""
RELEASE_AT = 5.0 / 6.0
"""When the payload effect releases its payload, as a fraction of the run: t = 50 s of the
paper's 60 s, before the last 10 s that the tracking error is measured over."""


EFFECTS: dict[str, Effect] = {
    e.name: e
    for e in (
        Effect(
            "friction",
            "ground.regions.0.friction",
            (1.0, 0.5, 0.3, 0.2, 0.15, 0.1, 0.05),
            "",
            "friction of a patch across the path (x = 10-11.5 m)",
            ("ground.regions=[{x = [10.0, 11.5], friction = 1.0}]",),
        ),
        Effect(
            "slope", "ground.slope", (0.0, 0.05, 0.1, 0.15, 0.2, 0.3), "rad", "slope rising along x"
        ),
        Effect(
            "terrain",
            "ground.terrain.amplitude",
            (0.0, 0.01, 0.02, 0.03, 0.05, 0.08),
            "m",
            "rough terrain, peak to peak (0.5 m wavelength, one caster)",
            ("robot.casters=1", "ground.terrain.wavelength=0.5"),
        ),
        Effect(
            "payload",
            "payload.mass",
            (0.0, 10.0, 20.0, 40.0, 60.0, 80.0),
            "kg",
            "payload welded 0.3 m behind the axle, released at 5/6 of the run (50 s of 60 s)",
            payload=True,
        ),
        Effect(
            "motor",
            "motor.current_limit",
            (30.0, 15.0, 10.0, 8.0, 6.0, 4.0),
            "A",
            "DC motor current limit (24 V, 30:1, 1.5 N m/A at the wheel)",
            ("motor.enabled=true",),
        ),
        Effect(
            "encoder",
            "sim.sensor.encoder_cpr",
            (0, 65536, 16384, 4096, 1024, 256),
            "counts",
            "wheel encoder counts per revolution (0: exact velocity)",
        ),
    )
}
"""The effects and their severities, mildest first."""

METRICS: tuple[MetricSpec, ...] = showing("stress")
"""The summary metrics of the heat maps and of ``stress.json``'s cells (those that show in
``stress``, :mod:`wmr_mujoco.sim.summary`); pairs take the larger wheel's value."""

TRACKING = RANK
"""The tracking error of the tables and of the break criterion (``max_error``)."""


@dataclass(frozen=True, kw_only=True)
class StressOptions:
    """What ``wmr stress`` is asked to do.

    Attributes:
        scenario: the scenario stressed (bundled name or TOML file).
        effects: the effects (names of :data:`EFFECTS`), all by default.
        controllers: the controllers, every built-in one by default.
        duration: simulated time of each run (s).
        max_error: the error (m) beyond which a controller counts as broken.
        sets: ``KEY=VALUE`` items set on the scenario before each effect's.
        workers, scheduler: where the runs execute (as ``wmr batch``).
        out: the stress run's folder (one subfolder per effect).
        resume: complete the batches held in ``out``.
        progress: progress bars on stderr (default: when stderr is a terminal).
        echo: print what is done (stderr) and the breakdown table (stdout).
        max_runs: the most runs the stress run may make, every effect's batch together
            (``--max-runs``, as ``wmr batch``).
    """

    scenario: str | Path = "paper-disturbance"
    effects: Sequence[str] = tuple(EFFECTS)
    controllers: Sequence[str] = CONTROLLERS
    duration: float = DURATION_S
    max_error: float = MAX_ERROR_M
    sets: Sequence[str] = ()
    workers: int | None = None
    scheduler: str | None = None
    out: Path = Path("stress")
    resume: bool = False
    progress: bool | None = None
    echo: bool = False
    max_runs: int = MAX_RUNS

    def __post_init__(self) -> None:
        object.__setattr__(self, "effects", tuple(self.effects))
        object.__setattr__(self, "controllers", tuple(self.controllers))
        object.__setattr__(self, "sets", tuple(self.sets))
        object.__setattr__(self, "out", Path(self.out))
        unknown = [e for e in self.effects if e not in EFFECTS]
        if unknown or not self.effects:
            raise ScenarioError(
                f"--effects {','.join(self.effects)}: expected some of {', '.join(EFFECTS)}"
            )
        bad = [c for c in self.controllers if c not in BUILTIN_CONTROLLERS]
        if bad or not self.controllers:
            raise ScenarioError(
                f"--controllers {','.join(self.controllers)}: expected some of "
                f"{', '.join(BUILTIN_CONTROLLERS)}"
            )
        for flag, names in (("--effects", self.effects), ("--controllers", self.controllers)):
            if twice := [n for i, n in enumerate(names) if n in names[:i]]:
                raise ScenarioError(f"{flag} {','.join(names)}: {twice[0]} is named twice")
        if self.max_runs < 1:
            raise ScenarioError(f"--max-runs {self.max_runs}: must be >= 1")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ScenarioError(f"--duration {self.duration}: expected a time > 0 (s)")
        if not (math.isfinite(self.max_error) and self.max_error > 0):
            raise ScenarioError(f"--max-error {self.max_error}: expected a distance > 0 (m)")


@dataclass(frozen=True)
class Cell:
    """One run of the report: a controller at a severity.

    Attributes:
        severity: the effect's value.
        status: ``ok``, ``diverged``, ``error``, or ``missing`` (not recorded yet).
        values: each of :data:`METRICS` by name (the larger wheel's of a pair; NaN where
            the run has none).
        divergence_reason: why it diverged.
        duration_s: the simulated time it ran (s).
    """

    severity: Any
    status: str
    values: Mapping[str, float] = field(default_factory=dict)
    divergence_reason: str | None = None
    duration_s: float | None = None

    @property
    def tracking(self) -> float:
        """Its tracking error (:data:`TRACKING`), NaN where missing."""
        return self.values.get(TRACKING.name, math.nan)

    def as_json(self) -> dict[str, object]:
        if self.status == "missing":
            return {"severity": self.severity, "status": self.status}
        return {
            "severity": self.severity,
            "status": self.status,
            **self.values,
            "divergence_reason": self.divergence_reason,
            "duration_s": self.duration_s,
        }


@dataclass(frozen=True)
class Breakdown:
    """The first severity at which a controller breaks (``None``: it holds, or a run is
    missing) and how (``diverged at T s``, ``error > X m``, ``holds``, ``missing``)."""

    severity: Any
    how: str


@dataclass(frozen=True)
class EffectReport:
    """One effect's part of the report: what it grades, each controller's runs in severity
    order and their breakdown; ``replaces``: what of the scenario's own it replaced."""

    key: str
    label: str
    unit: str
    severities: tuple[Any, ...]
    sets: tuple[str, ...]
    runs: Mapping[str, tuple[Cell, ...]]
    breakdown: Mapping[str, Breakdown]
    replaces: str | None = None

    def as_json(self) -> dict[str, object]:
        out: dict[str, object] = {
            "key": self.key,
            "label": self.label,
            "unit": self.unit,
            "severities": list(self.severities),
            "sets": list(self.sets),
            "runs": {c: [cell.as_json() for cell in line] for c, line in self.runs.items()},
            "breakdown": {c: dataclasses.asdict(b) for c, b in self.breakdown.items()},
        }
        if self.replaces is not None:
            out["replaces"] = self.replaces
        return out


@dataclass(frozen=True)
class StressReport:
    """The report of a stress run (``stress.json`` is :meth:`as_json`)."""

    scenario: str
    duration_s: float
    max_error_m: float
    controllers: tuple[str, ...]
    effects: Mapping[str, EffectReport]

    def as_json(self) -> dict[str, object]:
        return {
            "scenario": self.scenario,
            "duration_s": self.duration_s,
            "max_error_m": self.max_error_m,
            "controllers": list(self.controllers),
            "effects": {n: e.as_json() for n, e in self.effects.items()},
        }


@dataclass(frozen=True)
class StressOutcome:
    """What :func:`run_stress` did: the exit code, the folder, the files and the report."""

    exit_code: int
    out: Path
    files: tuple[Path, ...]
    report: StressReport


def _values(values: Sequence[Any]) -> str:
    return ",".join(repr(v) if isinstance(v, float) else str(v) for v in values)


def batch_options(options: StressOptions, effect: Effect) -> BatchOptions:
    """The batch of one effect."""
    out = options.out / effect.name
    return BatchOptions(
        scenario=options.scenario,
        vary=[f"controller.type={','.join(options.controllers)}", effect.vary(options.duration)],
        sets=[*options.sets, f"sim.duration={options.duration}", *effect.sets],
        workers=options.workers,
        scheduler=options.scheduler,
        out=out,
        resume=options.resume and (out / "results.sqlite").is_file(),
        plots=False,
        progress=options.progress,
        echo=options.echo,
        max_runs=options.max_runs,
    )


def run_stress(
    options: StressOptions, *, batch: Callable[[BatchOptions], Any] = run_batch
) -> StressOutcome:
    """Run (or, with ``resume``, complete) every effect's batch, then write the report.

    Every batch is planned and validated before the first runs, so bad input raises
    :class:`ScenarioError` before any run. A batch interrupted (Ctrl-C) stops the stress
    run; the report then covers what was recorded.
    """
    plans = validate(options)
    if options.echo:
        for line in replaced(options).values():
            print(f"wmr stress: note: {line}", file=sys.stderr)
    code = EXIT_OK
    for effect, opts in plans:
        if options.echo:
            print(
                f"wmr stress: {effect.name}: {effect.key} = {_values(effect.severities)}",
                file=sys.stderr,
            )
        outcome = batch(opts)
        code = max(code, outcome.exit_code)
        if outcome.exit_code == EXIT_INTERRUPTED:
            break
    report = collect(options)
    files = write_report(report, options.out)
    if options.echo:
        print(breakdown_table(report))
        print(f"wmr stress: report in {options.out / 'STRESS.md'}")
    exit_code = EXIT_INTERRUPTED if code == EXIT_INTERRUPTED else (EXIT_FAILED if code else EXIT_OK)
    return StressOutcome(exit_code, options.out, tuple(files), report)


def validate(options: StressOptions) -> list[tuple[Effect, BatchOptions]]:
    """Every effect's batch, each planned once (every run validated) before any runs:
    :class:`ScenarioError` for bad input, said of the options the user gave (``--effects``,
    ``--controllers``, ``--set``), not of the batches made of them."""
    plans = [(EFFECTS[name], batch_options(options, EFFECTS[name])) for name in options.effects]
    total = sum(len(e.severities) * len(options.controllers) for e, _ in plans)
    if total > options.max_runs:
        limit = too_many(options.max_runs, "a stress run")
        raise ScenarioError(
            f"a stress run of {total:,} runs ({len(plans)} effects x "
            f"{len(options.controllers)} controllers x their severities), more than {limit}"
        )
    load(str(options.scenario), options.sets)  # the user's scenario and --set, alone first
    user = [parse_set(item)[0] for item in options.sets]
    for effect, opts in plans:
        for key in user:
            if clash := next((k for k in effect.keys if overlapping(key, k)), None):
                raise ScenarioError(
                    f"--set {key}: the {effect.name} effect sets {clash} itself; drop the "
                    "--set, or the effect (--effects)"
                )
        try:
            base = load(str(opts.scenario), opts.sets)
            plan_runs(base, [parse_vary(v) for v in opts.vary], samples=None, seed=0)
        except ScenarioError as exc:
            raise ScenarioError(f"--effects {effect.name}: {_of_effect(str(exc))}") from None
    return plans


def _of_effect(message: str) -> str:
    """A batch's message about its ``--vary`` item, without the item (the user did not type
    it): what was wrong with the value."""
    return message.split(": ", 1)[1] if message.startswith("--vary ") else message


def replaced(options: StressOptions) -> dict[str, str]:
    """What of the scenario's own each effect replaces: ``{effect: one line}`` (an
    ice-patch scenario's patch, replaced by the friction effect's), for a note and the
    report."""
    scn = load(str(options.scenario), options.sets)
    plain = from_table({}).table
    out = {}
    for name in options.effects:
        effect = EFFECTS[name]
        own = []
        for key in effect.keys:
            try:
                value, default = get_dotted(scn.table, key), get_dotted(plain, key)
            except (KeyError, IndexError, ValueError, TypeError):
                continue  # the effect adds it (ground.regions.0): nothing of the scenario's
            if value != default:
                own.append(f"{key} = {_toml(value)}")
        if own:
            out[name] = f"{name}: the effect replaces the scenario's own {'; '.join(own)}"[:300]
    return out


def _toml(value: Any) -> str:
    """``value`` on one line (JSON: a table as ``{"x": [10.0, 11.5], ...}``)."""
    return json.dumps(value)


# --------------------------------------------------------------------------- the report
def collect(options: StressOptions) -> StressReport:
    """The stress report from the effects' stores (what they hold so far)."""
    effects: dict[str, EffectReport] = {}
    notes = replaced(options)
    for name in options.effects:
        effect = EFFECTS[name]
        path = options.out / name / "results.sqlite"
        rows: list[dict[str, Any]] = []
        if path.is_file():
            store = ResultStore.open(path)
            try:
                rows = store.rows()
            finally:
                store.close()
        cells: dict[str, tuple[Cell, ...]] = {}
        for ctrl in options.controllers:
            line = []
            for sev in effect.severities:
                match = [
                    r
                    for r in rows
                    if r.get("controller.type") == ctrl and effect.severity(r) == sev
                ]
                if not match:
                    line.append(Cell(sev, "missing"))
                    continue
                r = match[0]
                values = {m.name: _larger(r, m) for m in METRICS}
                line.append(Cell(sev, r["status"], values, r.get("divergence_reason"),
                                 r.get("duration_s")))  # fmt: skip
            cells[ctrl] = tuple(line)
        effects[name] = EffectReport(
            effect.key,
            effect.label,
            effect.unit,
            tuple(effect.severities),
            tuple(effect.sets),
            cells,
            {c: _breakdown(cells[c], options.max_error) for c in cells},
            notes.get(name),
        )
    return StressReport(str(options.scenario), options.duration, options.max_error,
                        tuple(options.controllers), effects)  # fmt: skip


def _larger(row: Mapping[str, Any], metric: MetricSpec) -> float:
    """A metric of a stored run: the larger of its components; NaN where missing."""
    vals = [row.get(c) for c in metric.columns]
    held = [float(v) for v in vals if isinstance(v, (int, float)) and not isinstance(v, bool)]
    return max(held) if held else math.nan


def _broken(cell: Cell, max_error: float) -> str | None:
    """Why a run counts as broken (``diverged``, ``error``), or None."""
    if cell.status in ("diverged", "error"):
        return cell.status
    if cell.status == "ok" and not cell.tracking <= max_error:  # NaN counts as broken too
        return "error"
    return None


def _breakdown(line: Sequence[Cell], max_error: float) -> Breakdown:
    """The first severity at which the controller breaks, and how."""
    for cell in line:
        if cell.status == "missing":
            return Breakdown(None, "missing")
        how = _broken(cell, max_error)
        if how == "diverged":
            at = cell.duration_s
            when = f" at {at:.3g} s" if isinstance(at, (int, float)) else ""
            return Breakdown(cell.severity, f"diverged{when}")
        if how is not None:
            return Breakdown(cell.severity, f"error > {max_error:g} m")
    return Breakdown(None, "holds")


def _cell_text(cell: Cell) -> str:
    if cell.status == "diverged":
        at = cell.duration_s
        return f"div {at:.3g} s" if isinstance(at, (int, float)) else "div"
    if cell.status != "ok":
        return cell.status
    return f"{cell.tracking * 1e3:.3g}"


def breakdown_table(report: StressReport) -> str:
    """The breakdown table as Markdown: controllers by effects, the first severity at which
    each breaks."""
    effects = report.effects
    head = (
        "| controller | "
        + " | ".join(f"{n} ({e.unit})" if e.unit else n for n, e in effects.items())
        + " |"
    )
    lines = [head, "|" + "---|" * (len(effects) + 1)]
    for ctrl in report.controllers:
        cells = []
        for e in effects.values():
            b = e.breakdown[ctrl]
            cells.append(b.how if b.severity is None else f"{b.severity:g} ({b.how})")
        lines.append(f"| `{ctrl}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown(report: StressReport) -> str:
    """``STRESS.md``: what was run, the breakdown table, a table per effect."""
    out = [
        "# Where each controller breaks",
        "",
        f"Scenario `{report.scenario}`, {report.duration_s:g} s per run; a controller "
        f"breaks where its run diverges or its tracking error (RMS of the position error over "
        f"the last 10 s) exceeds {report.max_error_m:g} m. Severities grow to the right. "
        "A run that diverges in its first seconds fails during the start-up, when the paper's "
        "torques spin the wheels (docs/physics.md#spin-up): there the outcome can change "
        "from one severity to the next without a trend.",
        "",
        "## First severity at which each controller breaks",
        "",
        breakdown_table(report),
        "",
    ]
    for name, e in report.effects.items():
        sev = e.severities
        unit = f" ({e.unit})" if e.unit else ""
        out += [
            f"## {name}: {e.label}",
            "",
            f"`{e.key}`{unit}"
            + (f"; also set: {', '.join(f'`{s}`' for s in e.sets)}" if e.sets else ""),
            "",
            *([f"Note: {e.replaces}.", ""] if e.replaces else []),
            "Tracking error, last 10 s RMS (mm); `div T s`: diverged at T s.",
            "",
            "| controller | " + " | ".join(f"{v:g}" for v in sev) + " |",
            "|" + "---|" * (len(sev) + 1),
        ]
        for ctrl, line in e.runs.items():
            out.append(f"| `{ctrl}` | " + " | ".join(_cell_text(c) for c in line) + " |")
        out.append("")
    out += ["Heat maps: " + ", ".join(f"`{f}`" for f in figure_names()), ""]
    return "\n".join(out)


def figure_names() -> list[str]:
    """The report's figure files."""
    return [f"stress_{m.name}.png" for m in METRICS] + ["stress_outcome.png"]


def write_report(report: StressReport, out: Path) -> list[Path]:
    """``STRESS.md``, ``stress.json`` and the heat maps into ``out``; the paths."""
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "STRESS.md", markdown(report))
    write_json(out / "stress.json", report.as_json())
    files = [out / "STRESS.md", out / "stress.json"]
    for metric in METRICS:
        label = f"{metric.label}, larger wheel" if metric.components else metric.label
        unit = f" ({metric.unit})" if metric.unit and metric.unit != "1" else ""
        files.append(_heatmaps(report, out / f"stress_{metric.name}.png", metric.name,
                               f"{label}{unit}"))  # fmt: skip
    files.append(_heatmaps(report, out / "stress_outcome.png", None, "outcome"))
    return files


def _heatmaps(report: StressReport, path: Path, metric: str | None, label: str) -> Path:
    """One heat map per effect, controllers by severity: ``metric`` on a log scale, or
    (``None``) the outcome of each run."""
    from matplotlib.colors import ListedColormap, LogNorm
    from matplotlib.figure import Figure

    effects = report.effects
    ctrls = report.controllers
    n = len(effects)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(4.6 * cols, 2.0 + 0.45 * len(ctrls) * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    values = (
        [
            c.values.get(metric, math.nan)
            for e in effects.values()
            for line in e.runs.values()
            for c in line
            if c.status == "ok"
        ]
        if metric
        else []
    )
    finite = [v for v in values if math.isfinite(v) and v > 0]
    norm = (
        LogNorm(min(finite), max(finite)) if len(finite) > 1 and min(finite) < max(finite) else None
    )
    outcome_map = ListedColormap(["tab:green", "tab:orange", "tab:red", "lightgrey"])
    image = None
    for ax, (name, e) in zip(axes, effects.items(), strict=False):
        grid = np.full((len(ctrls), len(e.severities)), np.nan)
        for i, ctrl in enumerate(ctrls):
            for j, cell in enumerate(e.runs[ctrl]):
                if metric is None:
                    how = (
                        _broken(cell, report.max_error_m) if cell.status != "missing" else "missing"
                    )
                    grid[i, j] = {None: 0, "error": 1, "diverged": 2, "missing": 3}[how]
                    text = ["ok", "err", "div", "-"][int(grid[i, j])]
                elif cell.status == "ok":
                    grid[i, j] = cell.values[metric]
                    text = f"{cell.values[metric]:.2g}"
                else:
                    text = "div" if cell.status == "diverged" else cell.status[:4]
                ax.text(j, i, text, ha="center", va="center", fontsize=7)
        if metric is None:
            ax.imshow(grid, cmap=outcome_map, vmin=-0.5, vmax=3.5, aspect="auto")
        else:
            image = ax.imshow(grid, cmap="viridis", norm=norm, aspect="auto")
        ax.set_xticks(range(len(e.severities)), [f"{v:g}" for v in e.severities], fontsize=7)
        ax.set_yticks(range(len(ctrls)), ctrls, fontsize=7)
        unit = f" ({e.unit})" if e.unit else ""
        ax.set_title(f"{name}: {e.key}{unit}", fontsize=8)
    for ax in axes[n:]:
        ax.set_visible(False)
    if image is not None:
        fig.colorbar(image, ax=list(axes[:n]), label=label, shrink=0.8)
    what = "green ok, orange error beyond" if metric is None else label
    fig.suptitle(
        f"{report.scenario}: {what}"
        + (f" {report.max_error_m:g} m, red diverged" if metric is None else "")
        + "; severity grows to the right",
        fontsize=9,
    )
    return save_figure(fig, path, dpi=100)


__all__ = [
    "CONTROLLERS",
    "DURATION_S",
    "EFFECTS",
    "MAX_ERROR_M",
    "METRICS",
    "Breakdown",
    "Cell",
    "Effect",
    "EffectReport",
    "StressOptions",
    "StressOutcome",
    "StressReport",
    "batch_options",
    "breakdown_table",
    "collect",
    "markdown",
    "run_stress",
    "validate",
    "write_report",
]
