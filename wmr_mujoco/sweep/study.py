"""A ``wmr tune`` study: its options, the checked definition, the trials' runs and results.

:class:`TuneOptions` is what a user asks for (``wmr tune`` or Python); :func:`make_study`
checks it against the scenario (:mod:`~wmr_mujoco.sweep.space`) into a :class:`Study`,
which plans each trial as one :class:`~wmr_mujoco.sweep.plan.RunPlan` per plant of the
set; :data:`TUNE_JOB` runs one (the batch's job, plus :func:`measure_estimate`), and
:func:`evaluate` turns a trial's stored rows into a :class:`TrialResult`. Bundled studies
(``wmr_mujoco/studies/*.toml``, a ``[study]`` table) are read by :func:`read_study`.
:mod:`~wmr_mujoco.sweep.tune` runs the study with Optuna.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from wmr_mujoco import runner
from wmr_mujoco.analysis.claims import WINDOW, Case, CaseRun, claim_estimate, disturbance_omega
from wmr_mujoco.config import Scenario, ScenarioError, load
from wmr_mujoco.names import PlantName
from wmr_mujoco.sweep.executors import Job, RunJob
from wmr_mujoco.sweep.failure import why_failed
from wmr_mujoco.sweep.plan import (
    MAX_RUNS,
    RunPlan,
    get_dotted,
    overlapping,
    run_id,
    run_seed,
    too_many,
)
from wmr_mujoco.sweep.space import (
    DEFAULT_OBJECTIVE,
    SINUSOID_TERMS,
    TERMS,
    Objective,
    ParamSpace,
    SetSpec,
    check_params,
    check_plants,
    parse_objective,
    parse_param,
    parse_set_spec,
    plant_label,
    plants_over,
    plants_union,
    term_of,
)

SamplerName = Literal["auto", "tpe", "nsga2", "random"]
SAMPLERS: tuple[SamplerName, ...] = ("auto", "tpe", "nsga2", "random")
LocalExecutor = Literal["auto", "inline", "pool"]

DEFAULT_STUDY = "robust-asmc"
"""The bundled study ``wmr tune`` runs without arguments."""


# --------------------------------------------------------------------------- options
@dataclass(frozen=True, kw_only=True)
class TuneOptions:
    """What ``wmr tune`` is asked to do.

    Attributes:
        scenario: a bundled scenario name or a TOML file.
        params: ``KEY=SPACE`` items, at least one.
        over: ``KEY=VALUES`` items of the robust set (none: the scenario alone).
        holdout: ``KEY=VALUES`` items of the held-out validation set.
        objectives: ``W*TERM + ...`` items; one is a single-objective study.
        sets: ``KEY=VALUE`` overrides of the scenario.
        trials: trials the study should hold when done (counting those of a resumed one).
        seed: seeds the sampler and each plant's ``sim.seed``.
        batch: trials asked at once and run together (the study depends on it).
        sampler: ``tpe``, ``nsga2``, ``random``; ``auto``: TPE for one objective, NSGA-II
            for several.
        workers, scheduler, executor: where the runs execute, as ``wmr batch``.
        out: the study's folder (default: a new ``tuning/<scenario>-<plant>-NNN``).
        resume: continue the study in ``out`` (the same definition).
        plant: override ``sim.plant``.
        report: validate the best gains and write ``REPORT.md`` when the study is done.
        progress: a progress bar on stderr (default: when stderr is a terminal).
        echo: print what is planned and done, as ``wmr tune``.
        study: the bundled study or study file these options came from (for the record).
        max_runs: the most runs the study may make (``--max-runs``, as ``wmr batch``): its
            trials times the plants of the set, and the validation runs of the report.
    """

    scenario: str | Path
    params: Sequence[str]
    over: Sequence[str] = ()
    holdout: Sequence[str] = ()
    objectives: Sequence[str] = (DEFAULT_OBJECTIVE,)
    sets: Sequence[str] = ()
    trials: int = 50
    seed: int = 0
    batch: int = 4
    sampler: SamplerName = "auto"
    workers: int | None = None
    scheduler: str | None = None
    executor: LocalExecutor = "auto"
    out: Path | None = None
    resume: bool = False
    plant: PlantName | None = None
    report: bool = True
    progress: bool | None = None
    echo: bool = False
    study: str | None = None
    max_runs: int = MAX_RUNS

    def __post_init__(self) -> None:
        for name in ("params", "over", "holdout", "objectives", "sets"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if self.out is not None:
            object.__setattr__(self, "out", Path(self.out))


@dataclass(frozen=True)
class Study:
    """A checked study definition: what trials run, on what, judged how.

    Attributes:
        base: the scenario (``--set`` and ``--plant`` applied).
        spaces: the parameter spaces.
        over, holdout: the items of the robust and the held-out set.
        plants: the robust set, one override table per plant.
        holdout_plants: the held-out set.
        objectives: one or more.
        options: the options it was made from.
    """

    base: Scenario
    spaces: tuple[ParamSpace, ...]
    over: tuple[SetSpec, ...]
    holdout: tuple[SetSpec, ...]
    plants: tuple[dict[str, Any], ...]
    holdout_plants: tuple[dict[str, Any], ...]
    objectives: tuple[Objective, ...]
    options: TuneOptions = field(repr=False)

    @property
    def sampler(self) -> Literal["tpe", "nsga2", "random"]:
        if self.options.sampler != "auto":
            return self.options.sampler
        return "tpe" if len(self.objectives) == 1 else "nsga2"

    def definition(self) -> dict[str, object]:
        """What makes two studies the same (``--resume`` compares it): the resolved
        scenario, spaces, sets, objectives, seed, batch and sampler; not the trial count,
        the executor or the workers."""
        return {
            "format": 1,
            "kind": "tune",
            "scenario": self.base.name,
            "scenario_toml": self.base.to_toml(),
            "params": [s.text for s in self.spaces],
            "over": [s.text for s in self.over],
            "holdout": [s.text for s in self.holdout],
            "objectives": [o.text for o in self.objectives],
            "seed": self.options.seed,
            "batch": self.options.batch,
            "sampler": self.sampler,
        }

    def params_overrides(self, params: Mapping[str, Any]) -> dict[str, object]:
        """Scenario overrides of a trial's parameters (``[v, v]`` for a pair key)."""
        return {s.key: s.value(params[s.key]) for s in self.spaces}

    def scenario_params(self) -> dict[str, object] | None:
        """The scenario's own values as trial parameters, or None when one lies outside
        its space (or is a pair of unequal entries)."""
        out = {}
        for s in self.spaces:
            v = get_dotted(self.base.table, s.key)
            if s.pair:
                if v[0] != v[1]:
                    return None
                v = v[0]
            if not s.contains(v):
                return None
            out[s.key] = int(v) if s.kind == "int" else v
        return out

    def plan(self, trial: int, params: Mapping[str, Any]) -> list[RunPlan]:
        """The runs of trial ``trial``: one per plant of the set, validated.

        A run is named by its overrides (plant and parameters); its ``sim.seed`` derives
        from ``--seed`` and the plant alone, so every trial sees the same noise on a plant
        (common random numbers) unless ``sim.seed`` is itself tuned or part of the set.
        """
        over = self.params_overrides(params)
        plans = []
        for i, plant in enumerate(self.plants):
            overrides = {**plant, **over}
            seed = overrides.get("sim.seed", run_seed(self.options.seed, plant))
            try:
                scn = self.base.with_overrides({**overrides, "sim.seed": seed})
            except ScenarioError as exc:  # a combination invalid although each end is valid
                raise ScenarioError(f"trial {trial}, plant {plant}: {exc}") from None
            plans.append(
                RunPlan(trial * len(self.plants) + i, run_id(overrides), overrides, int(seed), scn)
            )
        return plans


