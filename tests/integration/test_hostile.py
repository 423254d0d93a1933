"""Hostile use: every failure is one line with the right exit code, nothing lost.

Exit codes from the one top-level handler, outputs that cannot be written (a real read-only
mount and a real full disk where the test may mount a tmpfs), one writer per folder (two
real processes), and files that are not this project's logs. Property-based tests of the
scenario schema and of ``--set``/``--vary`` values are in ``test_hostile_properties.py``.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from hostile_helpers import assert_one_line
from mcap.reader import make_reader
from mcap.writer import Writer

from wmr_mujoco.cli import handler, main

WMR = [sys.executable, "-m", "wmr_mujoco.cli"]
SHORT = ["--set", "sim.duration=1", "--no-plots"]


def wmr(
    *args: str, cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*WMR, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout, check=False
    )


def messages(path: Path, topic: str = "/wmr/step") -> int:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None, f"{path} is not indexed"
    ids = [cid for cid, ch in summary.channels.items() if ch.topic == topic]
    assert summary.statistics is not None
    return sum(summary.statistics.channel_message_counts.get(cid, 0) for cid in ids)


# ------------------------------------------------------------------ 1. exit codes
def test_an_internal_error_is_one_line_and_a_file_holding_the_traceback(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
):
    def broken(args: object) -> int:
        raise ZeroDivisionError("boom in the layout writer")

    monkeypatch.setitem(handler.COMMANDS, "layout", broken)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert main(["layout", "-o", str(tmp_path / "x.json")]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("wmr layout: internal error: ZeroDivisionError: boom in the layout")
    path = Path(err[0].split("traceback in ", 1)[1].split(";", 1)[0])
    assert path.parent == tmp_path
    text = path.read_text()
    assert text.startswith(f"wmr layout -o {tmp_path / 'x.json'}\n")
    assert "Traceback (most recent call last)" in text and "in broken" in text
    assert "ZeroDivisionError: boom in the layout writer" in text


def test_an_internal_error_in_a_real_process_exits_3_without_a_traceback(tmp_path: Path):
    code = (
        "import sys; from wmr_mujoco.cli import handler; "
        "handler.COMMANDS['scenarios'] = lambda args: {}['no such key']; "
        "sys.exit(handler.main(['scenarios']))"
    )
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120,
        check=False,
    )  # fmt: skip
    line = assert_one_line(proc, 3, "wmr scenarios: internal error: KeyError", "traceback in")
    (crash,) = tmp_path.glob("wmr-crash-*.txt")
    assert str(crash) in line and "KeyError: 'no such key'" in crash.read_text()


def test_a_closed_stdout_pipe_is_not_an_error():
    """`wmr scenarios | head -1`: the reader leaves; wmr ends quietly, exit 0."""
    with subprocess.Popen(
        [*WMR, "scenarios"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    ) as proc:
        assert proc.stdout is not None and proc.stderr is not None
        proc.stdout.close()  # before wmr writes its first line (it is still importing)
        err = proc.stderr.read()
        assert proc.wait(timeout=120) == 0, err
    assert err == ""


def test_a_dead_child_pipe_is_not_mistaken_for_a_closed_stdout(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
):
    def writer_died(args: object) -> int:
        raise BrokenPipeError(32, "Broken pipe")  # as from the log writer's stdin

    monkeypatch.setitem(handler.COMMANDS, "layout", writer_died)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert main(["layout", "-o", str(tmp_path / "x.json")]) == 3
    assert "internal error: BrokenPipeError" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["run", "paper-disturbance", "--set", "reference=5"], ["reference: expected a table"]),
        (["run", "paper-disturbance", "--set", "disturbance=0"], ["disturbance: expected a"]),
        (["run", "paper-disturbance", "--set", "sim.duration=1e9"],
         ["sim.duration", "PiB", "--max-memory"]),
        (["run", "paper-disturbance", "--max-memory", "0.01"], ["more than the limit 10.2 MiB"]),
        (["run", "paper-disturbance", "--set", "output.scene_rate_hz=1e-300"],
         ["output.scene_rate_hz: must be >= 0.01"]),
        (["run", "paper-disturbance", "--set", "robot.r=1e-9"], ["robot.r: 1e-09 is outside"]),
        (["run", "paper-disturbance", "--set", "output.live_port=70000", "--live"],
         ["output.live_port: must be <= 65535"]),
        (["model", "--caster", "swivel", "--set", "robot.m_c=0.3", "-o", "r.xml"],
         ["robot.m_c: m_c = 0.3 kg is too small for the caster parts"]),
        (["model", "--set", "robot.b=1e-9", "-o", "r.xml"], ["robot.b: 1e-09 is outside"]),
        (["batch", "paper-nominal", "--vary", "robot.r=0.15,1e-9", "--out", "b"],
         ["robot.r: 1e-09 is outside"]),
        (["batch", "paper-nominal", "--vary", "robot.caster=ball,swivel", "--set",
          "robot.m_c=0.3", "--out", "b"], ["m_c = 0.3 kg is too small"]),
        # Plans over --max-runs: the count, its factors and the flag; into batches/ too.
        (["batch", "paper-nominal", "--vary", "robot.m_c=20:40:300", "--vary",
          "controller.kinematic.k1=1:3:400"],
         ["wmr batch: error: a plan of 120,000 runs (300 robot.m_c x 400 "
          "controller.kinematic.k1), more than the limit of 100,000 runs of a batch (raise "
          "it with --max-runs N)"]),
        (["batch", "paper-nominal", "--vary", "robot.m_c=20,30,40", "--max-runs", "2",
          "--out", "b"], ["3 runs (3 robot.m_c), more than the limit of 2 runs", "--max-runs"]),
        (["batch", "paper-nominal", *[a for k in ("m_c", "I_c", "m_w", "I_w", "d") for a in
          ("--vary", f"robot.{k}=0.1:0.2:10000")], "--out", "b"],
         ["100,000,000,000,000,000,000 runs (10,000 robot.m_c x 10,000 robot.I_c x", "--max-runs"]),
        (["batch", "paper-nominal", "--vary", "robot.m_c=uniform(20,40)", "--samples",
          "100000000"], ["100,000,000 runs (100,000,000 samples)", "--max-runs"]),
    ],
)  # fmt: skip
def test_bad_input_refused_before_anything_is_written(args, needles, tmp_path: Path):
    proc = wmr(*args, cwd=tmp_path)
    assert_one_line(proc, 2, *needles)
    assert list(tmp_path.iterdir()) == []  # no folder, no model file, no batch


def test_a_live_port_in_use_is_refused_before_the_run(tmp_path: Path):
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = wmr("run", "paper-nominal", "--live", "--set", f"output.live_port={port}",
                   *SHORT, "--out", str(tmp_path / "o"))  # fmt: skip
    assert_one_line(proc, 2, f"output.live_port {port}", "Address already in use")
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ 3. outputs
@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["run", "paper-nominal", *SHORT, "--out", "afile"], ["--out afile: is a file"]),
        (["run", "paper-nominal", *SHORT, "--out", "afile/sub"],
         ["--out afile/sub: cannot create the folder: Not a directory"]),
        (["run", "paper-nominal", *SHORT, "--out", "/proc/wmr-out"], ["--out /proc/wmr-out"]),
        (["run", "paper-nominal", *SHORT, "--out", "n" * 300],
         ["a file name is too long (at most 255 bytes per name)"]),
        (["model", "-o", "."], ["-o .: is a folder; give a file name"]),
        (["model", "-o", "afile/robot.xml"], ["-o afile/robot.xml (in afile/): is a file"]),
        (["layout", "-o", "/proc/layout.json"], ["-o /proc/layout.json (in /proc/)"]),
        (["layout", "-o", "x" * 256 + ".json"], ["a file name is too long"]),
        (["recover", "afile", "-o", "f.mcap"], ["afile: empty file, not a wmr log"]),
        (["reproduce", "--out", "afile"], ["--out afile: is a file"]),
    ],
)  # fmt: skip
def test_outputs_that_cannot_be_written_exit_2_before_work(args, needles, tmp_path: Path):
    (tmp_path / "afile").touch()
    proc = wmr(*args, cwd=tmp_path)
    assert_one_line(proc, 2, *needles)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_outputs_into_folders_that_do_not_exist_are_created(tmp_path: Path):
    assert wmr("layout", "-o", str(tmp_path / "a" / "b" / "layout.json")).returncode == 0
    assert json.loads((tmp_path / "a" / "b" / "layout.json").read_text())
    proc = wmr("model", "-o", str(tmp_path / "m" / "robot.xml"))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "m" / "robot.xml").read_text().startswith("<mujoco")


def test_a_read_only_mount_is_refused_before_work(tmpfs, tmp_path: Path):
    ro = tmpfs("1m", readonly=True)
    proc = wmr("run", "paper-nominal", *SHORT, "--out", str(ro / "run"))
    assert_one_line(proc, 2, f"--out {ro / 'run'}", "read-only file system")
    proc = wmr("layout", "-o", str(ro / "layout.json"))
    assert_one_line(proc, 2, f"-o {ro / 'layout.json'}", "read-only")
    assert list(ro.iterdir()) == []


def test_a_full_disk_mid_run_stops_with_one_line_and_a_recoverable_log(tmpfs, tmp_path: Path):
    small = tmpfs("3m")
    out = small / "run"
    proc = wmr("run", "paper-disturbance", "--set", "sim.duration=30", "--out", str(out))
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr + proc.stdout
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith(f"wmr run: error: --out {out}: no space left on the device"), last
    assert f"wmr recover {out / 'run.mcap'} -o FIXED.mcap" in last
    fixed = tmp_path / "fixed.mcap"
    rec = wmr("recover", str(out / "run.mcap"), "-o", str(fixed))
    assert rec.returncode == 0, rec.stderr
    assert 1000 < messages(fixed) < 30_000  # what fitted on the disk, indexed


def test_a_full_disk_prints_exactly_one_line(tmpfs):
    out = tmpfs("3m") / "run"
    proc = wmr("run", "paper-disturbance", "--set", "sim.duration=30", "--out", str(out))
    assert_one_line(proc, 2, "no space left on the device")


# ------------------------------------------------------------------ 5. one writer per folder
def start_long_run(out: Path, *extra: str) -> subprocess.Popen[str]:
    """A 600 s `wmr run` into ``out``, returned once it is writing its log."""
    proc = subprocess.Popen(
        [*WMR, "run", "paper-disturbance", "--set", "sim.duration=600", "--no-plots",
         "--out", str(out), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out / "run.mcap").exists():
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    assert (out / "run.mcap").exists(), "the run never started writing"
    return proc


def test_a_second_process_into_a_held_folder_is_refused_naming_the_holder(tmp_path: Path):
    out = tmp_path / "held"
    first = start_long_run(out)
    try:
        for extra in ([], ["--force"], ["--set", "output.log=false", "--force"]):
            second = wmr("run", "paper-nominal", *SHORT, "--out", str(out), *extra)
            assert_one_line(
                second, 2, f"--out {out}: in use by process {first.pid} (wmr run paper-disturbance"
            )
    finally:
        first.send_signal(signal.SIGINT)
        _, err = first.communicate(timeout=120)
    assert first.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "paper-disturbance"  # the holder's, not overwritten
    assert messages(out / "run.mcap") == round(summary["duration_s"] * 1000)


def test_force_never_leaves_a_log_and_a_summary_of_different_runs(tmp_path: Path):
    out = tmp_path / "o"
    first = wmr("run", "paper-nominal", "--set", "sim.duration=2", "--out", str(out))
    assert first.returncode == 0, first.stderr
    assert (out / "run.mcap").exists() and list((out / "plots").glob("*.png"))
    (out / "notes.txt").write_text("mine")  # not a run output: kept
    again = wmr("run", "paper-nominal", *SHORT, "--set", "output.log=false", "--out", str(out))
    assert_one_line(again, 2, "folder exists and is not empty")
    forced = wmr("run", "paper-nominal", *SHORT, "--set", "output.log=false", "--out", str(out),
                 "--force")  # fmt: skip
    assert forced.returncode == 0, forced.stderr
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "summary.json"]
    assert json.loads((out / "summary.json").read_text())["duration_s"] == pytest.approx(1.0)


def test_two_resumes_of_one_batch_do_not_both_run(tmp_path: Path):
    out = tmp_path / "batch"
    args = ["batch", "paper-nominal", "--vary", "robot.m_c=20:40:41", "--set",
            "sim.duration=2", "--workers", "1", "--out", str(out)]  # fmt: skip
    first = subprocess.Popen([*WMR, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (out / "results.sqlite").exists():
            time.sleep(0.1)
        assert (out / "results.sqlite").exists()  # made whole, then renamed into place
        os.kill(first.pid, signal.SIGSTOP)  # it cannot finish while the second one starts
        try:
            second = wmr(*args, "--resume")
        finally:
            os.kill(first.pid, signal.SIGCONT)
        assert_one_line(second, 2, f"--out {out}: in use by process {first.pid} (wmr batch")
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)
    assert first.returncode == 130
    with sqlite3.connect(out / "results.sqlite") as db:
        (n,) = db.execute("select count(*) from runs").fetchone()
    assert 0 <= n < 41


BATCH = ["batch", "paper-nominal", "--vary", "robot.m_c=20,30", "--plant", "analytic",
         "--set", "sim.duration=1"]  # fmt: skip


def newer_store(path: Path) -> None:
    """A real store of this version, then marked as written by a newer format."""
    from wmr_mujoco.sweep.store import STORE_FORMAT, ResultStore

    with ResultStore.create(path, {"format": 1}, ["robot.m_c"]):
        pass
    with sqlite3.connect(path) as db:
        db.execute("UPDATE batch SET value = ? WHERE key = 'store_format'",
                   (json.dumps(STORE_FORMAT + 1),))  # fmt: skip
    db.close()


def other_programs_db(path: Path) -> None:
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE accounts (id INTEGER PRIMARY KEY, owner TEXT)")
    db.execute("INSERT INTO accounts (owner) VALUES ('someone else')")
    db.commit()
    db.close()


@pytest.mark.parametrize(
    ("kind", "needle"),
    [
        ("random", "not an SQLite database; expected the results.sqlite of a wmr batch"),
        ("empty", "empty file; expected the results.sqlite of a wmr batch"),
        ("other", "another program's SQLite database (accounts), no wmr batch in it"),
        ("newer", "a wmr batch store of format 2 (written by wmr-mujoco"),
    ],
)
def test_resume_refuses_a_store_it_cannot_complete_and_leaves_it_as_it_was(
    kind: str, needle: str, tmp_path: Path
):
    out = tmp_path / "b"
    out.mkdir()
    store = out / "results.sqlite"
    if kind == "random":
        store.write_bytes(random.Random(1).randbytes(40_000))
    elif kind == "empty":
        store.touch()
    elif kind == "other":
        other_programs_db(store)
    else:
        newer_store(store)
    before = store.read_bytes()
    listing = sorted(p.name for p in out.iterdir())
    assert listing == ["results.sqlite"]  # no -wal/-shm to start with
    proc = wmr(*BATCH, "--out", str(out), "--resume")
    assert_one_line(proc, 2, f"wmr batch: error: {store}: {needle}")
    assert store.read_bytes() == before  # byte for byte
    assert sorted(p.name for p in out.iterdir()) == listing  # no -shm, -wal, csv, plots


def test_of_two_resumes_the_second_is_refused_and_the_first_completes(tmp_path: Path):
    out = tmp_path / "batch"
    args = ["batch", "paper-nominal", "--vary", "robot.m_c=20:40:11", "--set",
            "sim.duration=2", "--workers", "1", "--out", str(out)]  # fmt: skip

    def rows() -> int:
        if not (out / "results.sqlite").exists():
            return 0
        with contextlib.closing(sqlite3.connect(out / "results.sqlite", timeout=30)) as db:
            try:
                return int(db.execute("select count(*) from runs").fetchone()[0])
            except sqlite3.OperationalError:  # the tables are not made yet
                return 0

    def wait_for_rows(proc: subprocess.Popen[str], n: int) -> int:
        deadline = time.monotonic() + 240
        while (have := rows()) < n:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, f"{have} runs recorded, waiting for {n}"
            time.sleep(0.1)
        return have

    # A batch cut short after its first run: what --resume completes.
    started = subprocess.Popen([*WMR, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)  # fmt: skip
    wait_for_rows(started, 1)
    started.send_signal(signal.SIGINT)
    started.communicate(timeout=120)
    assert started.returncode == 130
    cut = rows()
    assert 1 <= cut < 11
    first = subprocess.Popen([*WMR, *args, "--resume"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        wait_for_rows(first, cut + 1)  # it holds the folder and is running
        # Paused while the second one starts (a few seconds of imports), so that it cannot
        # have finished by then: a SIGSTOP'd process still holds its lock.
        os.kill(first.pid, signal.SIGSTOP)
        try:
            second = wmr(*args, "--resume")
        finally:
            os.kill(first.pid, signal.SIGCONT)
        assert_one_line(
            second, 2, f"--out {out}: in use by process {first.pid} (wmr batch paper-nominal"
        )
        _, err = first.communicate(timeout=600)
    finally:
        if first.poll() is None:
            first.kill()
        with first:  # its pipes closed whatever happened (not left to a later test's GC)
            first.wait()
    assert first.returncode == 0, err[-3000:]
    with contextlib.closing(sqlite3.connect(out / "results.sqlite")) as db:
        assert db.execute("pragma integrity_check").fetchone() == ("ok",)
        got = db.execute("select idx, run_id, status, attempts from runs order by idx").fetchall()
    assert [r[0] for r in got] == list(range(11))  # every run once, none twice
    assert len({r[1] for r in got}) == 11
    assert {r[2] for r in got} == {"ok"} and {r[3] for r in got} == {1}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["runs_recorded"] == 11


@contextlib.contextmanager
def not_dask(*, talk: bytes | None) -> Iterator[int]:
    """A plain TCP server on 127.0.0.1 that is not a Dask scheduler, yielding its port:
    silent (``talk=None``: it accepts and never answers) or one that sends ``talk`` and
    hangs up."""
    server = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()

    def serve() -> None:
        server.settimeout(0.2)
        held = []
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            if talk is None:
                held.append(conn)  # open, silent
            else:
                with conn:
                    conn.sendall(talk)
        for conn in held:
            conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield server.getsockname()[1]
    finally:
        stop.set()
        thread.join()
        server.close()


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda _: "tcp://host:99999", "expected tcp://HOST:PORT"),
        (lambda _: "foo://x", "expected tcp://HOST:PORT"),
        (lambda _: f"127.0.0.1:{closed_port()}", "cannot connect: Connection refused"),
        (
            lambda ports: f"tcp://127.0.0.1:{ports['silent']}",
            "something listens there but does not answer as a Dask scheduler",
        ),
        (
            lambda ports: f"tcp://127.0.0.1:{ports['http']}",
            "something listens there but does not answer as a Dask scheduler",
        ),
    ],
    ids=["port-out-of-range", "foo-scheme", "closed-port", "silent-tcp", "http-server"],
)
def test_a_scheduler_that_cannot_be_used_is_one_line_at_once(make, needle, tmp_path: Path):
    pytest.importorskip("distributed")
    with not_dask(talk=None) as silent, not_dask(talk=b"HTTP/1.0 200 OK\r\n\r\nhi") as http:
        address = make({"silent": silent, "http": http})
        # The old path hung about 20 s after its line, then printed a traceback at exit;
        # the address is checked within CONNECT_TIMEOUT_S (10 s) before any client exists.
        proc = wmr(*BATCH, "--out", str(tmp_path / "b"), "--scheduler", address, timeout=60)
    assert_one_line(proc, 2, f"wmr batch: error: --scheduler {address}: {needle}")
    assert not (tmp_path / "b").exists()


# ------------------------------------------------------------------ 6. hostile files
@pytest.fixture(scope="module")
def good_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("good") / "run"
    proc = wmr("run", "paper-disturbance", *SHORT, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out / "run.mcap"


def other_tools_mcap(path: Path, *, messages: int) -> Path:
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema(name="x", encoding="jsonschema", data=b"{}")
        cid = w.register_channel(topic="/foo", message_encoding="json", schema_id=sid)
        for i in range(messages):
            w.add_message(cid, log_time=i, data=b'{"a": 1}', publish_time=i)
        w.finish()
    return path


def hostile_bytes(kind: str, good: bytes) -> bytes:
    rng = random.Random(kind)
    if kind == "empty":
        return b""
    if kind == "random":
        return rng.randbytes(50_000)
    if kind == "few_bytes":
        return good[:5]
    if kind == "magic_only":
        return good[:8]
    if kind == "header_only":
        return good[:300]
    if kind == "bit_flipped":
        b = bytearray(good)
        for _ in range(30):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b)
    if kind == "text":
        return b"[robot]\nm_c = 30\n" * 100
    raise AssertionError(kind)


HOSTILE = ["empty", "random", "few_bytes", "magic_only", "header_only", "bit_flipped", "text"]


@pytest.mark.parametrize("kind", HOSTILE)
@pytest.mark.parametrize("command", ["plot", "compare"])
def test_plot_and_compare_refuse_what_is_not_a_readable_log(
    command: str, kind: str, good_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    bad = tmp_path / f"{kind}.mcap"
    bad.write_bytes(hostile_bytes(kind, good_log.read_bytes()))
    assert main([command, str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"wmr {command}: error: {bad}"), err
    assert not list((tmp_path / "out").glob("*.png"))


@pytest.mark.parametrize("command", ["plot", "compare"])
def test_plot_and_compare_refuse_another_programs_mcap(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    for n in (0, 10):
        other = other_tools_mcap(tmp_path / f"other{n}.mcap", messages=n)
        assert main([command, str(other), "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert err == (
            f"wmr {command}: error: {other}: not a wmr-mujoco log (no /wmr/step channel; "
            f"it has {['/foo']})"
        )


@pytest.mark.parametrize("kind", ["empty", "random", "few_bytes", "text"])
def test_recover_refuses_what_is_not_an_mcap_file(
    kind: str, good_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    bad = tmp_path / f"{kind}.mcap"
    bad.write_bytes(hostile_bytes(kind, good_log.read_bytes()))
    assert main(["recover", str(bad), "-o", str(tmp_path / "fixed.mcap")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "fixed.mcap").exists()


def test_recover_refuses_a_log_with_no_messages(
    good_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good_log.read_bytes()[:8])  # the magic, then nothing
    assert main(["recover", str(cut), "-o", str(tmp_path / "fixed.mcap")]) == 2
    assert "no message could be recovered" in capsys.readouterr().err
    assert not (tmp_path / "fixed.mcap").exists()


def test_recover_does_not_overwrite_its_input(good_log: Path, tmp_path: Path):
    copy = tmp_path / "run.mcap"
    copy.write_bytes(good_log.read_bytes())
    proc = wmr("recover", str(copy), "-o", str(copy))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert copy.read_bytes() == good_log.read_bytes()


def test_a_line_break_in_the_users_own_text_stays_on_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
):
    assert main(["run", "paper-nominal", "--set", "robot.m\nc\x1b[2J=1", "--out",
                 str(tmp_path / "o")]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err == "wmr run: error: robot.m\\nc\\x1b[2J: unknown key; did you mean 'robot.m_c'?\n"
