"""Hostile files, round two: logs whose metadata, channels or chunks are crafted, odd file
kinds (FIFOs, devices), full disks mid-command, and outputs that are never half-written.

Every refusal is exit 2 with one line naming the file; exit 3 is left for the project's
own bugs. The logs are real ones rewritten with the ``mcap`` package's writer
(``hostile_helpers.rewrite_log``), the full disks real tmpfs mounts, the FIFOs real.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hostile_helpers import WMR, assert_one_line, rewrite_log, set_metadata, zip_bomb_log
from mcap.reader import make_reader

from wmr_mujoco.cli import main


def wmr(*args: str, cwd: Path | None = None, **kw: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*WMR, *args], capture_output=True, text=True, cwd=cwd, timeout=300, check=False, **kw
    )


def made_log(tmp_path_factory: pytest.TempPathFactory, seconds: float) -> Path:
    """The log of a real ``wmr run`` of ``paper-disturbance`` for ``seconds``."""
    out = tmp_path_factory.mktemp("log") / "run"
    proc = wmr("run", "paper-disturbance", "--set", f"sim.duration={seconds}", "--no-plots",
               "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out / "run.mcap"


@pytest.fixture(scope="module")
def good_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return made_log(tmp_path_factory, 2)


# ------------------------------------------------------------------ log metadata
@pytest.mark.parametrize(
    ("record", "key", "value", "commands", "needle"),
    [
        ("robot", "m_c", "abc", ["compare"], "robot metadata record: m_c = 'abc' is not a number"),
        ("robot", "mass", "1.0", ["compare"], "robot metadata record: unknown parameter 'mass'"),
        ("scenario", "toml", "[[[not toml", ["compare"],
         "the scenario metadata record's toml is not TOML"),
        ("scenario", "toml", "robot = 5", ["compare"],
         "the scenario metadata record's toml is not a valid scenario: robot: expected a table"),
        ("wmr.recording", "signals", "{not json", ["plot", "compare"],
         "the signal table of its wmr.recording metadata record is not JSON"),
        ("wmr.recording", "signals", '[{"name": 3}]', ["plot", "compare"],
         "entry 0 is not {name, components, topic} of strings"),
        ("wmr.recording", "signals", "{}", ["plot", "compare"], "is not a list of signals"),
        ("wmr.recording", "d_m", "zz", ["plot"],
         "wmr.recording metadata record: d_m = 'zz' is not a number"),
    ],
)  # fmt: skip
def test_log_metadata_that_does_not_parse_is_bad_input_naming_the_log(
    record: str,
    key: str,
    value: str,
    commands: list[str],
    needle: str,
    good_log: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
):
    bad = rewrite_log(good_log, tmp_path / "bad.mcap", metadata=set_metadata(record, key, value))
    for command in commands:
        assert main([command, str(bad), "--out", str(tmp_path / command)]) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert line.startswith(f"wmr {command}: error: {bad}: "), line
        assert needle in line, line
        assert not list((tmp_path / command).glob("*.png"))


def test_a_step_channel_in_another_encoding_is_refused_not_plotted_empty(
    good_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    bad = rewrite_log(good_log, tmp_path / "json.mcap", encoding={"/wmr/step": "json"})
    for command in ("plot", "compare"):
        assert main([command, str(bad), "--out", str(tmp_path / command)]) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert line == (
            f"wmr {command}: error: {bad}: /wmr/step: message encoding 'json', but a "
            "wmr-mcap/2 log writes its per-step channels as 'cdr'"
        )
        assert not list((tmp_path / command).glob("*.png"))


# ------------------------------------------------------------------ bounded decompression
def _under_1_gib() -> None:
    """A child's address space capped at 1 GiB: a chunk decompressed whole fails."""
    resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))


@pytest.mark.parametrize(
    ("claim", "needle"),
    [
        (None, "claims 1,500,000,000 bytes uncompressed, more than the 67,108,864 bytes a "
               "chunk may hold (refused unread)"),
        (1000, "decompresses to more than the 1,000 bytes it claims"),
    ],
    ids=["honest", "lying"],
)  # fmt: skip
def test_a_chunk_that_would_decompress_to_gigabytes_is_refused_in_bounded_memory(
    claim: int | None, needle: str, tmp_path: Path
):
    bomb = zip_bomb_log(tmp_path / "bomb.mcap", uncompressed=1_500_000_000, claim=claim)
    assert bomb.stat().st_size < 100_000
    for args in (["plot", str(bomb), "--out", str(tmp_path / "p")],
                 ["compare", str(bomb), "--out", str(tmp_path / "c")]):  # fmt: skip
        proc = wmr(*args, preexec_fn=_under_1_gib)
        assert_one_line(proc, 2, f"wmr {args[0]}: error: {bomb}: the chunk at byte ", needle)
    # recover stops at the chunk it refuses: nothing before it, so nothing is written
    proc = wmr("recover", str(bomb), "-o", str(tmp_path / "fixed.mcap"), preexec_fn=_under_1_gib)
    assert_one_line(proc, 2, "no message could be recovered; nothing written")
    assert not (tmp_path / "fixed.mcap").exists()


