"""POSIX manners: an inherited "ignore" of SIGINT and SIGHUP is kept, file names of any
bytes work in logs, stores and messages (the crash handler too), control characters are
escaped in everything printed, and a library's warning is a one-line note.

Real processes throughout: the signals are real signals to a running ``wmr run``, the file
names real names of arbitrary bytes on this file system.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hostile_helpers import WMR

#: A name that is not UTF-8, with a terminal escape in it: \xff cannot be decoded, and
#: ESC [2J would clear the screen were it printed raw.
ODD = os.fsdecode(b"odd\xff\x1b[2J")
ODD_SHOWN = "odd\\xff\\x1b[2J"


def wmr(*args: str, cwd: Path | None = None, **kw: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*WMR, *args], capture_output=True, text=True, cwd=cwd, timeout=300, check=False,
        errors="surrogateescape", **kw,
    )  # fmt: skip


def ignoring(*signums: signal.Signals) -> object:
    """A ``preexec_fn`` that starts the child ignoring ``signums``, as ``nohup`` (SIGHUP) or
    a shell's background job (SIGINT) does."""

    def start() -> None:
        for s in signums:
            signal.signal(s, signal.SIG_IGN)

    return start


@pytest.mark.parametrize("signum", [signal.SIGHUP, signal.SIGINT], ids=["nohup", "background"])
def test_a_signal_ignored_at_start_stays_ignored(signum: signal.Signals, tmp_path: Path):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [*WMR, "run", "paper-disturbance", "--set", "sim.duration=4", "--no-plots",
         "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=ignoring(signum),  # noqa: PLW1509 (the point of the test)
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not (out / "run.mcap").exists():  # it is running
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    for _ in range(3):
        proc.send_signal(signum)
        time.sleep(0.05)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is False and summary["duration_s"] == pytest.approx(4.0)


def test_file_names_of_any_bytes_work_in_logs_stores_and_messages(tmp_path: Path):
    scenario = tmp_path / f"{ODD}.toml"
    shown = wmr("scenarios", "--show", "paper-nominal")
    scenario.write_text(shown.stdout.split("\n", 1)[1])
    run = tmp_path / f"run-{ODD}"
    proc = wmr("run", str(scenario), "--set", "sim.duration=0.5", "--no-plots",
               "--out", str(run))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert f"outputs in {tmp_path}/run-{ODD_SHOWN}/" in proc.stdout
    assert "\x1b" not in proc.stdout + proc.stderr
    assert json.loads((run / "summary.json").read_text())["scenario"] == "odd\\xff\x1b[2J"
    log = run / "run.mcap"
    for args in (["plot", str(log), "--out", str(tmp_path / f"plots-{ODD}")],
                 ["recover", str(log), "-o", str(tmp_path / f"fixed-{ODD}.mcap")],
                 ["compare", str(tmp_path / f"fixed-{ODD}.mcap"),
                  "--out", str(tmp_path / f"cmp-{ODD}")]):  # fmt: skip
        proc = wmr(*args)
        assert proc.returncode == 0, proc.stderr
        assert "\x1b" not in proc.stdout + proc.stderr and ODD_SHOWN in proc.stdout
    batch = tmp_path / f"batch-{ODD}"
    proc = wmr("batch", str(scenario), "--vary", "robot.m_c=20,30", "--plant", "analytic",
               "--set", "sim.duration=0.5", "--save-logs", "--out", str(batch))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with sqlite3.connect(batch / "results.sqlite") as db:
        names = {r[0] for r in db.execute("SELECT scenario FROM runs")}
    db.close()
    assert names == {"odd\\xff\x1b[2J"}
    study = tmp_path / f"tune-{ODD}"
    proc = wmr("tune", str(scenario), "--param", "controller.torque.K=uniform(0.05,0.2)",
               "--objective", "position_error_rms_m", "--trials", "2", "--batch", "2",
               "--plant", "analytic", "--set", "sim.duration=2", "--out", str(study))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    # in a file the bytes that are not UTF-8 are escaped (a report is UTF-8 text)
    assert f"--out {tmp_path}/tune-odd\\xff\x1b[2J" in (study / "REPORT.md").read_text()


def test_the_crash_handler_writes_a_command_line_of_any_bytes(tmp_path: Path):
    code = (
        "import sys; from wmr_mujoco.cli import handler; "
        "handler.COMMANDS['scenarios'] = lambda args: {}['no such key']; "
        "sys.exit(handler.main())"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, "scenarios", "--show", ODD], capture_output=True,
        text=True, errors="surrogateescape", env={**os.environ, "TMPDIR": str(tmp_path)},
        timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 3, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert "internal error: KeyError" in line and "traceback in" in line
    (crash,) = tmp_path.glob("wmr-crash-*.txt")
    assert crash.read_text().startswith("wmr scenarios --show odd\\xff\x1b[2J\n")


def test_a_scenarios_terminal_escapes_are_printed_escaped(tmp_path: Path):
    shown = wmr("scenarios", "--show", "paper-nominal").stdout.split("\n", 1)[1]
    evil = tmp_path / "evil.toml"
    evil.write_text(
        shown.replace('description = "', 'description = "\\u001b]0;owned\\u0007\\u001b[2J', 1)
    )
    for args in (["scenarios", "--show", str(evil)],
                 ["run", str(evil), "--set", "sim.duration=0.2", "--no-plots",
                  "--out", str(tmp_path / "o")]):  # fmt: skip
        proc = wmr(*args)
        assert proc.returncode == 0, proc.stderr
        assert "\x1b" not in proc.stdout + proc.stderr and "\x07" not in proc.stdout
    assert "# evil: \\x1b]0;owned\\x07\\x1b[2J" in wmr("scenarios", "--show", str(evil)).stdout


def test_a_library_warning_is_a_one_line_note(tmp_path: Path):
    code = (
        "import sys, numpy as np; from wmr_mujoco.cli import handler; "
        "handler.COMMANDS['scenarios'] = lambda args: (np.mean([]), np.mean([]), 0)[2]; "
        "sys.exit(handler.main())"
    )
    proc = subprocess.run([sys.executable, "-c", code, "scenarios"], capture_output=True,
                          text=True, timeout=120, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    # each warning once, one line, no source path (numpy warns twice for each mean)
    assert proc.stderr == (
        "wmr scenarios: note: Mean of empty slice\n"
        "wmr scenarios: note: invalid value encountered in scalar divide\n"
    )


def test_a_study_whose_objective_is_zero_draws_its_history_without_a_warning(tmp_path: Path):
    proc = wmr("tune", "paper-disturbance", "--param", "controller.torque.K=uniform(0.05,0.2)",
               "--objective", "d_hat_final_m", "--set", "controller.kinematic.d_hat_law=fixed",
               "--trials", "2", "--batch", "2", "--plant", "analytic", "--set",
               "sim.duration=2", "--no-report", "--out", str(tmp_path / "t"))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr.lower() and "note:" not in proc.stderr
    assert (tmp_path / "t" / "history.png").stat().st_size > 0
