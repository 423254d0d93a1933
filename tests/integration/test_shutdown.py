"""How a `wmr run` ends when it is told to stop, or its log writer dies.

Real processes, real signals: every test starts `wmr run` as a user would, interferes,
and checks the exit code, the one line on stderr and what is on disk: either nothing of
the run, or an indexed log and a summary that agree on the number of steps.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from wmr_mujoco.recording import load

WMR = [sys.executable, "-m", "wmr_mujoco.cli"]
STATE = "/wmr/step"


def start(out: Path, duration: float = 600.0) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*WMR, "run", "paper-disturbance", "--set", f"sim.duration={duration}", "--no-plots",
         "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def wait_for_log(out: Path, size: int = 300_000, timeout: float = 120.0) -> None:
    log = out / "run.mcap"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > size):
        time.sleep(0.05)
    assert log.exists(), "the run never started writing"


def indexed_steps(path: Path) -> int:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None, "the log is not indexed"
    by_id = {cid: ch.topic for cid, ch in summary.channels.items()}
    counts = {by_id[c]: n for c, n in summary.statistics.channel_message_counts.items()}
    return counts[STATE]


def summary_steps(out: Path) -> int:
    summary = json.loads((out / "summary.json").read_text())
    return round(summary["duration_s"] * 1000)


@pytest.mark.parametrize("signals", [2, 3], ids=["twice", "three-times"])
def test_ctrl_c_again_during_the_shutdown_loses_nothing(tmp_path: Path, signals: int) -> None:
    """A second and third Ctrl-C while the log is being closed: still exit 130, an indexed
    log, and a summary of exactly the steps the log holds."""
    out = tmp_path / "run"
    proc = start(out)
    wait_for_log(out)
    for _ in range(signals):
        proc.send_signal(signal.SIGINT)
        time.sleep(0.02)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert 0 < summary_steps(out) == indexed_steps(out / "run.mcap")


def test_ctrl_c_held_down_until_the_process_ends_loses_nothing(tmp_path: Path) -> None:
    """Ctrl-C every 3 ms until the process is gone (a key held down): the interrupts that
    land while the interpreter shuts down are ignored, not the default action (which
    ended such runs by SIGINT, exit -2, after they had written everything)."""
    out = tmp_path / "run"
    proc = start(out)
    wait_for_log(out)
    while proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGINT)
        time.sleep(0.003)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert 0 < summary_steps(out) == indexed_steps(out / "run.mcap")


def test_sigterm_after_ctrl_c_loses_nothing(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = start(out)
    wait_for_log(out)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert summary_steps(out) == indexed_steps(out / "run.mcap") > 0


@pytest.mark.parametrize("delay", [0.3, 0.6, 0.9, 1.5, 2.5])
def test_an_interrupt_at_any_moment_of_the_start_leaves_nothing_or_a_whole_run(
    tmp_path: Path, delay: float
) -> None:
    """Ctrl-C during the start (imports, validation, model build, writer start, loading the
    compiled loop): either the folder holds no run, or a valid log and its summary.

    (In the first tenth of a second or so, more on a loaded machine, the Python interpreter
    is starting and importing wmr's handler: a Ctrl-C then is Python's own
    KeyboardInterrupt, ending the process by SIGINT before any of the run exists.)"""
    out = tmp_path / "run"
    proc = start(out)  # 600 s: never over before the signal, however fast the machine
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    if proc.returncode == -signal.SIGINT and "wmr run:" not in stderr:
        # Python was still importing wmr's handler (a loaded machine): its own ending.
        assert not out.exists(), sorted(p.name for p in out.iterdir())
        return
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    log, summary = out / "run.mcap", out / "summary.json"
    if log.exists() or summary.exists():
        assert log.exists() and summary.exists(), sorted(p.name for p in out.iterdir())
        assert summary_steps(out) == indexed_steps(log)


def writer_pid(parent: int) -> int | None:
    """The pid of the log writer process the run started (a child running _mcap_writer)."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if int(stat[1]) == parent and b"_mcap_writer" in cmdline:
            return int(entry.name)
    return None


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the writer process through /proc")
def test_a_dying_log_writer_ends_the_run_with_one_line_a_recoverable_log_and_a_summary(
    tmp_path: Path,
) -> None:
    out = tmp_path / "run"
    proc = start(out)
    wait_for_log(out)
    pid = writer_pid(proc.pid)
    assert pid is not None, "no writer process"
    os.kill(pid, signal.SIGKILL)
    _, stderr = proc.communicate(timeout=120)
    lines = [line for line in stderr.splitlines() if line.startswith("wmr run")]
    assert proc.returncode == 3, stderr
    assert len(lines) == 1 and "log writer" in lines[0], stderr
    assert "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and "log writer" in summary["log_error"]
    # The log is cut where the writer died: `wmr recover` makes an indexed copy of it.
    fixed = tmp_path / "fixed.mcap"
    done = subprocess.run(
        [*WMR, "recover", str(out / "run.mcap"), "-o", str(fixed)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    recovered = indexed_steps(fixed)
    assert 0 < recovered <= summary_steps(out)
    assert len(load(fixed).signals()["t"]) == recovered
