"""Helpers of the batch tests (``wmr batch``, :mod:`wmr_mujoco.sweep`): reading a batch's
database, starting and stopping ``wmr batch`` and Dask processes, and faulty jobs.

The faulty jobs are how the tests inject faults: the executors take the job as a
parameter, and these wrap the production :func:`~wmr_mujoco.sweep.executors.run_job`,
failing on purpose for one chosen run. They live in this importable module (pytest's
``pythonpath`` has ``tests/``) so that forked pool workers and Dask workers (started with
``tests/`` on their ``PYTHONPATH``) unpickle them by reference.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmr_mujoco import config
from wmr_mujoco.sim.summary import TIMING_COLUMNS
from wmr_mujoco.sweep import RunPlan, RunResult
from wmr_mujoco.sweep.executors import run_job
from wmr_mujoco.sweep.store import EXECUTION_COLUMNS

TESTS = Path(__file__).resolve().parent
WMR = Path(sys.executable).parent / "wmr"
#: Every batch of the tests runs the analytic plant for 2 s: a fraction of a second a run.
FAST_SETS = ("sim.duration=2", "sim.plant=analytic")
FAST = ["--plant", "analytic", "--set", "sim.duration=2"]
#: 12 MuJoCo runs of 20 s: long enough that a signal sent after the third finished run
#: lands mid-batch, whatever the machine's load.
SLOW = ["--vary", "robot.m_c=20:40:3", "--vary", "robot.I_c=10:20:4", "--set", "sim.duration=20"]
#: Exit status of a worker killed by a faulty job, as a crash or the OOM killer would.
DEATH = 70


def analytic_base(*sets: str) -> config.Scenario:
    """``paper-uncertain`` as the tests' batches run it."""
    return config.load("paper-uncertain", [*FAST_SETS, *sets])


def db_rows(out: Path) -> list[dict[str, Any]]:
    """Every row of ``out/results.sqlite``, in plan order, read with a fresh connection."""
    conn = sqlite3.connect(out / "results.sqlite")
    try:
        cur = conn.execute("SELECT * FROM runs ORDER BY idx")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r, strict=True)) for r in cur]
    finally:
        conn.close()


def comparable(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without what measures the machine or the execution (timing, attempts, clock)."""
    drop = {*TIMING_COLUMNS, *EXECUTION_COLUMNS} - {"idx"}
    return [{k: v for k, v in r.items() if k not in drop} for r in rows]


# --------------------------------------------------------------------------- faulty jobs
@dataclass(frozen=True)
class RaiseIn:
    """A job that raises inside the run ``run_id`` (as a bug in a run would) and runs
    every other plan with the production job."""

    run_id: str

    def __call__(self, plan: RunPlan, logs_dir: Path | None = None) -> RunResult:
        if plan.run_id == self.run_id:
            raise RuntimeError(f"injected fault in run {plan.run_id}")
        return run_job(plan, logs_dir)


@dataclass(frozen=True)
class DieOnce:
    """A job whose process dies (``os._exit``: no cleanup, no exception, what SIGKILL or a
    segfault looks like) the first time it starts the run ``run_id``, and runs normally
    afterwards: ``marker`` (a file, shared by every worker of the machine) remembers."""

    run_id: str
    marker: Path

    def __call__(self, plan: RunPlan, logs_dir: Path | None = None) -> RunResult:
        if plan.run_id == self.run_id:
            try:
                self.marker.touch(exist_ok=False)
            except FileExistsError:
                pass
            else:
                os._exit(DEATH)
        return run_job(plan, logs_dir)


@dataclass(frozen=True)
class DieAlways:
    """A job whose process dies every time it starts the run ``run_id``."""

    run_id: str

    def __call__(self, plan: RunPlan, logs_dir: Path | None = None) -> RunResult:
        if plan.run_id == self.run_id:
            os._exit(DEATH)
        return run_job(plan, logs_dir)


# --------------------------------------------------------------------------- processes
def start_batch(out: Path, *argv: str, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    """``wmr batch paper-uncertain ARGV --out OUT`` in its own session (so that a group
    signal reaches it and its workers only)."""
    return subprocess.Popen(
        [str(WMR), "batch", "paper-uncertain", *argv, "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        env=env,
    )  # fmt: skip


def wait_for_rows(out: Path, n: int, proc: subprocess.Popen[str], timeout: float = 120.0) -> int:
    """Block (bounded) until ``out/results.sqlite`` holds ``n`` rows; the count."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        if (out / "results.sqlite").exists():
            try:
                got = len(db_rows(out))
            except sqlite3.OperationalError:  # the schema is being created right now
                got = 0
            if got >= n:
                return got
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} rows after {timeout} s")


