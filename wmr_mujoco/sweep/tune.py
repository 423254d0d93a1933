"""``wmr tune``: robust gain tuning with Optuna, every trial run on the batch engine.

A study searches the ``--param`` spaces (:mod:`~wmr_mujoco.sweep.space`); every trial runs
on every plant of the ``--over`` set as batch runs: a :class:`~wmr_mujoco.sweep.plan.RunPlan`
each, executed by the batch executors (this process, a local pool, Dask) through
:func:`~wmr_mujoco.sweep.executors.run_job` and recorded in ``results.sqlite`` by the
batch's :class:`~wmr_mujoco.sweep.store.ResultStore`, one row per plant and trial. A row is
what ``wmr run`` gives for its scenario with the row's keys and ``seed`` set (the job
adds the estimate's relative error, gain and lag at the disturbance frequency, measured on
the run's signals in the worker: :func:`~wmr_mujoco.sweep.study.measure_estimate`).

The optimiser is Optuna's: TPE (multivariate) for one objective, NSGA-II for several,
or random search; its study lives in ``study.db`` (Optuna's SQLite storage). The sampler is
seeded anew before each round of ``batch`` trials from ``--seed`` and the number of trials
so far, so the trials depend on ``--seed``, ``--batch`` and the results only: not on the
executor, the worker count, or on where a study was interrupted and resumed.

A trial's objective is the weighted sum of its terms, each at its worst over the set; a
trial that diverges (or fails) on any plant is infeasible (an Optuna constraint), its
value ``inf``. The scenario's own gains are the first trial when they lie in the spaces.

Nothing finished is lost: each run is committed as it ends; Ctrl-C leaves the trials of
the unfinished round ``RUNNING`` in ``study.db``, and ``--resume`` first completes them
(running only the plants whose rows are missing), then goes on. A trial whose parameters
repeat an earlier trial's reuses its rows (the runs are deterministic).
"""

from __future__ import annotations

import hashlib
import math
import sys
import time
from collections.abc import Callable, Collection, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from wmr_mujoco.config import ScenarioError
from wmr_mujoco.exit_codes import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from wmr_mujoco.interrupts import deferred_interrupts
from wmr_mujoco.outputs import default_out_dir, made_whole
from wmr_mujoco.sweep import choose_executor, tune_report, usable_cpus
from wmr_mujoco.sweep.executors import (
    Job,
    SchedulerLostError,
    connect,
    execute,
)
from wmr_mujoco.sweep.plan import RunPlan, canonical_json
from wmr_mujoco.sweep.store import ResultStore, RunResult, StoreError, inspect_store, read_only
from wmr_mujoco.sweep.study import (
    DEFAULT_STUDY,
    TUNE_JOB,
    Study,
    TrialResult,
    TuneOptions,
    best_of,
    evaluate,
    invalid_trial,
    make_study,
    read_study,
    study_names,
)

OPTUNA_MISSING = "wmr tune needs Optuna: pip install 'wmr-mujoco[tune]'"

__all__ = [
    "DEFAULT_STUDY",
    "TUNE_JOB",
    "TrialResult",
    "TuneOptions",
    "TuneOutcome",
    "make_study",
    "read_study",
    "run_tune",
    "study_names",
]


def _import_optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise ScenarioError(OPTUNA_MISSING) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _sampler(optuna: Any, study: Study, n_trials: int) -> Any:
    """The sampler for the next round, seeded from ``--seed`` and the trials so far."""
    digest = hashlib.sha256(canonical_json([study.options.seed, n_trials]).encode()).digest()
    seed = int.from_bytes(digest[:4], "big")
    if study.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if study.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=10)


def _distributions(optuna: Any, study: Study) -> dict[str, Any]:
    d = optuna.distributions
    out: dict[str, Any] = {}
    for s in study.spaces:
        if s.kind == "choice":
            out[s.key] = d.CategoricalDistribution(list(s.choices))
        elif s.kind == "int":
            out[s.key] = d.IntDistribution(int(s.low), int(s.high))
        else:
            out[s.key] = d.FloatDistribution(s.low, s.high, log=s.kind == "loguniform")
    return out


