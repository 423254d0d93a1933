"""Plugins are untrusted input: a controller plugin that misbehaves ends its run, never the
testbed.

A plugin distribution whose entry points misbehave on purpose (``hostile_helpers``) is
really installed with pip and chosen by name in real ``wmr`` processes: a failure during a
run ends that run as failed (exit 1, one line naming the plugin and the step, the steps
before it kept in the log and the summary); a plugin that cannot be loaded or built is
refused (exit 2, one line naming it, nothing written); a batch records a failing run as
``error`` with its reason and runs the others.
"""

from __future__ import annotations

import csv
import json
import os
import sqlite3
import subprocess
from pathlib import Path

import pytest
from hostile_helpers import FAIL_AT, WMR, install_hostile_plugin
from mcap.reader import make_reader


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The environment of a process that has the hostile plugin installed."""
    site = install_hostile_plugin(
        tmp_path_factory.mktemp("hostile_src"), tmp_path_factory.mktemp("hostile_site")
    )
    return {**os.environ, "PYTHONPATH": str(site)}


def wmr(env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*WMR, *args], capture_output=True, text=True, env=env, timeout=300, check=False
    )


def step_messages(log: Path) -> int:
    with log.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    ids = [c for c, ch in summary.channels.items() if ch.topic == "/wmr/step"]
    return sum(summary.statistics.channel_message_counts.get(c, 0) for c in ids)


BROKE = "its step function raised ValueError: the compiled plugin broke"

RUN = ["run", "paper-nominal", "--set", "sim.duration=0.5", "--no-plots"]


@pytest.mark.parametrize(
    ("plugin", "duration", "step", "why"),
    [
        ("raises", 0.5, FAIL_AT, "compute() raised RuntimeError: the plugin broke"),
        ("none", 0.5, FAIL_AT, "compute() returned None, not a ControlOutput"),
        ("scalar", 0.5, FAIL_AT, "compute() returned a float 3.0, not a ControlOutput"),
        ("string", 0.5, FAIL_AT, "compute() returned a str 'tau', not a ControlOutput"),
        ("three", 0.5, FAIL_AT, "tau has 3 entries, not 2"),
        ("nan_tau", 0.5, FAIL_AT, "tau is not finite: (nan, 0.0)"),
        ("nan_error", 0.5, FAIL_AT, "e is not finite: (nan, 0.0, 0.0)"),
        ("exits", 0.5, FAIL_AT, "compute() called sys.exit(0)"),
        ("bad_reset", 0.5, 0, "reset() raised RuntimeError: no reset today"),
        # compiled plugins: 0.5 s steps interpreted (a short run), 7 s compiled, one line
        ("c_raises", 0.5, FAIL_AT, BROKE),
        ("c_raises", 7.0, FAIL_AT, BROKE),
        ("c_three", 7.0, 0, "its step function's output: tau has 3 entries, not 2"),
        ("c_state", 0.5, 0, "its step function returned a state a tuple (0.0, 1.0), not a CState"),
        ("c_python", 7.0, 0, "its step function does not compile with the step loop "
                             "(UnsupportedBytecodeError: Use of unsupported opcode (IMPORT_NAME)"),
    ],
)  # fmt: skip
def test_a_plugin_failing_mid_run_ends_it_as_failed_keeping_the_steps_before(
    plugin: str,
    duration: float,
    step: int,
    why: str,
    plugin_env: dict[str, str],
    tmp_path: Path,
) -> None:
    out = tmp_path / "run"
    proc = wmr(plugin_env, "run", "paper-nominal", "--set", f"sim.duration={duration}",
               "--no-plots", "--set", f"controller.type={plugin}", "--out", str(out))  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    (line,) = proc.stderr.strip().splitlines()
    head = f"controller plugin {plugin!r} failed at control step {step} (t = {step * 1e-3:.6g} s)"
    assert line.startswith(f"wmr run: {head}: {why}"), line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] is True and summary["interrupted"] is False
    assert summary["plugin_failure"].startswith(f"{head}: {why}")
    assert summary["duration_s"] == pytest.approx(step * 1e-3)
    assert step_messages(out / "run.mcap") == step  # the log is whole and indexed
    assert "FAILED: controller plugin" in proc.stdout


@pytest.mark.parametrize(
    ("plugin", "why"),
    [
        ("missing", "(entry point wmr_no_such_module:make) cannot be loaded: its import raised "
                    "ModuleNotFoundError: No module named 'wmr_no_such_module'"),
        ("factory_raises", "its factory raised ValueError: cannot build"),
        ("factory_none", "its factory returned None, not a controller"),
        ("factory_exits", "its factory called sys.exit(3)"),
    ],
)  # fmt: skip
def test_a_plugin_that_cannot_be_loaded_or_built_is_refused_naming_it(
    plugin: str, why: str, plugin_env: dict[str, str], tmp_path: Path
):
    proc = wmr(plugin_env, *RUN, "--set", f"controller.type={plugin}",
               "--out", str(tmp_path / "run"))  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith(f"wmr run: error: controller.type: plugin {plugin!r}")
    assert why in line, line
    assert list(tmp_path.iterdir()) == []  # nothing written, no folder left behind


def test_a_batch_records_failing_plugins_as_errors_and_runs_the_others(
    plugin_env: dict[str, str], tmp_path: Path
):
    out = tmp_path / "batch"
    proc = wmr(plugin_env, "batch", "paper-nominal", "--vary",
               "controller.type=good,raises,exits,none,asmc", "--plant", "analytic",
               "--set", "sim.duration=0.5", "--workers", "2", "--out", str(out))  # fmt: skip
    assert proc.returncode == 1, proc.stderr  # completed, with runs in error
    assert "Traceback" not in proc.stderr
    with sqlite3.connect(out / "results.sqlite") as db:
        rows = db.execute(
            'SELECT "controller.type", status, error, duration_s FROM runs ORDER BY idx'
        ).fetchall()
    db.close()
    assert [r[:2] for r in rows] == [("good", "ok"), ("raises", "error"), ("exits", "error"),
                                     ("none", "error"), ("asmc", "ok")]  # fmt: skip
    for name, status, error, duration in rows:
        if status == "error":
            assert error.startswith(f"controller plugin {name!r} failed at control step 5")
            assert duration == pytest.approx(FAIL_AT * 1e-3)  # the steps it ran
        else:
            assert error is None and duration == pytest.approx(0.5)


def test_a_batch_over_a_plugin_that_cannot_load_is_refused_before_it_starts(
    plugin_env: dict[str, str], tmp_path: Path
):
    proc = wmr(plugin_env, "batch", "paper-nominal", "--vary", "controller.type=asmc,missing",
               "--out", str(tmp_path / "b"))  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert "plugin 'missing' (entry point wmr_no_such_module:make) cannot be loaded" in line
    assert list(tmp_path.iterdir()) == []


def test_a_study_over_a_failing_plugin_records_why_each_trial_is_infeasible(
    plugin_env: dict[str, str], tmp_path: Path
):
    out = tmp_path / "study"
    proc = wmr(plugin_env, "tune", "paper-disturbance", "--set", "controller.type=raises",
               "--set", "controller.options={gain = 30.0}", "--param",
               "controller.options.gain=uniform(10,50)", "--objective", "position_error_rms_m",
               "--plant", "analytic", "--set", "sim.duration=0.5", "--trials", "2", "--batch",
               "2", "--no-report", "--out", str(out))  # fmt: skip
    assert proc.returncode == 1, proc.stderr  # no trial feasible: every run failed
    assert "Traceback" not in proc.stderr
    with (out / "history.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2
    for r in rows:
        assert r["infeasible"].startswith(
            "error on 1 of 1 plants; plant 0 (scenario): controller plugin 'raises' failed at "
            "control step 5"
        ), r["infeasible"]
