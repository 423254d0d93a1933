"""Where the runs of a batch execute: in this process, on a local process pool, or on Dask.

Every executor takes the plans to run, a ``record`` callback (called in this process, in
this thread, once per finished run) and the ``job`` that runs them (:data:`run_job` by
default; the tests pass jobs that fail on purpose). Each hands out populations of runs
(:func:`population_size`), which the job steps together
(:meth:`RunJob.population`, :func:`wmr_mujoco.runner.run_population`). None of them stops
for a failing run: an exception inside a run is an ``error`` result (the job catches it),
and a worker that dies costs a retry, one run at a time.

- :func:`execute_inline`: in this process. For small batches, where starting workers would
  cost more than they save; Ctrl-C stops it between populations.
- :func:`execute_pool`: a local process pool. On Linux its workers are forked from this
  process after :func:`warm_up` has imported and loaded everything a run needs (the
  compiled step loop included), so they start at once, warm; elsewhere they are spawned.
- :func:`execute_dask`: a Dask cluster (``--scheduler``); the same job, pickled to the
  workers.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import shutil
import signal
import socket
import struct
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from wmr_mujoco import runner
from wmr_mujoco.analysis.identify import batch_entries, quadrature_of
from wmr_mujoco.config import Scenario, ScenarioError
from wmr_mujoco.interrupts import child_signals, forking, mp_context
from wmr_mujoco.sweep.plan import RunPlan
from wmr_mujoco.sweep.store import JobStatus, RunResult, error_result

#: A job: runs one plan (writing its log under ``logs_dir/<run_id>/`` when given) and
#: returns its result; it never raises for a failing run. It must be picklable by
#: reference (a module-level function, or an instance of a module-level class) for the
#: pool and Dask.
Job = Callable[[RunPlan, Path | None], RunResult]
#: Called in the main process for every finished run: ``record(plan, result, attempts)``.
Record = Callable[[RunPlan, RunResult, int], None]
#: Extra summary entries measured on a finished run, in the worker (so the run's signals
#: need not travel): ``measure(plan, outcome) -> {key: value}``; a module-level function.
Measure = Callable[[RunPlan, runner.RunOutcome], Mapping[str, Any]]

#: A run whose worker dies this many times while it runs alone is recorded as an error.
MAX_SOLO_DEATHS = 2
WORKER_DIED = "worker died"
#: How long ``--scheduler`` waits for the scheduler to answer (s).
CONNECT_TIMEOUT_S = 10.0
#: Runs on a Dask cluster at a time, at least (twice its threads if that is more).
DASK_WINDOW = 256


class SchedulerLostError(RuntimeError):
    """The Dask scheduler went away: the unfinished runs stay unrecorded (``--resume``)."""


# --------------------------------------------------------------------------- the job
def _result(outcome: runner.RunOutcome | Exception, extra: Mapping[str, Any]) -> RunResult:
    if isinstance(outcome, Exception):
        return error_result(outcome)
    result = outcome.result
    status: JobStatus = (
        "interrupted" if result.interrupted else "diverged" if result.diverged else "ok"
    )
    return RunResult(status, summary={**outcome.summary.as_json(), **extra})


@dataclass(frozen=True)
class RunJob:
    """The job of a batch: runs plans with :mod:`wmr_mujoco.runner`, never raising for a
    failing run.

    ``status`` is ``ok``, ``diverged``, ``error`` (the exception's type and text in
    ``error``) or ``interrupted`` (Ctrl-C reached the run: not a result). With
    ``logs_dir`` a run's ``run.mcap`` and ``summary.json`` go to ``logs_dir/<run_id>/``.
    ``measure`` adds its entries to the summary (``RunJob(measure=f)``), measured on the
    run's signals in the worker.

    Called with one plan it runs one; :meth:`population` runs several as one population
    (:func:`~wmr_mujoco.runner.run_population`): a task of the pool or of Dask.
    """

    measure: Measure | None = None
    threads: int = 1

    def __call__(self, plan: RunPlan, logs_dir: Path | None = None) -> RunResult:
        return self.population([plan], logs_dir)[0]

    def population(self, plans: Sequence[RunPlan], logs_dir: Path | None = None) -> list[RunResult]:
        """Run ``plans`` as one population; their results in order."""
        dirs: list[Path | None] = []
        for plan in plans:
            out = None
            if logs_dir is not None:
                out = logs_dir / plan.run_id
                if out.exists():  # left by an attempt that did not finish: not a result
                    shutil.rmtree(out)
            dirs.append(out)
        try:
            # The logs are written in this process: a batch runs a worker on every core, so a
            # writer process per run would only add its start and take a core from another.
            outcomes = runner.run_population(
                [plan.scenario for plan in plans], dirs, log=logs_dir is not None,
                keep_signals=self.measure is not None, threads=self.threads,
            )  # fmt: skip
        except Exception as exc:  # not a run's own failure (those are in outcomes)
            return [error_result(exc) for _ in plans]
        results = []
        for plan, outcome in zip(plans, outcomes, strict=True):
            extra: Mapping[str, Any] = {}
            if self.measure is not None and not isinstance(outcome, Exception):
                try:
                    extra = self.measure(plan, outcome)
                except Exception as exc:
                    outcome = exc
            results.append(_result(outcome, extra))
        return results


run_job = RunJob()
"""The job of ``wmr batch`` (:class:`RunJob`)."""


def measure_identify(plan: RunPlan, outcome: runner.RunOutcome) -> Mapping[str, Any]:
    """``wmr batch --identify``: the plant's ``m``, ``I`` and ``d`` identified from the
    finished run's signals (:func:`wmr_mujoco.analysis.identify.batch_entries`)."""
    scn = plan.scenario
    quadrature = quadrature_of(outcome.result.plant, scn.sim.substeps())
    return batch_entries(outcome.result.signals, scn.robot, scn.sim.control_dt,
                         quadrature=quadrature)  # fmt: skip