# --------------------------------------------------------------------------- running
@dataclass(frozen=True)
class TuneOutcome:
    """What :func:`run_tune` did.

    Attributes:
        exit_code: 0 done; 1 done without a feasible trial, or the scheduler was lost;
            130 interrupted.
        out: the study's folder.
        files: what it wrote there.
        trials: every finished trial, in trial order.
        best: the best feasible trial (by the first objective), if any.
        ran: runs this call recorded.
    """

    exit_code: int
    out: Path
    files: tuple[Path, ...]
    trials: tuple[TrialResult, ...]
    best: TrialResult | None
    ran: int


def run_tune(options: TuneOptions, *, job: Job = TUNE_JOB) -> TuneOutcome:
    """Check the study of ``options``, run it (or complete it with ``resume``), write its
    outputs (:mod:`~wmr_mujoco.sweep.tune_report`).

    Raises :class:`ScenarioError` for bad input before anything is created or run.
    """
    study = make_study(options)
    optuna = _import_optuna()
    workers = options.workers if options.workers is not None else usable_cpus()
    with ExitStack() as stack:
        client = stack.enter_context(connect(options.scheduler)) if options.scheduler else None
        out = _prepare_out(options, study)
        store, ostudy = _open(optuna, out, study, resume=options.resume)
        stack.enter_context(store)
        return _run(optuna, study, ostudy, store, out, workers, client, job, tune_report)


def _prepare_out(options: TuneOptions, study: Study) -> Path:
    if options.resume:
        if options.out is None:
            raise ScenarioError("--resume needs --out DIR (the folder of the study to continue)")
        for name in ("results.sqlite", "study.db"):
            if not (options.out / name).is_file():
                raise ScenarioError(f"--resume: {options.out} holds no {name}")
        return options.out
    if options.out is not None:
        out = options.out
        if (out / "study.db").exists() or (out / "results.sqlite").exists():
            raise ScenarioError(
                f"--out {out}: holds a study already (add --resume to continue it, "
                "or use a new folder)"
            )
        if out.exists() and any(out.iterdir()):
            raise ScenarioError(f"--out {out}: folder exists and is not empty")
        out.mkdir(parents=True, exist_ok=True)
        return out
    return default_out_dir(study.base.name, study.base.plant, root="tuning")


def _varied(study: Study) -> list[str]:
    keys = [s.key for s in study.spaces] + [k for s in study.over for k in s.keys]
    return list(dict.fromkeys(keys))


def _open(optuna: Any, out: Path, study: Study, *, resume: bool) -> tuple[ResultStore, Any]:
    definition = study.definition()
    storage = f"sqlite:///{(out / 'study.db').resolve()}"
    if not resume:
        # Both files whole or neither, whatever interrupts it: made with Ctrl-C and SIGTERM
        # held, the study under a dot-name renamed into place once complete, then the store
        # (which makes itself the same way). A cut-short start leaves nothing to refuse.
        made: ResultStore | None = None
        try:
            with deferred_interrupts():
                _create_study(optuna, out / "study.db", study, definition)
                made = ResultStore.create(out / "results.sqlite", definition, _varied(study))
        except BaseException:  # the Ctrl-C held meanwhile: both files are whole, and closed
            if made is not None:
                made.close()
            raise
        store = made
        return store, optuna.load_study(
            study_name="wmr-tune", storage=storage, sampler=_sampler(optuna, study, 0)
        )
    # Both databases are read without writing a byte before either is opened for writing
    # (SQLite would turn on its journal, Optuna write its schema into a file it does not
    # recognise): a refused --resume leaves the folder as it found it.
    held = inspect_store(out / "results.sqlite")["definition"]
    if held != definition:
        raise ScenarioError(f"--resume: {out} holds {_other(held, definition)}")
    inspect_study(out / "study.db", definition, tables=_optuna_tables(optuna))
    try:
        ostudy = optuna.load_study(study_name="wmr-tune", storage=storage)
    except Exception as exc:  # a schema this Optuna does not read
        raise StoreError(f"{out / 'study.db'}: {_EXPECTED} ({exc})") from None
    return ResultStore.open(out / "results.sqlite"), ostudy


#: The tables every Optuna database has.
CORE_TABLES = frozenset({"studies", "trials", "study_user_attributes", "trial_user_attributes"})


def _optuna_tables(optuna: Any) -> set[str]:
    """The tables of an Optuna database: with every one there, opening it writes nothing
    (Optuna makes the tables it misses, and stamps a database without a revision)."""
    try:
        return set(optuna.storages._rdb.models.BaseModel.metadata.tables) | {"alembic_version"}
    except AttributeError:  # another Optuna's layout: the tables every one has
        return set(CORE_TABLES)