def make_study(options: TuneOptions) -> Study:
    """Parse and check everything; :class:`ScenarioError` (one line) for bad input.

    Bounded like a batch: the size of the study (trials times plants, and the validation
    runs of the report) is checked against ``max_runs`` before a plant is made, so a set of
    a million plants is refused at once rather than validated for minutes.
    """
    if options.trials < 1:
        raise ScenarioError(f"--trials {options.trials}: must be >= 1")
    if options.batch < 1:
        raise ScenarioError(f"--batch {options.batch}: must be >= 1")
    if options.seed < 0:
        raise ScenarioError(f"--seed {options.seed}: must be >= 0")
    if options.workers is not None and options.workers < 1:
        raise ScenarioError(f"--workers {options.workers}: must be >= 1")
    if options.max_runs < 1:
        raise ScenarioError(f"--max-runs {options.max_runs}: must be >= 1")
    if options.sampler not in SAMPLERS:
        raise ScenarioError(f"--sampler {options.sampler!r}: expected one of {', '.join(SAMPLERS)}")
    sets = [*options.sets, *([f"sim.plant={options.plant}"] if options.plant else [])]
    base = load(str(options.scenario), sets)
    spaces = check_params(base, [parse_param(p) for p in options.params])
    over = tuple(parse_set_spec(o, flag="--over") for o in options.over)
    holdout = tuple(parse_set_spec(h, flag="--holdout") for h in options.holdout)
    for flag, specs in (("--over", over), ("--holdout", holdout)):
        for spec in specs:
            for key in spec.keys:
                for sp in spaces:
                    if overlapping(key, sp.key):
                        tuned = "is also tuned" if key == sp.key else f"overlaps {sp.key}, tuned"
                        raise ScenarioError(f"{flag} {spec.text}: {key} {tuned}")
    check_size(options, over, holdout)
    objectives = tuple(parse_objective(o) for o in options.objectives)
    if not objectives:
        raise ScenarioError("wmr tune needs an --objective")
    plants = plants_over(over)
    unmeasured = _Unmeasured(objectives, options)
    check_plants(base, plants, over, "--over", each=unmeasured.check)
    held = plants_union(holdout)
    check_plants(base, held, holdout, "--holdout")
    check_unseen(base, plants, over, holdout)
    return Study(
        base, tuple(spaces), over, holdout, tuple(plants), tuple(held), objectives, options
    )