IDENTIFY_JOB = RunJob(measure=measure_identify)
"""The job of ``wmr batch --identify``: :data:`run_job` plus :func:`measure_identify`."""


class _PerPlan:
    """Any other job for several plans: one call per plan (picklable by reference)."""

    def __init__(self, job: Job) -> None:
        self.job = job

    def __call__(self, plans: Sequence[RunPlan], logs_dir: Path | None = None) -> list[RunResult]:
        out = []
        for plan in plans:
            try:
                out.append(self.job(plan, logs_dir))
            except Exception as exc:  # not raised by the run (run_job catches that)
                out.append(error_result(exc))
        return out


Task = Callable[[Sequence[RunPlan], Path | None], list[RunResult]]
"""A job for a population of plans: what the pool and Dask run as one task."""


def population_of(job: Job) -> Task:
    """``job`` for several plans at once: :meth:`RunJob.population`, or one call per plan of
    any other job (a test's faulty job)."""
    return job.population if isinstance(job, RunJob) else _PerPlan(job)


#: The most runs of one task (a population) on the pool or on Dask. Larger tasks cost less
#: to hand out; smaller ones lose less to a worker that dies or to a Ctrl-C (a task's runs
#: are recorded when it ends) and report progress more often.
MAX_POPULATION = 16