def _other(held: dict[str, Any], definition: dict[str, Any]) -> str:
    """What a folder holds instead of the study of ``definition``, in words."""
    if held.get("kind") != "tune":
        return "a wmr batch, not a study (its results.sqlite has no study definition)"
    diff = sorted(k for k in {*held, *definition} if held.get(k) != definition.get(k))
    return (
        f"a different study (differs in: {', '.join(diff)}); repeat the original command "
        "with --resume, or use a new --out"
    )


_EXPECTED = "expected the study.db of a wmr tune study"
#: What each finished trial of a study holds besides Optuna's own (``_tell``).
TRIAL_ATTRS = ("run_ids", "failed_plants", "worst")


def inspect_study(
    path: Path,
    definition: dict[str, Any],
    *,
    tables: Collection[str] = CORE_TABLES,
) -> None:
    """Check that ``path`` is the Optuna database of the study of ``definition``, reading
    it without writing a byte; :class:`StoreError` naming the file and what it holds else:
    an empty file, another program's database, one that lacks some of ``tables``, another
    study's, a trial whose attributes were removed."""
    import json
    import sqlite3

    conn = read_only(path, _EXPECTED)
    try:
        found = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not {"studies", "trials"} <= found:
            held = ", ".join(sorted(found)[:5]) or "no tables"
            raise StoreError(f"{path}: not an Optuna database ({held}); {_EXPECTED}")
        if missing := sorted(set(tables) - found):
            raise StoreError(
                f"{path}: an Optuna database without its table {missing[0]} (edited?); {_EXPECTED}"
            )
        for table in ("version_info", "alembic_version"):
            if table in tables and conn.execute(f"SELECT count(*) FROM {table}").fetchone()[0] != 1:
                raise StoreError(
                    f"{path}: an Optuna database whose {table} is not one row (edited?); "
                    f"{_EXPECTED}"
                )
        row = conn.execute("SELECT study_id FROM studies WHERE study_name = 'wmr-tune'").fetchone()
        if row is None:
            names = [r[0] for r in conn.execute("SELECT study_name FROM studies LIMIT 3")]
            raise StoreError(
                f"{path}: holds no wmr tune study (studies: {names or 'none'}); {_EXPECTED}"
            )
        (sid,) = row
        attr = conn.execute(
            "SELECT value_json FROM study_user_attributes WHERE study_id = ? AND key = ?",
            (sid, "definition"),
        ).fetchone()
        try:
            study_of = json.loads(json.loads(attr[0])) if attr else None
        except (TypeError, ValueError):
            study_of = None
        if study_of != definition:
            raise StoreError(
                f"{path}: the study of another definition than its folder's results.sqlite "
                "(from another study folder?); use the folder's own study.db, or a new --out"
            )
        for number, trial_id in conn.execute(
            "SELECT number, trial_id FROM trials WHERE study_id = ? AND state = 'COMPLETE'",
            (sid,),
        ):
            keys = {
                r[0]
                for r in conn.execute(
                    "SELECT key FROM trial_user_attributes WHERE trial_id = ?", (trial_id,)
                )
            }
            if missing := [k for k in TRIAL_ATTRS if k not in keys]:
                raise StoreError(
                    f"{path}: trial {number} lacks its attributes {', '.join(missing)} "
                    "(edited?); it cannot be continued; use a new --out"
                )
    except sqlite3.Error as exc:
        raise StoreError(f"{path}: unreadable SQLite database ({exc}); {_EXPECTED}") from None
    finally:
        conn.close()


def _create_study(optuna: Any, path: Path, study: Study, definition: dict[str, Any]) -> None:
    """The Optuna study of ``study`` in a new ``path``: made whole under a dot-name, its
    connections closed, then renamed into place (nothing is left if it is cut short)."""
    with made_whole(path) as new:
        storage = optuna.storages.RDBStorage(f"sqlite:///{new.resolve()}")
        try:
            ostudy = optuna.create_study(
                storage=storage,
                study_name="wmr-tune",
                directions=["minimize"] * len(study.objectives),
                sampler=_sampler(optuna, study, 0),
            )
            ostudy.set_user_attr("definition", canonical_json(definition))
            if (first := study.scenario_params()) is not None:
                ostudy.enqueue_trial(first, user_attrs={"origin": "the scenario's own values"})
        finally:
            storage.engine.dispose()  # SQLite names its journal after the path: close, move


