"""``wmr batch --scheduler``: a real Dask scheduler and two worker processes on 127.0.0.1,
started here and torn down in the fixture's finalizer.

The same sweep gives the same rows on 1 local worker, 2 local workers and Dask, and a
worker SIGKILLed mid-sweep costs no run.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

from test_batch import FAST, comparable, db_rows, kill_group, wait_for_rows  # noqa: E402

from wmr_mujoco import batch, cli  # noqa: E402

QUIET = {**os.environ, "DASK_DISTRIBUTED__LOGGING__DISTRIBUTED": "error"}


def _spawn(*argv: str, log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as f:
        return subprocess.Popen(
            [sys.executable, "-m", "dask", *argv], stdout=f, stderr=subprocess.STDOUT,
            start_new_session=True, env=QUIET,
        )  # fmt: skip


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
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


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A scheduler on a free port of 127.0.0.1 and two single-thread workers (with nannies,
    which restart a killed worker). Yields the scheduler address."""
    tmp = tmp_path_factory.mktemp("dask")
    info = tmp / "scheduler.json"
    procs = []
    try:
        procs.append(_spawn("scheduler", "--host", "127.0.0.1", "--port", "0",
                            "--no-dashboard", "--scheduler-file", str(info),
                            log=tmp / "scheduler.log"))  # fmt: skip
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text().strip():
            assert procs[0].poll() is None, (tmp / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        for i in range(2):
            procs.append(_spawn("worker", address, "--nworkers", "1", "--nthreads", "1",
                                "--no-dashboard", "--name", f"w{i}",
                                "--local-directory", str(tmp / f"w{i}"),
                                log=tmp / f"worker{i}.log"))  # fmt: skip
        wait_for_workers(address, 2)
        yield address
    finally:
        _stop(procs[1:])
        _stop(procs[:1])


def wait_for_workers(address: str, n: int) -> dict[str, int]:
    """Block (bounded) until ``n`` workers are up; their addresses -> process ids."""
    with distributed.Client(address, timeout=30, set_as_default=False) as client:
        client.wait_for_workers(n, timeout=60)
        return dict(client.run(os.getpid))


def test_same_rows_on_one_worker_two_workers_and_dask(
    cluster: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    vary = ["--vary", "robot.m_c=20:40:3", "--vary", "robot.I_c=normal(15.625,2)"]
    common = ["batch", "paper-uncertain", *vary, "--samples", "2", "--seed", "5", *FAST]
    rows = {}
    for name, extra in (("one", ["--workers", "1"]), ("two", ["--workers", "2"]),
                        ("dask", ["--scheduler", cluster])):  # fmt: skip
        assert cli.main([*common, *extra, "--out", str(tmp_path / name)]) == 0
        rows[name] = db_rows(tmp_path / name)
    capsys.readouterr()
    assert len(rows["one"]) == 6
    assert {r["status"] for r in rows["one"]} == {"ok"}
    assert comparable(rows["two"]) == comparable(rows["one"])
    assert comparable(rows["dask"]) == comparable(rows["one"])
    csvs = {n: (tmp_path / n / "results.csv").read_text().splitlines() for n in rows}
    assert len(csvs["dask"]) == 7
    # The CSVs agree too, but for the two timing columns (the last two).
    strip = {n: [",".join(line.split(",")[:-2]) for line in c] for n, c in csvs.items()}
    assert strip["dask"] == strip["one"] == strip["two"]


def test_unreachable_scheduler_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(batch, "CONNECT_TIMEOUT_S", 1.0)  # nobody will answer: do not wait
    address = f"tcp://127.0.0.1:{port}"
    argv = ["batch", "paper-uncertain", "--vary", "robot.m_c=30", *FAST, "--scheduler", address]
    rc = cli.main([*argv, "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith(f"wmr batch: error: --scheduler {address}: cannot connect")
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "b").exists()


@pytest.mark.slow
def test_killed_dask_worker_loses_no_run(cluster: str, tmp_path: Path) -> None:
    pids = wait_for_workers(cluster, 2)
    out = tmp_path / "b"
    wmr = Path(sys.executable).parent / "wmr"
    # 12 runs of about half a second each on two single-thread workers: both stay busy,
    # so the killed one holds a run in flight.
    proc = subprocess.Popen(
        [str(wmr), "batch", "paper-uncertain", "--vary", "robot.m_c=20:40:3",
         "--vary", "robot.I_c=10:20:4", "--plant", "analytic", "--set", "sim.duration=10",
         "--scheduler", cluster, "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        env=QUIET,
    )  # fmt: skip
    try:
        wait_for_rows(out, 2, proc)
        addr, victim = sorted(pids.items())[0]
        with distributed.Client(cluster, timeout=30, set_as_default=False) as client:
            held = client.processing(workers=[addr])[addr]
            os.kill(victim, signal.SIGKILL)
        assert held, "the killed worker held runs"
        _, stderr = proc.communicate(timeout=120)
    finally:
        kill_group(proc)
    assert proc.returncode == 0, stderr
    rows = db_rows(out)
    assert len(rows) == 12
    assert [r["status"] for r in rows] == ["ok"] * 12
    with pytest.raises(ProcessLookupError):
        os.kill(victim, 0)
    wait_for_workers(cluster, 2)  # the nanny brought a fresh worker up
