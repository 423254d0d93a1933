"""Batch sweeps (``wmr batch``): grids and Monte-Carlo samples of scenario keys, run on
this machine or a Dask cluster and recorded run by run in SQLite.

The library API is :func:`run_batch` with a :class:`BatchOptions`; ``wmr batch`` is a thin
front end to it. The parts, by job:

- :mod:`~wmr_mujoco.sweep.plan`: ``--vary`` specs, the validated run plan, run ids and seeds;
- :mod:`~wmr_mujoco.sweep.store`: ``results.sqlite``, one transaction per finished run;
- :mod:`~wmr_mujoco.sweep.executors`: the job that runs one plan, and where it runs (this
  process, a local process pool, Dask);
- :mod:`~wmr_mujoco.sweep.report`: ``results.csv``, ``summary.json`` and the figures.

Outputs in the batch's folder: ``results.sqlite`` (the source of truth), ``results.csv``,
``summary.json`` and ``plots/*.png`` exported from it, and ``logs/<run_id>/run.mcap`` with
``save_logs``. A failed run never stops the batch; a Ctrl-C or a killed process keeps
every finished run, and ``resume`` runs only what the database does not hold yet.

Exit codes (:attr:`BatchOutcome.exit_code`): 0 the batch completed (diverged runs are
results, not failures); 1 it completed but some runs ended in ``error``, or it was cut
short by a lost scheduler; 130 interrupted. Bad input raises
:class:`~wmr_mujoco.config.ScenarioError` before anything is created (the CLI prints it
as one line and exits 2): a plan of more than ``max_runs`` runs, a bad value, a
``--scheduler`` that is malformed or does not answer, a ``results.sqlite`` that is not a
store of this version (:class:`~wmr_mujoco.sweep.store.StoreError`). One batch at a time
writes a folder: the open store holds it, and a second ``run_batch`` (in this process or
another) into it raises :class:`~wmr_mujoco.outputs.OutputError` naming the holder.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from wmr_mujoco.config import Scenario, ScenarioError, load
from wmr_mujoco.exit_codes import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from wmr_mujoco.interrupts import usable_cpus
from wmr_mujoco.names import PlantName
from wmr_mujoco.outputs import default_out_dir, prepare_dir
from wmr_mujoco.plotter import Plotter
from wmr_mujoco.sweep.executors import (
    IDENTIFY_JOB,
    Job,
    SchedulerLostError,
    connect,
    execute,
    run_job,
)
from wmr_mujoco.sweep.plan import (
    MAX_RUNS,
    Plan,
    RunPlan,
    VarySpec,
    check_size,
    definition_of,
    parse_vary,
    plan_runs,
)
from wmr_mujoco.sweep.report import write_outputs
from wmr_mujoco.sweep.store import ResultStore, RunResult, StoreError

LocalExecutor = Literal["auto", "inline", "pool"]

#: How a local batch chooses between this process and a pool (``executor="auto"``): the
#: pool's own cost (forking the workers, handing runs over and back; the warm-up that
#: loads the compiled loop is paid either way) against what it can save, the runs' work
#: spread over the workers, estimated from a run's setup (MJCF, model, reference) and
#: its steps on the compiled loop.
POOL_START_S = 0.05
RUN_SETUP_S = 0.03
STEP_S = 6e-6


@dataclass(frozen=True, kw_only=True)
class BatchOptions:
    """What ``wmr batch`` is asked to do; every field but ``scenario`` and ``vary`` optional.

    Attributes:
        scenario: a bundled scenario name or a TOML file.
        vary: ``KEY=SPEC`` items (:mod:`~wmr_mujoco.sweep.plan`), at least one.
        sets: ``KEY=VALUE`` overrides applied to the scenario before anything is varied.
        samples: Monte-Carlo sample count (needed by, and only by, Monte-Carlo specs).
        seed: the batch seed (Monte-Carlo draws and every run's ``sim.seed``), >= 0.
        workers: local worker processes (default: the CPUs this process may use).
        scheduler: a Dask scheduler address (``tcp://HOST:PORT``) instead of local workers.
        out: the batch's folder (default: a new ``batches/<scenario>-<plant>-NNN``).
        resume: complete the batch in ``out`` (the same definition), running what it lacks.
        save_logs: write each run's MCAP log under ``out/logs/<run_id>/``.
        plant: override ``sim.plant``.
        executor: local only: ``inline`` (this process, one run after the other), ``pool``
            (worker processes) or ``auto`` (inline when a pool would cost more than it saves).
        plots: draw the figures of a complete batch (``plots/*.png``).
        progress: a progress bar on stderr (default: when stderr is a terminal).
        echo: print what is planned (stderr) and what was done (stdout), as ``wmr batch``.
        max_runs: the most runs the plan may have (``--max-runs``); a larger one is refused
            before anything is drawn or checked.
        identify: add to each run's row the plant's ``m``, ``I`` and ``d`` identified from
            its signals (``docs/identify.md#batch``), and draw them.
    """

    scenario: str | Path
    vary: Sequence[str]
    sets: Sequence[str] = ()
    samples: int | None = None
    seed: int = 0
    workers: int | None = None
    scheduler: str | None = None
    out: Path | None = None
    resume: bool = False
    save_logs: bool = False
    plant: PlantName | None = None
    executor: LocalExecutor = "auto"
    plots: bool = True
    progress: bool | None = None
    echo: bool = False
    max_runs: int = MAX_RUNS
    identify: bool = False

    def __post_init__(self) -> None:
        # Values, not views of a caller's lists: the options stay what they were.
        object.__setattr__(self, "vary", tuple(self.vary))
        object.__setattr__(self, "sets", tuple(self.sets))
        if self.out is not None:
            object.__setattr__(self, "out", Path(self.out))


@dataclass(frozen=True)
class BatchOutcome:
    """What :func:`run_batch` did.

    Attributes:
        exit_code: 0, 1 or 130 (module docstring).
        out: the batch's folder.
        files: what it wrote there: ``results.sqlite``, ``results.csv``,
            ``summary.json`` and the figures (not the per-run logs).
        summary: the content of ``summary.json``.
        ran: how many runs this call recorded.
    """

    exit_code: int
    out: Path
    files: tuple[Path, ...]
    summary: dict[str, Any]
    ran: int


def choose_executor(todo: Sequence[RunPlan], workers: int) -> Literal["inline", "pool"]:
    """``inline`` unless a pool of ``workers`` saves more than it costs (:data:`POOL_START_S`).

    The runs are looked at until the pool is worth it: a handful, however large the batch.
    """
    n = min(workers, len(todo))
    if n <= 1:
        return "inline"
    work_s = 0.0
    for p in todo:
        work_s += RUN_SETUP_S + p.steps * STEP_S
        if work_s * (1 - 1 / n) > POOL_START_S:
            return "pool"
    return "inline"


def run_batch(
    options: BatchOptions, *, job: Job = run_job, plotter: Plotter | None = None
) -> BatchOutcome:
    """Plan, validate and run the batch of ``options``; write its outputs.

    ``job`` runs one plan (:data:`~wmr_mujoco.sweep.executors.run_job`, which calls
    :mod:`wmr_mujoco.runner`; with ``identify``, ``IDENTIFY_JOB``); it is a parameter so
    that tests can inject faults.
    ``plotter``: a :class:`~wmr_mujoco.plotter.Plotter` the caller started earlier (and
    ends); without one the batch starts its own.
    Raises :class:`ScenarioError` for bad input before anything is created, and
    :class:`~wmr_mujoco.outputs.OutputError` for a folder that cannot be written or that
    another batch holds; a folder made for the batch is removed again then.
    """
    if options.identify and job is run_job:
        job = IDENTIFY_JOB
    sets = [*options.sets, *([f"sim.plant={options.plant}"] if options.plant else [])]
    base = load(str(options.scenario), sets)
    specs = [parse_vary(v, max_runs=options.max_runs) for v in options.vary]
    check_size(specs, options.samples, options.max_runs)
    plans = plan_runs(
        base, specs, samples=options.samples, seed=options.seed, max_runs=options.max_runs
    )
    workers = options.workers if options.workers is not None else usable_cpus()
    if workers < 1:
        raise ScenarioError(f"--workers {workers}: must be >= 1")
    definition = definition_of(base, specs, samples=options.samples, seed=options.seed)
    with ExitStack() as stack:
        # matplotlib loads in a helper process while the rest goes on. It is forked, so it
        # starts before any thread of ours exists (the Dask client has some).
        if not options.plots:
            plotter = None
        elif plotter is None:
            plotter = stack.enter_context(Plotter())
        client = stack.enter_context(connect(options.scheduler)) if options.scheduler else None
        out, created = _prepare_out(options, base)
        try:
            store = _open_store(out, definition, specs, resume=options.resume)
        except BaseException:
            if created and out.is_dir() and not any(out.iterdir()):
                out.rmdir()  # made for this batch, which never started: bad input leaves nothing
            raise
        stack.enter_context(store)
        return _execute(options, plans, specs, store, out, workers, client, plotter, job)


def _prepare_out(options: BatchOptions, base: Scenario) -> tuple[Path, bool]:
    """The batch's folder, and whether it was made here (for a new batch)."""
    if options.resume:
        if options.out is None:
            raise ScenarioError("--resume needs --out DIR (the folder of the batch to complete)")
        if not (options.out / "results.sqlite").is_file():
            raise ScenarioError(f"--resume: {options.out} holds no results.sqlite")
        return options.out, False
    if options.out is not None:
        out = options.out
        if (out / "results.sqlite").exists():
            raise ScenarioError(
                f"--out {out}: holds a batch already "
                "(add --resume to complete it, or use a new folder)"
            )
        if out.is_dir() and any(out.iterdir()):
            raise ScenarioError(f"--out {out}: folder exists and is not empty")
        created = not out.exists()
        return prepare_dir(out), created
    return default_out_dir(base.name, base.plant, root="batches"), True


def _open_store(
    out: Path, definition: dict[str, Any], specs: Sequence[VarySpec], *, resume: bool
) -> ResultStore:
    """The batch's store, holding ``out`` (the store's lock) until it is closed."""
    path = out / "results.sqlite"
    if not resume:
        return ResultStore.create(path, definition, [s.key for s in specs], hold=True)
    store = ResultStore.open(path, hold=True)
    held = store.definition
    if held != definition:
        store.close()
        diff = sorted(k for k in {*held, *definition} if held.get(k) != definition.get(k))
        raise ScenarioError(
            f"--resume: {out} holds a different batch (differs in: {', '.join(diff)}); "
            "repeat the original command with --resume, or use a new --out"
        )
    return store


def _progress(total: int, initial: int, enabled: bool | None) -> Any:
    """A tqdm bar, or None; tqdm is imported only when a bar is shown."""
    if enabled is False or (enabled is None and not sys.stderr.isatty()):
        return None
    from tqdm import tqdm

    class Bar(tqdm):
        # No monitor thread: the bar moves run by run, and the pool forks this process.
        monitor_interval = 0

    return Bar(total=total, initial=initial, unit="run", desc="batch")


def _execute(
    options: BatchOptions,
    plans: Plan,
    specs: Sequence[VarySpec],
    store: ResultStore,
    out: Path,
    workers: int,
    client: Any,
    plotter: Plotter | None,
    job: Job,
) -> BatchOutcome:
    done = store.recorded()
    try:
        todo = plans.without(done)
    except ScenarioError as exc:
        raise StoreError(f"--resume: {out / 'results.sqlite'}: {exc}; use a new --out") from None
    executor = (
        "dask"
        if client is not None
        else choose_executor(todo, workers)
        if options.executor == "auto"
        else options.executor
    )
    workers = min(workers, max(1, len(todo)))
    where = {
        "dask": f"on Dask at {options.scheduler}",
        "pool": f"on {workers} local workers",
        "inline": "in this process",
    }[executor]
    echo: Callable[..., None] = print if options.echo else lambda *a, **k: None
    echo(
        f"wmr batch: {len(plans)} runs, {len(done)} already in {out}/results.sqlite, "
        f"{len(todo)} to run {where}",
        file=sys.stderr,
    )
    logs_dir = (out / "logs").resolve() if options.save_logs else None
    tally: Counter[str] = Counter()
    bar = _progress(len(plans), len(done), options.progress)

    def record(plan: RunPlan, result: RunResult, attempts: int) -> None:
        row = store.record(plan, result, attempts)
        tally[row["status"]] += 1
        if bar is not None:
            bar.set_postfix(failed=tally["error"], diverged=tally["diverged"], refresh=False)
            bar.update(1)

    interrupted = lost = False
    wall0 = time.perf_counter()
    try:
        execute(executor, todo, record, workers=workers, client=client, job=job, logs_dir=logs_dir)
    except KeyboardInterrupt:
        interrupted = True
    except SchedulerLostError as exc:
        lost = True
        echo(f"wmr batch: {exc}", file=sys.stderr)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall0
    summary, files = write_outputs(
        store, specs, out, len(plans), plotter=plotter, plots=options.plots
    )
    c = summary["counts"]
    echo(
        f"wmr batch: {summary['runs_recorded']}/{len(plans)} runs recorded "
        f"({c['ok']} ok, {c['diverged']} diverged, {c['error']} error); "
        f"ran {tally.total()} in {wall:.1f} s; outputs in {out}/"
    )
    if interrupted or lost:
        echo(
            f"wmr batch: {'interrupted' if interrupted else 'stopped'}; finished runs are kept. "
            f"Complete it with the same command plus --resume --out {out}",
            file=sys.stderr,
        )
    code = EXIT_INTERRUPTED if interrupted else EXIT_FAILED if lost or c["error"] else EXIT_OK
    return BatchOutcome(code, out, (store.path, *files), summary, tally.total())


__all__ = [
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "MAX_RUNS",
    "BatchOptions",
    "BatchOutcome",
    "Plan",
    "RunPlan",
    "RunResult",
    "VarySpec",
    "choose_executor",
    "run_batch",
]