def _run(
    optuna: Any,
    study: Study,
    ostudy: Any,
    store: ResultStore,
    out: Path,
    workers: int,
    client: Any,
    job: Job,
    tune_report: Any,
) -> TuneOutcome:
    options = study.options
    echo: Callable[..., None] = print if options.echo else lambda *a, **k: None
    TrialState = optuna.trial.TrialState
    rows = {r["run_id"]: r for r in store.rows()}
    try:
        trials = {
            t.number: _from_frozen(study, t)
            for t in ostudy.trials
            if t.state == TrialState.COMPLETE
        }
        # Trials asked by an interrupted call and never told: one process at a time holds
        # the folder, so every RUNNING trial is one of them. (A Trial of a stored trial
        # takes its id, which FrozenTrial holds only privately.)
        stale = [
            optuna.trial.Trial(ostudy, ft._trial_id)
            for ft in ostudy.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        ]
    # What Optuna or _from_frozen raise on rows that are not what they wrote (Optuna
    # asserts on some: a finite value that is NULL).
    except (LookupError, TypeError, ValueError, AttributeError, AssertionError) as exc:
        why = f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:160]
        raise StoreError(
            f"{out / 'study.db'}: its trials do not read back ({why}); it cannot be "
            "continued; use a new --out"
        ) from None
    where = (
        f"on Dask at {options.scheduler}"
        if client is not None
        else f"on up to {workers} local workers"
    )
    echo(
        f"wmr tune: {len(study.spaces)} parameters, {len(study.plants)} plants per trial, "
        f"{options.trials} trials ({len(trials)} done in {out}), {where}",
        file=sys.stderr,
    )
    bar = _progress(options.trials, len(trials), options.progress)
    ran = 0
    interrupted = lost = False
    wall0 = time.perf_counter()
    try:
        while True:
            # A round: the trials left RUNNING by an interrupted call alone (so that the
            # sampler then sees what an uninterrupted study would), else `batch` new ones.
            round_: list[tuple[int, dict[str, Any], Any]] = []
            for t in stale:
                if set(t.params) == {s.key for s in study.spaces}:
                    round_.append((t.number, dict(t.params), t))
                else:  # cut short while Optuna sampled it: nothing of it ran
                    ostudy.tell(t, state=TrialState.FAIL)
            stale = []
            left = options.trials - len(trials)
            if not round_ and left > 0:
                ostudy.sampler = _sampler(optuna, study, len(ostudy.trials))
                dists = _distributions(optuna, study)
                for _ in range(min(options.batch, left)):
                    t = ostudy.ask(dists)
                    round_.append((t.number, dict(t.params), t))
            if not round_:
                break
            plans: dict[int, list[RunPlan]] = {}
            invalid: dict[int, TrialResult] = {}
            for n, sampled, _ in round_:
                try:
                    plans[n] = study.plan(n, sampled)
                except ScenarioError as exc:  # values valid alone that clash (dt, control_dt)
                    invalid[n] = invalid_trial(study, n, sampled, str(exc))
            todo, queued = [], set()
            for plist in plans.values():
                for p in plist:
                    if p.run_id not in rows and p.run_id not in queued:
                        todo.append(p)
                        queued.add(p.run_id)

            def record(plan: RunPlan, result: RunResult, attempts: int) -> None:
                nonlocal ran
                rows[plan.run_id] = store.record(plan, result, attempts)
                ran += 1  # counted as recorded: an interrupted round's runs count too

            _execute(todo, record, options, workers, client, job)
            if any(p.run_id not in rows for p in todo):  # a run reached by Ctrl-C on Dask
                raise KeyboardInterrupt
            for n, sampled, handle in round_:
                tr = invalid[n] if n in invalid else evaluate(study, n, sampled, rows)
                trials[n] = tr
                _tell(ostudy, handle, tr)
            if bar is not None:
                best = best_of(list(trials.values()))
                bar.set_postfix_str(
                    "best " + (f"{best.values[0]:.4g} (trial {best.number})" if best else "-"),
                    refresh=False,
                )
                bar.update(len(round_))
    except KeyboardInterrupt:
        interrupted = True
    except SchedulerLostError as exc:
        lost = True
        echo(f"wmr tune: {exc}", file=sys.stderr)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall0
    done = tuple(trials[n] for n in sorted(trials))
    best = best_of(done)
    complete = not (interrupted or lost)
    files = tune_report.write_outputs(
        study, done, best, store, out, report=options.report and complete, echo=echo
    )
    echo(
        f"wmr tune: {len(done)}/{options.trials} trials, {sum(t.feasible for t in done)} "
        f"feasible; ran {ran} runs in {wall:.1f} s; outputs in {out}/"
    )
    if best is not None:
        echo(
            f"wmr tune: best trial {best.number}: objective {best.values[0]:.4g}, "
            + ", ".join(
                f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                for k, v in best.params.items()
            )
        )
    if not complete:
        echo(
            f"wmr tune: {'interrupted' if interrupted else 'stopped'}; finished trials and "
            f"runs are kept. Continue with the same command plus --resume --out {out}",
            file=sys.stderr,
        )
    code = EXIT_INTERRUPTED if interrupted else EXIT_FAILED if lost or best is None else EXIT_OK
    return TuneOutcome(code, out, (store.path, out / "study.db", *files), done, best, ran)