# ------------------------------------------------------------------ odd file kinds
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["model", "-o", "fifo"], "-o fifo: is a FIFO (named pipe), not a regular file"),
        (["layout", "-o", "fifo"], "-o fifo: is a FIFO (named pipe), not a regular file"),
        (["recover", "fifo", "-o", "x.mcap"], "fifo: is a FIFO (named pipe), not a log file"),
        (["plot", "fifo"], "fifo: is a FIFO (named pipe), not a log file"),
        (["run", "fifo"], "'fifo': is a FIFO (named pipe), not a scenario file"),
        (["tune", "fifo"], "'fifo': is a FIFO (named pipe), not a scenario file"),
        (["run", "paper-nominal", "--out", "fifo"], "--out fifo: is a FIFO (named pipe), not a"),
        (["compare", "/dev/zero"], "/dev/zero: is a character device, not a log file"),
        (["run", "/dev/zero"], "'/dev/zero': is a character device, not a scenario file"),
        (["layout", "-o", "/dev/null"], "-o /dev/null: is a character device"),
        (["model", "-o", "link"], "-o link: is a FIFO (named pipe), not a regular file"),
    ],
)  # fmt: skip
def test_fifos_and_devices_are_refused_not_opened(args: list[str], needle: str, tmp_path: Path):
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "link").symlink_to(tmp_path / "fifo")
    # The timeout is the test's: a FIFO opened for writing blocks until a reader comes.
    proc = wmr(*args, cwd=tmp_path)
    assert_one_line(proc, 2, needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo", "link"]


# ------------------------------------------------------------------ full disks
@pytest.mark.parametrize(
    ("size", "args", "what"),
    [
        ("2m", ["batch", "paper-nominal", "--vary", "robot.m_c=20,30,40,50", "--set",
                "sim.duration=3", "--save-logs", "--workers", "1"], "--out"),
        ("300k", ["plot", "LOG"], "--out"),
        ("400k", ["compare", "LOG"], "--out"),
        ("300k", ["recover", "LOG"], "-o"),
        ("200k", ["tune", "paper-uncertain", "--plant", "analytic", "--set", "sim.duration=2",
                  "--over", "robot.m_c=15,45", "--trials", "4", "--batch", "2", "--param",
                  "controller.torque.K=uniform(0.05,0.2)"], "--out"),
        ("120k", ["stress", "--effects", "encoder", "--controllers", "asmc", "--duration", "2",
                  "--workers", "1"], "--out"),
    ],
    ids=["batch-save-logs", "plot", "compare", "recover", "tune", "stress"],
)  # fmt: skip
def test_a_full_disk_mid_command_is_one_line_exit_2(
    size: str, args: list[str], what: str, tmpfs, good_log: Path
):
    target = tmpfs(size) / "out"
    args = [str(good_log) if a == "LOG" else a for a in args]
    flag = ["-o", str(target)] if what == "-o" else ["--out", str(target)]
    proc = wmr(*args, *flag)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    # the line names the output (the folder, or the file of it that did not fit)
    assert f"{what} {target}" in last or f"{target}/" in last, last
    assert "no space left on the device" in last, last
    # nothing half-written: every file there is whole (no dot-name left, no cut PNG)
    folder = target if target.is_dir() else target.parent
    for f in folder.rglob("*"):
        assert not f.name.startswith(".") or f.name.endswith(("-wal", "-shm")), f
        if f.suffix == ".png":
            assert f.read_bytes().endswith(b"IEND\xaeB`\x82"), f


# ------------------------------------------------------------------ nothing half-written
@pytest.fixture(scope="module")
def long_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return made_log(tmp_path_factory, 60)


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGKILL], ids=["ctrl-c", "kill"])
def test_an_interrupted_recover_leaves_no_half_file_and_the_retry_works(
    how: signal.Signals, long_log: Path, tmp_path: Path
):
    fixed = tmp_path / "fixed.mcap"
    proc = subprocess.Popen([*WMR, "recover", str(long_log), "-o", str(fixed)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".fixed.mcap.*.new")):  # it is writing
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    proc.send_signal(how)
    proc.communicate(timeout=120)
    assert proc.returncode == (130 if how == signal.SIGINT else -signal.SIGKILL)
    assert not fixed.exists()
    if how == signal.SIGINT:
        assert list(tmp_path.iterdir()) == []  # its dot-name removed too
    retry = wmr("recover", str(long_log), "-o", str(fixed))
    assert retry.returncode == 0, retry.stderr
    with long_log.open("rb") as f:
        stats = make_reader(f).get_summary().statistics  # type: ignore[union-attr]
    assert f" {stats.message_count} messages recovered" in retry.stdout  # every one


def test_model_and_layout_outputs_are_written_whole(tmp_path: Path):
    for args in (["model", "-o", str(tmp_path / "robot.xml")],
                 ["layout", "-o", str(tmp_path / "layout.json")]):  # fmt: skip
        assert main(args) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["layout.json", "robot.xml"]
    assert (tmp_path / "robot.xml").read_text().startswith("<mujoco")


def test_the_crafted_log_helpers_make_what_they_say(good_log: Path, tmp_path: Path):
    """The rewriter changes only what it is asked to (a log rewritten unchanged loads with
    the same rows), so the refusals above are about the crafted part."""
    from wmr_mujoco.recording import load

    same = rewrite_log(good_log, tmp_path / "same.mcap")
    a, b = load(good_log), load(same)
    assert a.rows.tobytes() == b.rows.tobytes() and a.metadata == b.metadata
    assert sys.getsizeof(a.rows) > 0