HOLDOUT_DISTANCE = 0.01
"""How far a held-out plant must lie from every tuning plant: some number of its scenario
differs from the tuning plant's by more than 1 % (relative), or some other value differs.
Nearer, the plant is one the optimiser saw, and is refused."""


def _leaves(value: Any, prefix: str = "") -> dict[str, Any]:
    """A scenario table as ``{dotted key: value}``, list items by index."""
    if isinstance(value, Mapping):
        items: Any = value.items()
    elif isinstance(value, list):
        items = enumerate(value)
    else:
        return {prefix: value}
    out: dict[str, Any] = {}
    for k, v in items:
        out.update(_leaves(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def plant_distance(a: Mapping[str, Any], b: Mapping[str, Any]) -> float:
    """How far apart two resolved scenario tables are: the largest relative difference
    ``|x - y| / max(|x|, |y|)`` of their numbers, ``inf`` if any other value (or key)
    differs, 0 for equal tables."""
    la, lb = _leaves(a), _leaves(b)
    if la.keys() != lb.keys():
        return math.inf
    worst = 0.0
    for key, x in la.items():
        y = lb[key]
        if x == y:
            continue
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (x, y))
        if not numbers:
            return math.inf
        worst = max(worst, abs(x - y) / max(abs(x), abs(y)))
    return worst


def check_unseen(
    base: Scenario,
    plants: Sequence[Mapping[str, Any]],
    over: Sequence[SetSpec],
    holdout: Sequence[SetSpec],
) -> None:
    """Refuse a held-out plant that is a tuning plant, or within :data:`HOLDOUT_DISTANCE`
    of one (its resolved scenario, the seed aside): :class:`ScenarioError` naming both."""
    if not holdout:
        return
    tuned = [(p, base.with_overrides(dict(p)).table) for p in plants]
    where = " ".join(f"--over {s.text}" for s in over) or "the scenario itself"
    for spec in holdout:
        for vals in spec.values:
            h = dict(zip(spec.keys, vals, strict=True))
            table = base.with_overrides(h).table
            for p, other in tuned:
                dist = plant_distance(table, other)
                if dist <= HOLDOUT_DISTANCE:
                    how = (
                        "is" if dist == 0 else f"lies within {HOLDOUT_DISTANCE:.0%} ({dist:.2%}) of"
                    )
                    raise ScenarioError(
                        f"--holdout {spec.text}: plant {plant_label(h)} {how} the tuning "
                        f"plant {plant_label(p)} ({where}): a held-out plant must be one the "
                        f"optimiser never saw, more than {HOLDOUT_DISTANCE:.0%} from each"
                    )


def check_size(options: TuneOptions, over: Sequence[SetSpec], holdout: Sequence[SetSpec]) -> int:
    """The runs the study makes (its trials on every plant of the set, and with the report
    the validation of two sets of gains on every plant and held-out plant), or
    :class:`ScenarioError` beyond ``options.max_runs``."""
    plants = math.prod(len(s.values) for s in over)
    held = sum(len(s.values) for s in holdout)
    validation = 2 * (plants + held) if options.report else 0
    total = options.trials * plants + validation
    if total <= options.max_runs:
        return total
    factors = f"{options.trials:,} trials x {plants:,} plants" + (
        f" + {validation:,} validation runs" if validation else ""
    )
    limit = too_many(options.max_runs, "a study")
    raise ScenarioError(f"a study of {total:,} runs ({factors}), more than {limit}")


class _Unmeasured:
    """The check that every term of the objectives can be measured on a plant: the
    estimate's relative error needs a disturbance, its gain and lag a sinusoid one.
    Otherwise every trial would be infeasible although every run ran."""

    def __init__(self, objectives: Sequence[Objective], options: TuneOptions) -> None:
        self.objectives = objectives
        self.default = tuple(options.objectives) == (DEFAULT_OBJECTIVE,)

    def check(self, plant: Mapping[str, Any], scn: Scenario) -> None:
        disturbed = bool(scn.disturbance_terms) and scn.disturbance_scale > 0
        sinusoid = disturbed and any(t["kind"] == "sinusoid" for t in scn.disturbance_terms)
        where = f"plant {dict(plant)}" if plant else "the scenario"
        for o in self.objectives:
            for _, name in o.terms:
                if name in SINUSOID_TERMS and not sinusoid:
                    why = (
                        f"{name} is measured at the disturbance frequency, and {where} has no "
                        "sinusoid disturbance term"
                    )
                elif name == "tau_d_hat_relative_error" and not disturbed:
                    why = f"{name} is relative to the tau_d RMS, and {where} has no disturbance"
                else:
                    continue
                what = f"--objective {o.text}"
                if self.default:
                    what = f"the default objective ({o.text})"
                hint = "; give an --objective without it" if self.default else ""
                raise ScenarioError(f"{what}: {why}{hint}")


# --------------------------------------------------------------------------- bundled studies
def study_names() -> list[str]:
    """Names of the studies shipped inside the package (``wmr_mujoco/studies/*.toml``)."""
    files = resources.files("wmr_mujoco") / "studies"
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def read_study(source: str) -> dict[str, Any] | None:
    """The ``[study]`` table of a bundled study or a TOML file that has one; ``None`` when
    ``source`` is a scenario instead."""
    if source in study_names():
        text = (resources.files("wmr_mujoco") / "studies" / f"{source}.toml").read_text("utf-8")
    else:
        path = Path(source)
        if path.suffix != ".toml" or not path.is_file():
            return None
        try:
            text = path.read_text("utf-8-sig")  # a byte-order mark is not part of the TOML
        except (OSError, UnicodeDecodeError):
            return None  # the scenario loader says why
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return None  # the scenario loader says where
    study = table.get("study")
    if study is None:
        return None
    if not isinstance(study, dict):
        raise ScenarioError(f"{source}: [study] must be a table")
    if others := [k for k in table if k != "study"]:
        raise ScenarioError(
            f"{source}: [{others[0]}]: a study file holds only its [study] table; put scenario "
            "keys in the scenario file it names (study.scenario) or in study.sets"
        )
    known = {
        "scenario",
        "params",
        "over",
        "holdout",
        "objectives",
        "sets",
        "trials",
        "seed",
        "batch",
        "sampler",
        "description",
    }
    for key, value in study.items():
        if key not in known:
            raise ScenarioError(f"{source}: study.{key}: unknown key; known: {sorted(known)}")
        if key in ("params", "over", "holdout", "objectives", "sets") and not (
            isinstance(value, list) and all(isinstance(v, str) for v in value)
        ):
            raise ScenarioError(f"{source}: study.{key}: expected a list of strings")
    for key in ("trials", "seed", "batch"):
        if key in study and (isinstance(study[key], bool) or not isinstance(study[key], int)):
            raise ScenarioError(f"{source}: study.{key}: expected a whole number")
    for key in ("scenario", "sampler", "description"):
        if key in study and not isinstance(study[key], str):
            raise ScenarioError(f"{source}: study.{key}: expected a string")
    if "sampler" in study and study["sampler"] not in SAMPLERS:
        hint = difflib.get_close_matches(study["sampler"], SAMPLERS, n=1)
        raise ScenarioError(
            f"{source}: study.sampler: {study['sampler']!r} is not a sampler; expected one of "
            f"{', '.join(SAMPLERS)}" + (f" (did you mean {hint[0]!r}?)" if hint else "")
        )
    if "scenario" not in study:
        raise ScenarioError(f"{source}: study.scenario: missing")
    return study


# --------------------------------------------------------------------------- the job
def measure_estimate(plan: RunPlan, outcome: runner.RunOutcome) -> dict[str, object]:
    """The disturbance estimate over the last 10 s of a run that did not diverge, per
    wheel ``[right, left]``: its error RMS relative to the ``tau_d`` RMS and, with a
    sinusoid disturbance term, its gain error ``|gain - 1|`` and lag (rad) at the
    disturbance frequency, as claim 2 of ``wmr reproduce`` measures them
    (:func:`~wmr_mujoco.analysis.claims.claim_estimate`)."""
    result = outcome.result
    sig = result.signals
    scn = plan.scenario
    if sig is None or result.diverged or result.interrupted or len(result) < 2:
        return {}
    duration = float(len(result)) * scn.sim.control_dt
    t = sig["t"]
    last = t >= duration - WINDOW - 1e-9
    tau_d = sig["tau_d"][last]
    err = tau_d - sig["tau_d_hat"][last]
    norm = np.sqrt(np.mean(np.square(tau_d), axis=0))
    rel = np.sqrt(np.mean(np.square(err), axis=0)) / np.where(norm > 0, norm, np.nan)
    out: dict[str, Any] = {"tau_d_hat_relative_error": rel.tolist()}
    if any(term["kind"] == "sinusoid" for term in scn.disturbance_terms):
        run = CaseRun(
            Case(plan.run_id, scn.name),
            scn.plant,
            Path(),
            {},
            dict(sig),
            [],
            disturbance_omega(scn.disturbance_terms),
            scn.robot.d,
        )
        est = claim_estimate(run, duration)
        out["tau_d_hat_gain_error"] = [abs(g - 1.0) for g in est["gain"]]
        out["tau_d_hat_lag_rad"] = [abs(p) for p in est["lag_rad"]]
    return out


#: The job of a trial's run: the batch's job, plus :func:`measure_estimate`.
TUNE_JOB: Job = RunJob(measure=measure_estimate)


# --------------------------------------------------------------------------- trials
@dataclass(frozen=True)
class TrialResult:
    """One evaluated trial.

    Attributes:
        number: Optuna's trial number.
        params: the sampled parameters.
        run_ids: its runs, one per plant of the set.
        worst: each term of :data:`~wmr_mujoco.sweep.space.TERMS` at its worst over the set.
        failed: the plants (by index) that diverged or failed.
        values: the objectives (``inf`` when infeasible).
        spread: the estimate's relative error on the worst plant over that on the best
            (1: the same on every plant), a measure of robustness over the set.
        infeasible: why the trial is infeasible, in words (empty when it is feasible).
    """

    number: int
    params: dict[str, Any]
    run_ids: tuple[str, ...]
    worst: dict[str, float]
    failed: tuple[int, ...]
    values: tuple[float, ...]
    spread: float = math.nan
    infeasible: str = ""

    @property
    def feasible(self) -> bool:
        return not self.failed


def evaluate(
    study: Study, number: int, params: Mapping[str, Any], rows: Mapping[str, Mapping[str, Any]]
) -> TrialResult:
    """A trial's result from the stored rows of its runs (each must be there)."""
    plans = study.plan(number, params)
    mine = [rows[p.run_id] for p in plans]
    failed = tuple(i for i, r in enumerate(mine) if r["status"] != "ok")
    worst = {name: max((term_of(r, name) for r in mine), default=math.nan) for name in TERMS}
    why = ""
    if failed:
        values = tuple(math.inf for _ in study.objectives)
        first = mine[failed[0]]
        what = why_failed(first)
        how = what.text if what else first["status"]
        why = (
            f"{first['status']} on {len(failed)} of {len(mine)} plants; plant "
            f"{failed[0]} ({plant_label(study.plants[failed[0]])}): {how}"
        )
    else:
        values = tuple(o.value(worst) for o in study.objectives)
        if not all(math.isfinite(v) for v in values):
            used = [name for o in study.objectives for _, name in o.terms]
            missing = [n for n in dict.fromkeys(used) if not math.isfinite(worst[n])]
            why = (
                f"the runs did not measure {', '.join(missing)}"
                if missing
                else "the objective overflowed (a weight times a term beyond a float's range)"
            )
            failed = tuple(range(len(mine)))
            values = tuple(math.inf for _ in study.objectives)
    rel = [v for r in mine if math.isfinite(v := term_of(r, "tau_d_hat_relative_error"))]
    spread = max(rel) / min(rel) if rel and min(rel) > 0 else math.nan
    return TrialResult(
        number, dict(params), tuple(p.run_id for p in plans), worst, failed, values, spread, why
    )


def invalid_trial(
    study: Study, number: int, params: Mapping[str, Any], why: str = ""
) -> TrialResult:
    """A trial whose parameters make no valid scenario on some plant: infeasible, no runs;
    ``why`` is the validation's message."""
    n = len(study.plants)
    return TrialResult(
        number,
        dict(params),
        (),
        dict.fromkeys(TERMS, math.nan),
        tuple(range(n)),
        tuple(math.inf for _ in study.objectives),
        infeasible=f"not a valid scenario: {why}" if why else "not a valid scenario",
    )


def best_of(trials: Sequence[TrialResult]) -> TrialResult | None:
    """The feasible trial of the lowest first objective (the earliest among equals)."""
    ok = [t for t in trials if t.feasible]
    return min(ok, key=lambda t: (t.values[0], t.number)) if ok else None