def kill_group(proc: subprocess.Popen[Any]) -> None:
    """Leave nothing of ``proc``'s session behind, whatever the test did."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)


def resume_and_check(out: Path, before: Sequence[dict[str, Any]], *extra: str) -> None:
    """The :data:`SLOW` batch in ``out`` completed with ``--resume`` (and ``extra``): it
    runs exactly the runs that are missing and leaves the recorded ones alone."""
    proc = start_batch(out, *SLOW, *extra, "--resume")
    try:
        _, stderr = proc.communicate(timeout=600)
    finally:
        kill_group(proc)
    assert proc.returncode == 0, stderr
    assert f"12 runs, {len(before)} already in" in stderr
    assert f"{12 - len(before)} to run" in stderr
    after = db_rows(out)
    assert len(after) == 12
    assert [r["status"] for r in after] == ["ok"] * 12
    kept = {r["run_id"]: r for r in after}
    for r in before:
        assert kept[r["run_id"]] == r  # byte for byte, finish time included: not re-run
    with (out / "results.csv").open(newline="") as f:
        assert len(list(csv.DictReader(f))) == 12


# --------------------------------------------------------------------------- Dask
def _dask(*argv: str, log: Path, env: dict[str, str]) -> subprocess.Popen[bytes]:
    with log.open("wb") as f:
        return subprocess.Popen(
            [sys.executable, "-m", "dask", *argv], stdout=f, stderr=subprocess.STDOUT,
            start_new_session=True, env=env,
        )  # fmt: skip


def _stop(procs: Sequence[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + 10
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)


def dask_env() -> dict[str, str]:
    """The environment of the Dask processes: quiet, and able to import this module."""
    path = os.pathsep.join(p for p in (str(TESTS), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path, "DASK_DISTRIBUTED__LOGGING__DISTRIBUTED": "error"}


@contextlib.contextmanager
def local_cluster(tmp: Path, *, workers: int = 2) -> Iterator[str]:
    """A real Dask scheduler on a free port of 127.0.0.1 and ``workers`` single-thread
    worker processes (with nannies, which restart a killed worker), stopped on exit.
    Yields the scheduler address."""
    import distributed

    env = dask_env()
    info = tmp / "scheduler.json"
    procs = []
    try:
        procs.append(_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                           "--scheduler-file", str(info), log=tmp / "scheduler.log",
                           env=env))  # fmt: skip
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text().strip():
            assert procs[0].poll() is None, (tmp / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        for i in range(workers):
            procs.append(_dask("worker", address, "--nworkers", "1", "--nthreads", "1",
                               "--no-dashboard", "--name", f"w{i}",
                               "--local-directory", str(tmp / f"w{i}"),
                               log=tmp / f"worker{i}.log", env=env))  # fmt: skip
        with distributed.Client(address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(workers, timeout=60)
        yield address
    finally:
        _stop(procs[1:])
        _stop(procs[:1])


def worker_pids(address: str, n: int) -> dict[str, int]:
    """Block (bounded) until ``n`` workers are up; their addresses -> process ids."""
    import distributed

    with distributed.Client(address, timeout=30, set_as_default=False) as client:
        client.wait_for_workers(n, timeout=60)
        return dict(client.run(os.getpid))


def square_and_pid(x: int) -> tuple[int, int]:
    """``(x * x, the process that computed it)``: for the forked maps' tests."""
    return x * x, os.getpid()