def _tell(ostudy: Any, trial: Any, tr: TrialResult) -> None:
    """Report ``tr`` to Optuna: values, the divergence constraint, what the history needs
    (:data:`TRIAL_ATTRS`, and why it is infeasible)."""
    trial.set_constraint("plants_failed", float(len(tr.failed)))
    for key, value in _attrs(tr).items():
        trial.set_user_attr(key, value)
    ostudy.tell(trial, list(tr.values))


def _attrs(tr: TrialResult) -> dict[str, Any]:
    worst = {k: (v if math.isfinite(v) else None) for k, v in tr.worst.items()}
    spread = tr.spread if math.isfinite(tr.spread) else None
    return {
        "run_ids": list(tr.run_ids),
        "failed_plants": list(tr.failed),
        "worst": worst,
        "spread": spread,
        "infeasible": tr.infeasible,
    }


def _from_frozen(study: Study, ft: Any) -> TrialResult:
    """A finished trial as ``_tell`` stored it; ``ValueError`` (or ``TypeError``,
    ``KeyError``) for one that is not what it stored: its parameters outside the spaces,
    its attributes of other shapes, values of another count."""
    a = ft.user_attrs
    worst = {str(k): (math.nan if v is None else float(v)) for k, v in a["worst"].items()}
    spread = math.nan if a.get("spread") is None else float(a["spread"])
    params = dict(ft.params)
    if set(params) != {s.key for s in study.spaces} or not all(
        s.contains(params[s.key]) for s in study.spaces
    ):
        raise ValueError(f"trial {ft.number}: parameters {params} outside the study's spaces")
    values = tuple(float(v) for v in ft.values)
    run_ids = tuple(a["run_ids"])
    failed = tuple(int(i) for i in a["failed_plants"])
    if len(values) != len(study.objectives) or not all(isinstance(r, str) for r in run_ids):
        raise ValueError(f"trial {ft.number}: its values or run ids are not the study's")
    return TrialResult(
        ft.number,
        params,
        run_ids,
        worst,
        failed,
        values,
        spread,
        str(a.get("infeasible", "")),
    )


def _execute(
    todo: Sequence[RunPlan],
    record: Callable[[RunPlan, RunResult, int], None],
    options: TuneOptions,
    workers: int,
    client: Any,
    job: Job,
) -> int:
    """Run ``todo`` where the options say; the number of runs recorded."""
    count = [0]

    def counted(plan: RunPlan, result: RunResult, attempts: int) -> None:
        record(plan, result, attempts)
        count[0] += 1

    executor: Literal["inline", "pool", "dask"]
    if client is not None:
        executor = "dask"
    elif options.executor == "auto":
        executor = choose_executor(todo, workers)
    else:
        executor = options.executor
    execute(executor, todo, counted, workers=min(workers, len(todo)), client=client, job=job)
    return count[0]


def _progress(total: int, initial: int, enabled: bool | None) -> Any:
    """A tqdm bar of trials, or None."""
    if enabled is False or (enabled is None and not sys.stderr.isatty()):
        return None
    from tqdm import tqdm

    class Bar(tqdm):
        monitor_interval = 0  # no monitor thread: the pool forks this process

    return Bar(total=total, initial=initial, unit="trial", desc="tune")
