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

import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmr_mujoco.config import ScenarioError, from_table, load, parse_set
from wmr_mujoco.control import BUILTIN_CONTROLLERS
from wmr_mujoco.names import STRESS_DURATION_S as DURATION_S
from wmr_mujoco.names import STRESS_MAX_ERROR_M as MAX_ERROR_M
from wmr_mujoco.names import STRESS_REFINE_STEPS as REFINE_STEPS
from wmr_mujoco.outputs import write_json, write_text
from wmr_mujoco.sim.summary import showing, worst_of
from wmr_mujoco.sweep import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    BatchOptions,
    failure,
    run_batch,
    stress_figures,
)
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

WINDOW_S = 10.0
"""Length (s) of the windows of the metrics that judge a run."""
LAST10S = "position_error_rms_last10s_m"
BEFORE_LAST10S = "position_error_rms_before_last10s_m"
WINDOWS: dict[str, str] = {
    LAST10S: "last 10 s",
    BEFORE_LAST10S: "the 10 s before the last 10 s",
}
"""The windows a stress run judges its runs over: summary metric -> the window in words."""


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
        windows: the summary metrics (position error RMS over a window) that judge a run
            against ``max_error``, the worst counting: windows in which the effect acts.
        integer: the severities are whole numbers (refined between them geometrically).
    """

    name: str
    key: str
    severities: tuple[Any, ...]
    unit: str
    label: str
    sets: tuple[str, ...] = ()
    payload: bool = False
    windows: tuple[str, ...] = (LAST10S,)
    integer: bool = False

    def vary(self, duration: float, values: Sequence[Any] | None = None) -> str:
        """The batch's ``--vary`` item for runs of ``duration`` (s), over ``values`` (the
        severities by default)."""
        values = self.severities if values is None else values
        if not self.payload:
            return f"{self.key}={_values(values)}"
        tables = [
            f"{{mass = {m!r}, position = [{PAYLOAD_X!r}, 0.0], "
            f"release = {release_time(duration)!r}}}"
            if m > 0
            else f"{{mass = {m!r}}}"
            for m in values
        ]
        return f"payload={','.join(tables)}"

    def midpoint(self, a: Any, b: Any) -> Any:
        """The severity halfway between ``a`` and ``b``: geometric (rounded) for whole
        numbers above 0, else arithmetic."""
        if self.integer:
            if a > 0 and b > 0:
                return round(math.sqrt(a * b))
            return round((a + b) / 2)
        return (float(a) + float(b)) / 2

    def rank(self, severity: Any) -> float:
        """How severe ``severity`` is, growing with the severity (whichever way the key
        goes)."""
        first, last = self.severities[0], self.severities[-1]
        return float(severity) if last >= first else -float(severity)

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


def release_time(duration: float) -> float:
    """When the payload effect releases its payload in a run of ``duration`` s: 10 s before
    the end (50 s of the paper's 60 s), so that the window before the last 10 s measures
    the error while it is carried and the last 10 s after the release; at half the run in
    runs of 20 s or less."""
    return max(duration - WINDOW_S, duration / 2)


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
            "payload welded 0.3 m behind the axle, released 10 s before the end (50 s of 60 s)",
            payload=True,
            windows=(BEFORE_LAST10S, LAST10S),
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
            integer=True,
        ),
    )
}
"""The effects and their severities, mildest first."""

STRESS_METRICS = showing("stress")
"""The summary metrics of the cells and the heat maps: those declared to show in ``stress``
(:mod:`wmr_mujoco.sim.summary`), each the largest of its components (:func:`worst_of`)."""

METRICS: tuple[tuple[str, str, str], ...] = tuple((m.name, m.label, m.unit) for m in STRESS_METRICS)
"""(summary metric, label, unit) of :data:`STRESS_METRICS`."""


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
class StressOutcome:
    """What :func:`run_stress` did: the exit code, the folder, the files and the report."""

    exit_code: int
    out: Path
    files: tuple[Path, ...]
    report: dict[str, Any]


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
    if code != EXIT_INTERRUPTED:
        for effect, _ in plans:
            code = max(code, refine(options, effect, batch))
            if code == EXIT_INTERRUPTED:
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
    total = sum((len(e.severities) + REFINE_STEPS) * len(options.controllers) for e, _ in plans)
    if total > options.max_runs:
        limit = too_many(options.max_runs, "a stress run")
        raise ScenarioError(
            f"a stress run of up to {total:,} runs ({len(plans)} effects x "
            f"{len(options.controllers)} controllers x their severities and "
            f"{REFINE_STEPS} bisection runs), more than {limit}"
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
def _scalar(row: Mapping[str, Any], metric: str) -> float:
    """A metric of a stored run: the larger wheel's for a pair; NaN where missing."""
    cols = [row.get(metric), row.get(f"{metric}_right"), row.get(f"{metric}_left")]
    vals = [float(v) for v in cols if isinstance(v, (int, float)) and not isinstance(v, bool)]
    return max(vals) if vals else math.nan


def _rows(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    store = ResultStore.open(path)
    try:
        return store.rows()
    finally:
        store.close()


def _refine_dir(options: StressOptions, effect: Effect, ctrl: str, step: int) -> Path:
    return options.out / effect.name / "refine" / f"{ctrl}-{step}"


def _refined_rows(options: StressOptions, effect: Effect, ctrl: str) -> list[dict[str, Any]]:
    """The runs of ``ctrl``'s bisection so far, in step order (their batches set the
    controller rather than vary it: the rows are given its column)."""
    out = []
    for step in range(1, REFINE_STEPS + 1):
        rows = _rows(_refine_dir(options, effect, ctrl, step) / "results.sqlite")
        out += [{**r, "controller.type": ctrl} for r in rows]
    return out


def failure_of(row: Mapping[str, Any], effect: Effect, max_error: float) -> failure.Failure | None:
    """Why a run of ``effect`` breaks (:func:`~wmr_mujoco.sweep.failure.why_failed` over the
    effect's windows), or None."""
    return failure.why_failed(row, max_error=max_error, error_metrics=effect.windows)


def bracket(
    effect: Effect, rows: Sequence[Mapping[str, Any]], ctrl: str, max_error: float
) -> tuple[Any, Any] | None:
    """The last severity at which ``ctrl`` holds below the first at which it breaks, over
    ``rows`` (grid and refinement runs); None if it holds throughout or breaks at once."""
    seen = [
        (effect.rank(sev), sev, failure_of(r, effect, max_error) is not None)
        for r in rows
        if r.get("controller.type") == ctrl and (sev := effect.severity(r)) is not None
    ]
    broken = [rank for rank, _, b in seen if b]
    if not broken:
        return None
    first = min(broken)
    holds = [(rank, sev) for rank, sev, b in seen if not b and rank < first]
    if not holds:
        return None
    return max(holds)[1], next(sev for rank, sev, b in seen if b and rank == first)


def refine(
    options: StressOptions, effect: Effect, batch: Callable[[BatchOptions], Any] = run_batch
) -> int:
    """Bisect, for each controller, between the last grade that holds and the first that
    breaks, :data:`REFINE_STEPS` times: one run per controller and step, each a batch of its
    own in ``<effect>/refine/<controller>-<step>`` (``--resume`` finds them). The worst exit
    code of those batches."""
    code = EXIT_OK
    grid = _rows(options.out / effect.name / "results.sqlite")
    for ctrl in options.controllers:
        for step in range(1, REFINE_STEPS + 1):
            pair = bracket(effect, grid + _refined_rows(options, effect, ctrl), ctrl,
                           options.max_error)  # fmt: skip
            if pair is None:
                break
            mid = effect.midpoint(*pair)
            if mid in pair:  # whole numbers: as fine as they go
                break
            out = _refine_dir(options, effect, ctrl, step)
            base = batch_options(options, effect)
            opts = BatchOptions(
                scenario=base.scenario,
                vary=[effect.vary(options.duration, [mid])],
                sets=[*base.sets, f"controller.type={ctrl}"],
                workers=options.workers,
                scheduler=options.scheduler,
                out=out,
                resume=(out / "results.sqlite").is_file(),
                plots=False,
                progress=False,
                echo=False,
                max_runs=options.max_runs,
            )
            if options.echo:
                print(
                    f"wmr stress: {effect.name}: {ctrl} holds at {pair[0]:g}, breaks at "
                    f"{pair[1]:g}; running {mid:g}",
                    file=sys.stderr,
                )
            outcome = batch(opts)
            code = max(code, outcome.exit_code)
            if outcome.exit_code == EXIT_INTERRUPTED:
                return code
    return code


def _refined(
    options: StressOptions, effect: Effect, grid: Sequence[Mapping[str, Any]], ctrl: str
) -> dict[str, Any] | None:
    """Where the bisection located ``ctrl``'s break: the severities between which it lies,
    how it breaks there, the runs it took."""
    extra = _refined_rows(options, effect, ctrl)
    pair = bracket(effect, [*grid, *extra], ctrl, options.max_error)
    if pair is None:
        return None
    row = next(
        r
        for r in [*grid, *extra]
        if r.get("controller.type") == ctrl and effect.severity(r) == pair[1]
    )
    why = failure_of(row, effect, options.max_error)
    return {
        "holds": pair[0],
        "breaks": pair[1],
        "resolution": abs(float(pair[1]) - float(pair[0])),
        "kind": why.kind if why else None,
        "why": why.text if why else None,
        "runs": len(extra),
    }


def collect(options: StressOptions) -> dict[str, Any]:
    """The stress report from the effects' stores (what they hold so far)."""
    effects: dict[str, Any] = {}
    for name in options.effects:
        effect = EFFECTS[name]
        rows = _rows(options.out / name / "results.sqlite")
        cells: dict[str, list[dict[str, Any]]] = {}
        for ctrl in options.controllers:
            line = []
            for sev in effect.severities:
                match = [
                    r
                    for r in rows
                    if r.get("controller.type") == ctrl and effect.severity(r) == sev
                ]
                if not match:
                    line.append({"severity": sev, "status": "missing"})
                    continue
                r = match[0]
                cell: dict[str, Any] = {"severity": sev, "status": r["status"]}
                for metric in effect.windows:
                    cell[metric] = _scalar(r, metric)
                for spec in STRESS_METRICS:
                    cell[spec.name] = worst_of(r, spec)
                cell["divergence_reason"] = r.get("divergence_reason")
                cell["duration_s"] = r.get("duration_s")
                why = failure_of(r, effect, options.max_error)
                cell["broken"] = why.kind if why else None
                cell["why"] = why.text if why else None
                line.append(cell)
            cells[ctrl] = line
        effects[name] = {
            "key": effect.key,
            "label": effect.label,
            "unit": effect.unit,
            "severities": list(effect.severities),
            "sets": list(effect.sets),
            "windows": {w: WINDOWS[w] for w in effect.windows},
            "runs": cells,
            "breakdown": {c: _breakdown(cells[c]) for c in cells},
            "refined": {c: _refined(options, effect, rows, c) for c in cells},
        }
    for name, note in replaced(options).items():
        effects[name]["replaces"] = note
    return {
        "scenario": str(options.scenario),
        "duration_s": options.duration,
        "max_error_m": options.max_error,
        "refine_steps": REFINE_STEPS,
        "controllers": list(options.controllers),
        "effects": effects,
    }


def _breakdown(line: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The first severity at which the controller breaks, the kind and why."""
    for cell in line:
        if cell["status"] == "missing":
            return {"severity": None, "how": "missing", "why": None}
        if cell.get("broken") is not None:
            return {"severity": cell["severity"], "how": cell["broken"], "why": cell["why"]}
    return {"severity": None, "how": "holds", "why": None}


_SHORT = {"start-up wheel spin": "spin", "diverged": "div", "failed": "failed"}


def _cell_text(cell: Mapping[str, Any], windows: Sequence[str]) -> str:
    kind = cell.get("broken")
    if cell["status"] != "ok":
        if kind not in _SHORT:
            return str(cell["status"])
        at = cell.get("duration_s")
        return _SHORT[kind] + (f" {at:.3g} s" if isinstance(at, (int, float)) else "")
    text = " / ".join(f"{cell[w] * 1e3:.3g}" if math.isfinite(cell[w]) else "-" for w in windows)
    return text + (" (motor limit)" if kind == "motor limit" else "")


def breakdown_table(report: Mapping[str, Any]) -> str:
    """The breakdown table as Markdown: controllers by effects, the first severity at which
    each breaks."""
    effects = report["effects"]
    head = (
        "| controller | "
        + " | ".join(f"{n} ({e['unit']})" if e["unit"] else n for n, e in effects.items())
        + " |"
    )
    lines = [head, "|" + "---|" * (len(effects) + 1)]
    for ctrl in report["controllers"]:
        cells = []
        for e in effects.values():
            b = e["breakdown"][ctrl]
            fine = e.get("refined", {}).get(ctrl)
            if b["severity"] is None:
                cells.append(b["how"])
            elif fine is not None:
                cells.append(f"{fine['holds']:.4g} to {fine['breaks']:.4g} ({fine['kind']})")
            else:
                cells.append(f"{b['severity']:g} ({b['how']})")
        lines.append(f"| `{ctrl}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def why_list(report: Mapping[str, Any]) -> list[str]:
    """One line per controller and effect that breaks: where, and why (the run at the first
    severity found to break)."""
    out = []
    for name, e in report["effects"].items():
        for ctrl in report["controllers"]:
            b, fine = e["breakdown"][ctrl], e.get("refined", {}).get(ctrl)
            if b["severity"] is None:
                continue
            if fine is not None:
                where = (
                    f"holds at {fine['holds']:.4g}, breaks at {fine['breaks']:.4g} "
                    f"({fine['runs']} bisection runs)"
                )
                why = fine["why"]
            else:
                where, why = f"breaks at {b['severity']:g}, the mildest grade", b["why"]
            out.append(f"- {name}, `{ctrl}`: {where}: {why}")
    return out


def markdown(report: Mapping[str, Any]) -> str:
    """``STRESS.md``: what was run, the breakdown table, a table per effect."""
    out = [
        "# Where each controller breaks",
        "",
        f"Scenario `{report['scenario']}`, {report['duration_s']:g} s per run; a controller "
        f"breaks where its run diverges or its tracking error (RMS of the position error over "
        f"each window of the effect's, the worst counting) exceeds {report['max_error_m']:g} m. "
        "Severities grow to the right. Why a run breaks: `start-up wheel spin` (it diverged "
        "after a wheel spun in the first seconds, the paper's initial error met with a step "
        "of the reference speed: docs/physics.md#spin-up; `reference.soft_start` removes it, "
        "and there the outcome can change from one severity to the next without a trend), "
        "`diverged` (any other divergence, with the bound it crossed), `motor limit` (beyond "
        "the error bound with a motor at its current limit), `error bound`.",
        "",
        "## Where each controller breaks",
        "",
        "Between the last grade that holds and the first that breaks, "
        f"{report.get('refine_steps', 0)} bisection steps (one run each) locate the break; "
        "the table gives the severities between which it lies, and how it breaks there.",
        "",
        breakdown_table(report),
        "",
        *why_list(report),
        "",
    ]
    for name, e in report["effects"].items():
        sev = e["severities"]
        unit = f" ({e['unit']})" if e["unit"] else ""
        out += [
            f"## {name}: {e['label']}",
            "",
            f"`{e['key']}`{unit}"
            + (f"; also set: {', '.join(f'`{s}`' for s in e['sets'])}" if e["sets"] else ""),
            "",
            *([f"Note: {e['replaces']}.", ""] if e.get("replaces") else []),
            "Tracking error, RMS over "
            + " / ".join(f"{w} (`{m}`)" for m, w in e.get("windows", WINDOWS).items())
            + " (mm); `div T s`: diverged at T s; `spin T s`: diverged at T s after start-up "
            "wheel spin.",
            "",
            "| controller | " + " | ".join(f"{v:g}" for v in sev) + " |",
            "|" + "---|" * (len(sev) + 1),
        ]
        for ctrl, line in e["runs"].items():
            windows = list(e.get("windows", [LAST10S]))
            out.append(f"| `{ctrl}` | " + " | ".join(_cell_text(c, windows) for c in line) + " |")
        out.append("")
    out += ["Heat maps: " + ", ".join(f"`{f}`" for f in figure_names()), ""]
    return "\n".join(out)


def figure_names() -> list[str]:
    """The report's figure files."""
    return [f"stress_{m}.png" for m, _, _ in METRICS] + ["stress_outcome.png"]


def write_report(report: dict[str, Any], out: Path) -> list[Path]:
    """``STRESS.md``, ``stress.json`` and the heat maps into ``out``; the paths."""
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "STRESS.md", markdown(report))
    write_json(out / "stress.json", report)
    files = [out / "STRESS.md", out / "stress.json"]
    for metric, label, unit in METRICS:
        path = out / f"stress_{metric}.png"
        files.append(stress_figures.heatmaps(report, path, metric, f"{label} ({unit})"))
    files.append(stress_figures.heatmaps(report, out / "stress_outcome.png", None, "outcome"))
    return files


__all__ = [
    "CONTROLLERS",
    "DURATION_S",
    "EFFECTS",
    "MAX_ERROR_M",
    "METRICS",
    "Effect",
    "StressOptions",
    "StressOutcome",
    "batch_options",
    "bracket",
    "breakdown_table",
    "collect",
    "failure_of",
    "markdown",
    "refine",
    "run_stress",
    "validate",
    "why_list",
    "write_report",
]