def population_size(n: int, workers: int) -> int:
    """How many of ``n`` runs a task holds on ``workers``: enough tasks for four a worker,
    at most :data:`MAX_POPULATION` runs each."""
    return max(1, min(MAX_POPULATION, -(-n // (4 * max(workers, 1)))))


def warm_up(scn: Scenario) -> None:
    """Import and load what a run of ``scn`` needs (MuJoCo, the MJCF builder, the compiled
    step loop...) by running it for one control step and discarding the result.

    Workers forked afterwards inherit all of it. A scenario that fails here fails again
    in its run, where it is recorded; Ctrl-C is raised as :class:`KeyboardInterrupt`.
    """
    one_step = scn.with_overrides({"sim.duration": scn.sim.control_dt})
    try:
        try:  # compiled: a run of one step alone would not load the compiled loop
            outcome = runner.run(one_step, log=False, progress=False, compiled=True)
        except ValueError:  # a plugin, or numba missing: the runs step interpreted
            outcome = runner.run(one_step, log=False, progress=False)
    except Exception:  # the run itself records it
        return
    if outcome.result.interrupted:
        raise KeyboardInterrupt


# --------------------------------------------------------------------------- in this process
def execute_inline(
    todo: Sequence[RunPlan], record: Record, *, job: Job = run_job, logs_dir: Path | None = None
) -> None:
    """Run ``todo`` in this process, a population at a time, recording each run as its
    population finishes.

    A job that raises is an ``error`` row, as on the pool. Ctrl-C (or SIGTERM through the
    CLI) stops the batch: the runs it reached are not recorded, every earlier one is.
    """
    task = population_of(job)
    size = population_size(len(todo), 1)
    for start in range(0, len(todo), size):
        plans = list(todo[start : start + size])
        results = task(plans, logs_dir)
        interrupted = False
        for plan, result in zip(plans, results, strict=True):
            if result.status == "interrupted":
                interrupted = True
            else:
                record(plan, result, 1)
        if interrupted:
            raise KeyboardInterrupt


# --------------------------------------------------------------------------- local pool
def _worker_init(main_pid: int) -> None:
    """A pool worker: :func:`child_signals`, and exit when the main process is gone
    (killed), since the worker's result would have no home."""
    child_signals()

    def watchdog() -> None:
        while True:
            time.sleep(1.0)
            try:
                os.kill(main_pid, 0)
            except ProcessLookupError:
                os._exit(0)
            except PermissionError:
                pass

    threading.Thread(target=watchdog, name="wmr-batch-watchdog", daemon=True).start()


class _Pending:
    """The runs not submitted yet, taken from ``todo`` a few at a time: a plan of a million
    runs is never held whole."""

    def __init__(self, todo: Sequence[RunPlan]) -> None:
        self._runs = iter(todo)
        self._back: list[RunPlan] = []
        self._head: RunPlan | None = next(self._runs, None)

    def __bool__(self) -> bool:
        return bool(self._back) or self._head is not None

    def pop(self) -> RunPlan:
        """The next run (there is one: check ``bool`` first)."""
        if self._back:
            return self._back.pop()
        run = self._head
        assert run is not None
        self._head = next(self._runs, None)
        return run

    def take(self, n: int) -> list[RunPlan]:
        """The next runs, at most ``n`` (at least one: check ``bool`` first)."""
        out = [self.pop()]
        while len(out) < n and self:
            out.append(self.pop())
        return out

    def put_back(self, runs: list[RunPlan]) -> None:
        """Runs taken but not submitted: the next ones again."""
        self._back.extend(reversed(runs))


#: How long a terminated pool worker gets to exit before it is killed (s).
STOP_GRACE_S = 2.0


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: terminate its workers instead of waiting for their runs, kill any
    that outlives :data:`STOP_GRACE_S`, then let the pool's own thread finish.

    The kill matters: a worker terminated while it held the lock of the pool's result queue
    leaves that lock taken, a surviving worker blocks on it for ever, and the pool's thread,
    which joins every worker, with it (seen under load: a Ctrl-C'd batch that never ended).
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.exitcode is None and p.pid is not None:
            # By pid, not p.kill(): the pool's thread may be reaping these processes at the
            # same time, and a worker it already reaped is gone (ProcessLookupError).
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGKILL)
    pool.shutdown(wait=True, cancel_futures=True)


def execute_pool(
    todo: Sequence[RunPlan],
    record: Record,
    *,
    workers: int,
    job: Job = run_job,
    logs_dir: Path | None = None,
    max_solo_deaths: int = MAX_SOLO_DEATHS,
) -> None:
    """Run ``todo`` on ``workers`` local processes, a population per task
    (:func:`population_size`), recording in this process per run as tasks finish.

    At most ``workers`` tasks are in flight, so when a worker dies (the pool breaks and
    fails every pending future) the suspects are exactly the runs in flight. The pool is
    recreated and the suspects are re-run one at a time; a run whose worker dies while it
    runs alone ``max_solo_deaths`` times is recorded as ``error: worker died``.
    """
    if not todo:
        return
    ctx = mp_context()
    if ctx.get_start_method() == "fork":
        warm_up(todo[0].scenario)
    task = population_of(job)
    size = population_size(len(todo), workers)
    pending = _Pending(todo)
    suspects: deque[RunPlan] = deque()
    attempts: Counter[str] = Counter()
    solo_deaths: Counter[str] = Counter()
    inflight: dict[Future[list[RunResult]], list[RunPlan]] = {}
    pool: ProcessPoolExecutor | None = None

    def submit(plans: list[RunPlan]) -> bool:
        """Submit ``plans``; False if the pool broke since the last look (not an attempt)."""
        assert pool is not None
        try:
            with forking():  # the first submit forks the workers
                fut = pool.submit(task, plans, logs_dir)
        except BrokenProcessPool:
            return False
        for plan in plans:
            attempts[plan.run_id] += 1
        inflight[fut] = plans
        return True

    try:
        while pending or suspects or inflight:
            if pool is None:
                pool = ProcessPoolExecutor(
                    workers, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),)
                )
            solo = bool(suspects)
            if solo:
                if not inflight and submit([suspects[0]]):
                    suspects.popleft()
            else:
                while pending and len(inflight) < workers:
                    plans = pending.take(size)
                    if not submit(plans):
                        pending.put_back(plans)
                        break
            if not inflight:  # broke with nothing of ours in flight: nobody to blame
                _stop_pool(pool)
                pool = None
                continue
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            if any(isinstance(f.exception(), BrokenProcessPool) for f in done):
                # Every other pending future fails the same way within moments.
                wait(list(inflight), timeout=30)
                done = set(inflight)
            lost: list[RunPlan] = []
            for fut in done:
                plans = inflight.pop(fut)
                exc = fut.exception()
                if isinstance(exc, BrokenProcessPool):
                    lost.extend(plans)
                    continue
                results = [error_result(exc)] * len(plans) if exc is not None else fut.result()
                for plan, result in zip(plans, results, strict=True):
                    if result.status == "interrupted":
                        suspects.append(plan)  # not a result; run it again
                    else:
                        record(plan, result, attempts[plan.run_id])
            if lost:
                _stop_pool(pool)
                pool = None
                if solo and len(lost) == 1:
                    plan = lost[0]
                    solo_deaths[plan.run_id] += 1
                    if solo_deaths[plan.run_id] >= max_solo_deaths:
                        record(plan, error_result(WORKER_DIED), attempts[plan.run_id])
                    else:
                        suspects.appendleft(plan)
                else:
                    suspects.extend(sorted(lost, key=lambda p: p.index))
    finally:
        if pool is not None:
            _stop_pool(pool)


# --------------------------------------------------------------------------- Dask
def _import_dask() -> Any:
    try:
        import distributed
    except ImportError:
        raise ScenarioError("--scheduler needs Dask: pip install 'wmr-mujoco[dask]'") from None
    return distributed


def connect(scheduler: str, *, timeout_s: float | None = None) -> Any:
    """A ``distributed.Client`` of the scheduler at ``scheduler``, or :class:`ScenarioError`
    (bad input, one line) within about ``timeout_s`` (:data:`CONNECT_TIMEOUT_S`).

    The address is checked before any Dask machinery starts: malformed, a host that does
    not resolve, a port where nothing listens (refused at once, not retried until the
    timeout) or that does not answer as a Dask scheduler are refused without creating a
    client, so nothing is left to wait for, or to print, at interpreter exit.
    """
    distributed = _import_dask()
    timeout = CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
    address = _check_scheduler(distributed, scheduler, timeout)
    # The client's own chatter (reconnects, heartbeats) is not the user's business.
    logging.getLogger("distributed").setLevel(logging.ERROR)
    try:
        return distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:  # it went away since the probe
        _disarm_client(exc, distributed.Client)
        raise ScenarioError(f"--scheduler {scheduler}: cannot connect: {exc}") from None


def _check_scheduler(distributed: Any, scheduler: str, timeout: float) -> str:
    """The address of a Dask scheduler that answers at ``scheduler`` (``tcp://HOST:PORT``,
    or ``HOST:PORT``), or :class:`ScenarioError` saying what is wrong with it."""
    where = f"--scheduler {scheduler}"
    try:
        scheme, loc = distributed.comm.parse_address(scheduler.strip())
        if scheme != "tcp":
            raise ValueError(f"scheme {scheme!r}; wmr batch talks tcp://")
        host, port = distributed.comm.parse_host_port(loc)
        if not (isinstance(port, int) and 0 < port < 65536):
            raise ValueError(f"port {port!r} is not 1 to 65535")
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{where}: expected tcp://HOST:PORT ({exc})") from None
    deadline = time.monotonic() + timeout
    # getaddrinfo cannot be interrupted: it runs in a daemon thread that is left behind
    # if the name service does not answer in time.
    found: list[Any] = []
    failed: list[BaseException] = []

    def resolve() -> None:
        try:
            found.extend(socket.getaddrinfo(host, port, type=socket.SOCK_STREAM))
        except (OSError, UnicodeError) as exc:
            failed.append(exc)

    resolver = threading.Thread(target=resolve, name="wmr-resolve-scheduler", daemon=True)
    resolver.start()
    resolver.join(timeout)
    if failed or not found:
        why = failed[0] if failed else f"no answer from the name service in {timeout:g} s"
        raise ScenarioError(f"{where}: cannot resolve host {host!r}: {why}")
    refused: OSError | None = None
    for family, kind, proto, _, sockaddr in found:
        with socket.socket(family, kind, proto) as sock:
            sock.settimeout(max(0.1, deadline - time.monotonic()))
            try:
                sock.connect(sockaddr)
            except OSError as exc:  # refused, unreachable, timed out: try the next address
                refused = exc
                continue
            if (odd := _not_a_dask_greeting(sock, timeout)) is not None:
                raise ScenarioError(
                    f"{where}: something listens there but does not answer as a Dask "
                    f"scheduler ({odd})"
                )
        break
    else:
        reason = "timed out" if isinstance(refused, TimeoutError) else None
        reason = reason or getattr(refused, "strerror", None) or str(refused)
        raise ScenarioError(
            f"{where}: cannot connect: {reason} (is a Dask scheduler running there?)"
        )
    address = f"tcp://{distributed.comm.unparse_host_port(host, port)}"
    try:
        asyncio.run(_identity(distributed, address, max(0.1, deadline - time.monotonic())))
    except (OSError, TimeoutError, ValueError, KeyError, TypeError, MemoryError) as exc:
        # MemoryError: a peer's length prefix that Dask believed (one the greeting passed).
        raise ScenarioError(
            f"{where}: something listens there but does not answer as a Dask scheduler "
            f"within {timeout:g} s ({type(exc).__name__})"
        ) from None
    return address


#: Dask's frames start with their length, a native unsigned 64-bit integer; a server's
#: greeting (its handshake: versions, compression, pickle protocol) is well under this.
_DASK_LENGTH = struct.Struct("Q")
_MAX_GREETING = 1 << 20


def _not_a_dask_greeting(sock: socket.socket, timeout: float) -> str | None:
    """``None`` if the peer of ``sock`` greets as a Dask server does (it sends its handshake
    on accept, a frame whose length prefix is small), else what it did instead. Dask's
    reader allocates whatever length a peer announces: an HTTP server's first 8 bytes read
    as exabytes (MemoryError), and a silent peer is waited for until the timeout."""
    head = b""
    try:
        while len(head) < _DASK_LENGTH.size:
            chunk = sock.recv(_DASK_LENGTH.size - len(head))
            if not chunk:
                return "it hung up without a word" if not head else f"it sent only {head!r}"
            head += chunk
    except TimeoutError:
        return f"no greeting in {timeout:g} s"
    except OSError as exc:
        return f"it broke the connection: {exc.strerror or exc}"
    (length,) = _DASK_LENGTH.unpack(head)
    if not 0 < length <= _MAX_GREETING:
        return f"it sent {head!r}, not a Dask frame"
    return None


async def _identity(distributed: Any, address: str, timeout: float) -> None:
    """Ask ``address`` who it is, with Dask's own protocol; raise unless a scheduler says."""

    async def ask() -> Any:
        comm = await distributed.comm.connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity"})
            return await comm.read()
        finally:
            comm.abort()

    reply = await asyncio.wait_for(ask(), timeout)
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise ValueError(f"it says it is {reply!r:.60}")


def _disarm_client(exc: BaseException, client_type: type[Any]) -> None:
    """A client whose constructor failed is still finalised at exit, where it waits twice
    the timeout for a loop that has stopped and prints a traceback; mark it closed (its
    loop is gone already) so that its finaliser has nothing to do."""
    tb = exc.__traceback__
    while tb is not None:
        obj: Any = tb.tb_frame.f_locals.get("self")
        if isinstance(obj, client_type):
            obj.status = "closed"
        tb = tb.tb_next


def execute_dask(
    todo: Sequence[RunPlan],
    record: Record,
    *,
    client: Any,
    job: Job = run_job,
    logs_dir: Path | None = None,
) -> None:
    """Run ``todo`` on the Dask cluster of ``client`` (see :func:`connect`), a population per
    task (:func:`population_size` for the cluster's threads), recording in this process as
    tasks finish.

    A worker that dies mid-run costs a retry: the scheduler reschedules its tasks on
    other workers and gives up on a task after ``distributed.scheduler.allowed-failures``
    deaths (``KilledWorker``); the runs of such a task are then sent again one per task,
    and a run that kills its workers alone is recorded as ``error: worker died``. ``--save-logs``
    needs the output folder on a file system the workers share. Raises
    :class:`SchedulerLostError` when the cluster goes away (the rest stays unrecorded).
    """
    distributed = _import_dask()
    scheduler = client.scheduler.address
    # At most a window of runs is on the cluster at a time (the scheduler holds every
    # task it is given): the workers stay busy, a plan of a million runs is never sent
    # whole, and a lost cluster leaves the rest of the plan untouched.
    threads = sum(client.nthreads().values())
    size = population_size(len(todo), threads)
    window = max(DASK_WINDOW, 2 * threads * size)
    task = population_of(job)
    pending = _Pending(todo)
    futures: dict[Any, list[RunPlan]] = {}
    inflight = [0]

    def submit(plans: list[RunPlan]) -> Any:
        fut = client.submit(task, plans, logs_dir, pure=False)
        futures[fut] = plans
        inflight[0] += len(plans)
        return fut

    while pending and inflight[0] < window:
        submit(pending.take(size))
    done = distributed.as_completed(list(futures), loop=client.loop)
    try:
        for fut in done:
            plans = futures.pop(fut)
            inflight[0] -= len(plans)
            if fut.status == "finished":
                for plan, res in zip(plans, fut.result(), strict=True):
                    if res.status != "interrupted":
                        record(plan, res, 1)
            elif fut.status == "cancelled" or client.status != "running":
                # Not the runs' fault: leave them unrecorded for --resume.
                raise SchedulerLostError(f"--scheduler {scheduler}: lost the cluster")
            elif isinstance(err := fut.exception(), distributed.KilledWorker):
                if len(plans) == 1:
                    record(plans[0], error_result(WORKER_DIED), 1)
                else:  # one of them kills its worker: each alone finds which
                    for plan in plans:
                        done.add(submit([plan]))
            else:  # raised outside the runs (the job catches): unpickling, imports
                for plan in plans:
                    record(plan, error_result(err), 1)
            fut.release()
            while pending and inflight[0] < window:
                done.add(submit(pending.take(size)))
    finally:
        if futures:
            client.cancel(list(futures))


def execute(
    executor: Literal["inline", "pool", "dask"],
    todo: Sequence[RunPlan],
    record: Record,
    *,
    workers: int = 1,
    client: Any = None,
    job: Job = run_job,
    logs_dir: Path | None = None,
) -> None:
    """Run ``todo`` on ``executor``: in this process, on ``workers`` local processes, or on
    the Dask cluster of ``client``; nothing to run is nothing done. The one dispatch of
    ``wmr batch`` and ``wmr tune``."""
    if not todo:
        return
    if executor == "dask":
        execute_dask(todo, record, client=client, job=job, logs_dir=logs_dir)
    elif executor == "pool":
        execute_pool(todo, record, workers=workers, job=job, logs_dir=logs_dir)
    else:
        execute_inline(todo, record, job=job, logs_dir=logs_dir)
