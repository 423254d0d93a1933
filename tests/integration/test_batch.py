"""Whole batches (``wmr batch`` and :func:`wmr_mujoco.sweep.run_batch`): the rows against
single runs, every output, executors in this process and on real worker processes, faults
injected through the ``faults`` fixture (a raising run, dying workers), Ctrl-C and SIGKILL
of the main process, and ``--resume``.

Most batches run the analytic plant for 2 s (a fraction of a second a run); the ones that
are interrupted run MuJoCo for 20 s, so that the signal lands mid-batch.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import signal
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from sweep_helpers import (
    FAST,
    FAST_SETS,
    SLOW,
    WMR,
    analytic_base,
    comparable,
    db_rows,
    kill_group,
    resume_and_check,
    start_batch,
    wait_for_rows,
)

from wmr_mujoco import cli, runner
from wmr_mujoco.sim.summary import TIMING_COLUMNS
from wmr_mujoco.sweep import BatchOptions, run_batch
from wmr_mujoco.sweep.executors import MAX_SOLO_DEATHS, WORKER_DIED
from wmr_mujoco.sweep.plan import parse_vary, plan_runs
from wmr_mujoco.sweep.report import PLOT_METRICS
from wmr_mujoco.sweep.store import METRIC_COLUMNS, flatten_summary

GRID = ["--vary", "robot.m_c=15:45:3", "--vary", "robot.I_c=5.625,25.625"]


def wmr_batch(
    capsys: pytest.CaptureFixture[str], *argv: str, scn: str = "paper-uncertain"
) -> tuple[int, str, str]:
    """``wmr batch`` in this process: (exit code, stdout, stderr)."""
    rc = cli.main(["batch", scn, *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def options(out: Path, *vary: str, **kw: Any) -> BatchOptions:
    """The library's options for a fast batch (analytic plant, 2 s) into ``out``."""
    kw.setdefault("plots", False)
    return BatchOptions(scenario="paper-uncertain", vary=vary, sets=FAST_SETS, out=out, **kw)


def plans_of(*vary: str) -> list[Any]:
    return plan_runs(analytic_base(), [parse_vary(v) for v in vary], samples=None, seed=0)


# --------------------------------------------------------------------------- bad input
BAD = [
    (["--vary", "robot.m_c"], "--vary robot.m_c: expected KEY=SPEC"),
    (["--vary", "robot.m_c="], "--vary robot.m_c=: empty spec"),
    (["--vary", "robot.m_c=1:2"], "--vary robot.m_c=1:2: expected START:STOP:N"),
    (["--vary", "robot.m_c=1:x:3"], "--vary robot.m_c=1:x:3: STOP: expected a number"),
    (["--vary", "robot.m_c=1:2:0"], "--vary robot.m_c=1:2:0: N must be >= 1"),
    (["--vary", "robot.m_c=1:2:2.5"], "--vary robot.m_c=1:2:2.5: N: expected a whole number"),
    (["--vary", "robot.m_c=1:2:1"], "--vary robot.m_c=1:2:1: START:STOP:1 cannot"),
    (["--vary", "robot.m_c=uniform(3,1)", "--samples", "2"],
     "--vary robot.m_c=uniform(3,1): uniform(A,B) needs B >= A"),
    (["--vary", "robot.m_c=uniform(1)", "--samples", "2"],
     "--vary robot.m_c=uniform(1): expected uniform(A,B)"),
    (["--vary", "robot.m_c=normal(30,-1)", "--samples", "2"],
     "--vary robot.m_c=normal(30,-1): normal(MU,SIGMA) needs SIGMA >= 0"),
    (["--vary", "robot.m_c=uniform(20,40)"],
     "--vary robot.m_c=uniform(20,40): a Monte-Carlo spec needs --samples N"),
    (["--vary", "robot.m_c=uniform(20,40)", "--samples", "0"], "--samples 0: must be >= 1"),
    (["--vary", "robot.m_c=20,40", "--samples", "3"], "--samples 3: no Monte-Carlo"),
    (["--vary", "robot.m_cc=20,40"],
     "--vary robot.m_cc=20,40: robot.m_cc: unknown key; did you mean 'robot.m_c'?"),
    (["--vary", "robot.m_c=-1,30"], "--vary robot.m_c=-1,30: robot.m_c: must be > 0"),
    (["--vary", "robot.m_c=30,30"], "--vary robot.m_c=30,30: value 30 is repeated"),
    (["--vary", "robot.m_c=30,40", "--vary", "robot.m_c=1,2"],
     "--vary robot.m_c=30,40: robot.m_c is varied twice"),
    (["--vary", "sim.seed=0:1:3"], "--vary sim.seed=0:1:3: sim.seed: expected an integer"),
    (["--vary", "robot.m_c=normal(5,20)", "--samples", "40"],
     "--vary robot.m_c=normal(5,20): sample "),
    (["--vary", "controller.type=asmc,42"], "--vary controller.type=asmc,42: controller.type"),
    (["--vary", "sim.dt=0.001,0.003"], "--vary sim.dt=0.001,0.003: "),
    (["--vary", "robot.m_c=30", "--vary", "robot.I_c=-1"], "--vary robot.I_c=-1: robot.I_c"),
    ([], "at least one --vary"),
    (["--vary", "robot.m_c=30,40", "--workers", "0"], "--workers 0: must be >= 1"),
    (["--vary", "robot.m_c=30,40", "--seed", "-1"], "--seed -1: must be >= 0"),
]  # fmt: skip


@pytest.mark.parametrize(("argv", "message"), BAD, ids=[" ".join(a) or "none" for a, _ in BAD])
def test_bad_input_exits_2_with_one_line_naming_the_spec(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b"
    rc, stdout, stderr = wmr_batch(capsys, *argv, *FAST, "--out", str(out))
    assert rc == 2, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("wmr batch: error: "), stderr
    assert message in lines[0]
    assert "Traceback" not in stderr + stdout
    assert not out.exists(), "nothing may be created before the whole plan is valid"


def test_bad_spec_from_the_console_script_has_no_traceback(tmp_path: Path) -> None:
    proc = subprocess.run(
        [str(WMR), "batch", "paper-uncertain", "--vary", "robot.m_c=1:2:0", *FAST],
        capture_output=True, text=True, timeout=120, cwd=tmp_path, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip() == "wmr batch: error: --vary robot.m_c=1:2:0: N must be >= 1, got 0"
    assert not (tmp_path / "batches").exists()


def test_engine_flag_is_gone(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        cli.main(["batch", "paper-uncertain", "--vary", "robot.m_c=30", "--engine", "pool"])
    assert exit_.value.code == 2
    assert "unrecognized arguments: --engine pool" in capsys.readouterr().err


# --------------------------------------------------------------------------- a whole batch
def test_batch_rows_equal_single_runs_and_outputs_are_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b"
    rc, stdout, stderr = wmr_batch(capsys, *GRID, *FAST, "--workers", "2", "--out", str(out))
    assert rc == 0
    assert f"6 runs, 0 already in {out}/results.sqlite, 6 to run on 2 local workers" in stderr
    assert "6/6 runs recorded (6 ok, 0 diverged, 0 error)" in stdout
    rows = db_rows(out)
    plans = plans_of("robot.m_c=15:45:3", "robot.I_c=5.625,25.625")
    assert [r["run_id"] for r in rows] == [p.run_id for p in plans]
    assert {r["status"] for r in rows} == {"ok"}
    # Known truth: each row is exactly what a single run of the same scenario gives.
    for i in (0, 5):
        p, r = plans[i], rows[i]
        scn = analytic_base().with_overrides({**p.overrides, "sim.seed": p.seed})
        want = flatten_summary(runner.run(scn).summary.as_json())
        assert (r["robot.m_c"], r["robot.I_c"], r["seed"]) == (
            p.overrides["robot.m_c"], p.overrides["robot.I_c"], p.seed,
        )  # fmt: skip
        for col in METRIC_COLUMNS:
            if col not in TIMING_COLUMNS:
                assert r[col] == want[col], col
    # The plant really saw the varied mass: different m_c, different torque peaks.
    assert len({r["torque_peak_Nm_right"] for r in rows}) == 6

    with (out / "results.csv").open(newline="") as f:
        table = list(csv.DictReader(f))
    header = list(table[0])
    assert header[:6] == ["run_id", "robot.m_c", "robot.I_c", "seed", "status", "error"]
    for col in ("velocity_error_rms_u", "torque_peak_Nm_right", "chattering_index_left"):
        assert col in header
    assert [t["run_id"] for t in table] == [r["run_id"] for r in rows]
    assert (
        float(table[3]["position_error_rms_last10s_m"]) == rows[3]["position_error_rms_last10s_m"]
    )

    summary = json.loads((out / "summary.json").read_text())
    assert summary["counts"] == {"ok": 6, "diverged": 0, "error": 0}
    assert summary["complete"] is True
    worst = max(rows, key=lambda r: r["position_error_rms_last10s_m"])
    assert summary["worst_run"]["run_id"] == worst["run_id"]
    stats = summary["metrics"]["torque_peak_Nm_right"]
    peaks = [r["torque_peak_Nm_right"] for r in rows]
    assert (stats["min"], stats["max"], stats["n"]) == (min(peaks), max(peaks), 6)
    assert stats["mean"] == pytest.approx(np.mean(peaks), rel=1e-12)
    assert stats["median"] == pytest.approx(np.median(peaks), rel=1e-12)

    pngs = sorted(p.name for p in (out / "plots").iterdir())
    assert pngs == [f"heatmap_{m}.png" for m in sorted(m for m, _, _ in PLOT_METRICS)]
    for p in (out / "plots").iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # One worker runs them in this process: the same rows (timing aside).
    out1 = tmp_path / "one"
    rc, _, stderr = wmr_batch(capsys, *GRID, *FAST, "--workers", "1", "--out", str(out1))
    assert rc == 0
    assert "6 to run in this process" in stderr
    assert comparable(db_rows(out1)) == comparable(rows)
    assert (out1 / "results.csv").read_text().splitlines()[0] == ",".join(header)


def test_library_api_returns_what_it_wrote(tmp_path: Path) -> None:
    opts = options(tmp_path / "b", "robot.m_c=20,40", executor="pool", plots=True)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.seed = 1  # type: ignore[misc]
    assert opts.vary == ("robot.m_c=20,40",) and opts.out == tmp_path / "b"
    outcome = run_batch(opts)
    assert (outcome.exit_code, outcome.out, outcome.ran) == (0, tmp_path / "b", 2)
    names = sorted(p.relative_to(outcome.out).as_posix() for p in outcome.files)
    assert names == sorted(["results.sqlite", "results.csv", "summary.json",
                            *(f"plots/line_{m}.png" for m, _, _ in PLOT_METRICS)])  # fmt: skip
    assert all(p.is_file() for p in outcome.files)
    assert outcome.summary == json.loads((outcome.out / "summary.json").read_text())
    # Nothing to run on a second call: resume records nothing, rewrites the outputs.
    again = run_batch(dataclasses.replace(opts, resume=True))
    assert (again.exit_code, again.ran) == (0, 0)


@pytest.mark.parametrize("executor", ["inline", "pool"])
def test_a_raising_run_is_an_error_row_and_the_batch_goes_on(
    executor: str, tmp_path: Path, faults: Any
) -> None:
    plans = plans_of("robot.m_c=20,30,40")
    opts = options(tmp_path / "b", "robot.m_c=20,30,40", workers=2, executor=executor)
    outcome = run_batch(opts, job=faults.raise_in(plans[1].run_id))
    assert outcome.exit_code == 1  # the batch completed, but a run could not produce a result
    rows = db_rows(outcome.out)
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    assert rows[1]["error"] == f"RuntimeError: injected fault in run {plans[1].run_id}"
    assert rows[1]["position_error_rms_m"] is None
    assert rows[1]["attempts"] == 1  # an exception is a result, not a reason to retry
    assert rows[0]["position_error_rms_m"] > 0 and rows[2]["position_error_rms_m"] > 0
    assert outcome.summary["error_runs"] == [
        {"run_id": plans[1].run_id, "robot.m_c": 30.0, "error": rows[1]["error"]}
    ]


def test_diverged_run_is_a_result(tmp_path: Path) -> None:
    # A divergence bound of 1 mm is crossed at once: the run diverges, the batch is fine.
    outcome = run_batch(options(tmp_path / "b", "sim.max_position_error=0.001,100"))
    assert outcome.exit_code == 0
    rows = db_rows(outcome.out)
    assert [r["status"] for r in rows] == ["diverged", "ok"]
    assert rows[0]["diverged"] == 1
    assert rows[0]["divergence_reason"]
    assert outcome.summary["diverged_runs"][0]["run_id"] == rows[0]["run_id"]


def test_a_dying_worker_costs_only_a_retry(tmp_path: Path, faults: Any) -> None:
    vary = "robot.m_c=20,30,40,50"
    victim = plans_of(vary)[1]
    opts = options(tmp_path / "b", vary, workers=2, executor="pool")
    outcome = run_batch(opts, job=faults.die_once(victim.run_id))
    assert outcome.exit_code == 0
    rows = db_rows(outcome.out)
    assert [r["status"] for r in rows] == ["ok"] * 4
    attempts = {r["run_id"]: r["attempts"] for r in rows}
    assert attempts[victim.run_id] == 2
    # Nothing lost or changed: the same rows as an undisturbed batch.
    clean = run_batch(dataclasses.replace(opts, out=tmp_path / "clean"))
    assert clean.exit_code == 0
    assert comparable(rows) == comparable(db_rows(clean.out))


def test_run_that_always_kills_its_worker_is_recorded_as_error(tmp_path: Path, faults: Any) -> None:
    victim = plans_of("robot.m_c=20,30,40")[0]
    opts = options(tmp_path / "b", "robot.m_c=20,30,40", workers=2, executor="pool")
    outcome = run_batch(opts, job=faults.die_always(victim.run_id))
    assert outcome.exit_code == 1
    rows = {r["run_id"]: r for r in db_rows(outcome.out)}
    assert rows[victim.run_id]["status"] == "error"
    assert rows[victim.run_id]["error"] == WORKER_DIED
    # Once in the pool, then alone MAX_SOLO_DEATHS times; its neighbours are not blamed.
    assert rows[victim.run_id]["attempts"] == 1 + MAX_SOLO_DEATHS
    assert [r["status"] for k, r in rows.items() if k != victim.run_id] == ["ok", "ok"]


# --------------------------------------------------------------------------- folders, resume
def test_out_folder_rules_and_resume_refuses_another_batch(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b"
    vary = ["--vary", "robot.m_c=30,40"]
    rc, _, _ = wmr_batch(capsys, *vary, *FAST, "--out", str(out))
    assert rc == 0
    before = db_rows(out)

    rc, _, err = wmr_batch(capsys, *vary, *FAST, "--out", str(out))
    assert rc == 2
    assert "holds a batch already" in err

    rc, _, err = wmr_batch(capsys, "--vary", "robot.m_c=30,50", *FAST, "--out", str(out),
                           "--resume")  # fmt: skip
    assert rc == 2
    assert "holds a different batch (differs in: vary)" in err
    rc, _, err = wmr_batch(capsys, *vary, *FAST, "--seed", "1", "--out", str(out), "--resume")
    assert rc == 2
    assert "differs in: seed" in err
    rc, _, err = wmr_batch(capsys, *vary, "--plant", "analytic", "--out", str(out), "--resume")
    assert rc == 2
    assert "differs in: scenario_toml" in err

    rc, _, err = wmr_batch(capsys, *vary, *FAST, "--out", str(out), "--resume")
    assert rc == 0
    assert "2 runs, 2 already in" in err and "0 to run" in err
    assert db_rows(out) == before

    rc, _, err = wmr_batch(capsys, *vary, *FAST, "--resume")
    assert rc == 2
    assert "--resume needs --out" in err
    rc, _, err = wmr_batch(capsys, *vary, *FAST, "--resume", "--out", str(tmp_path / "nope"))
    assert rc == 2
    assert "holds no results.sqlite" in err
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    rc, _, err = wmr_batch(capsys, *vary, *FAST, "--out", str(tmp_path / "full"))
    assert rc == 2
    assert "folder exists and is not empty" in err


def test_default_out_never_overwrites(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        assert run_batch(options(None, "robot.m_c=30")).exit_code == 0  # type: ignore[arg-type]
    made = sorted(p.name for p in (tmp_path / "batches").iterdir())
    assert made == ["paper-uncertain-analytic-001", "paper-uncertain-analytic-002"]
    for name in made:
        assert len(db_rows(tmp_path / "batches" / name)) == 1


def test_line_and_scatter_plots(tmp_path: Path) -> None:
    a = run_batch(options(tmp_path / "a", "robot.m_c=20,40", plots=True))
    assert sorted(p.name for p in (a.out / "plots").iterdir()) == [
        f"line_{m}.png" for m in sorted(m for m, _, _ in PLOT_METRICS)
    ]
    b = run_batch(options(tmp_path / "b", "robot.m_c=uniform(20,40)", "controller.type=asmc,smc",
                          samples=2, plots=True))  # fmt: skip
    assert sorted(p.name for p in (b.out / "plots").iterdir()) == [
        f"scatter_{m}.png" for m in sorted(m for m, _, _ in PLOT_METRICS)
    ]


def test_save_logs_writes_one_readable_mcap_per_run(tmp_path: Path) -> None:
    outcome = run_batch(options(tmp_path / "b", "robot.m_c=30,40", save_logs=True,
                                executor="pool"))  # fmt: skip
    assert outcome.exit_code == 0
    for r in db_rows(outcome.out):
        log = outcome.out / "logs" / r["run_id"] / "run.mcap"
        with log.open("rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            assert summary is not None and summary.statistics is not None
            assert summary.statistics.message_count > 1000  # 2 s at 1 ms, several topics
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert f"seed = {r['seed']}" in meta["scenario"]["toml"]
        assert f"m_c = {r['robot.m_c']}" in meta["scenario"]["toml"]


# --------------------------------------------------------------------------- Ctrl-C, SIGKILL
@pytest.mark.slow
@pytest.mark.parametrize("workers", ["2", "1"], ids=["pool", "inline"])
def test_ctrl_c_keeps_finished_runs_and_resume_completes(workers: str, tmp_path: Path) -> None:
    out = tmp_path / "b"
    proc = start_batch(out, *SLOW, "--workers", workers)
    try:
        wait_for_rows(out, 3, proc)
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        _, stderr = proc.communicate(timeout=60)
    finally:
        kill_group(proc)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert "--resume" in stderr
    before = db_rows(out)
    assert 3 <= len(before) < 12
    assert all(r["status"] == "ok" and r["position_error_rms_m"] is not None for r in before)
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["complete"], summary["runs_recorded"]) == (False, len(before))
    assert not (out / "plots").exists()  # figures are for a complete batch
    resume_and_check(out, before, "--workers", workers)
    assert len(list((out / "plots").iterdir())) == len(PLOT_METRICS)


@pytest.mark.slow
def test_sigkill_of_the_main_process_keeps_finished_runs(tmp_path: Path) -> None:
    import psutil

    out = tmp_path / "b"
    proc = start_batch(out, *SLOW, "--workers", "2")
    try:
        wait_for_rows(out, 3, proc)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert len(children) >= 2, "the pool has workers"
        os.kill(proc.pid, signal.SIGKILL)  # the main process only, no chance to clean up
        proc.wait(timeout=10)
        # Orphaned workers and the plotter notice and exit instead of running on.
        _, alive = psutil.wait_procs(children, timeout=15)
        assert not alive, alive
    finally:
        kill_group(proc)
    before = db_rows(out)
    assert 3 <= len(before) < 12
    assert all(r["status"] == "ok" for r in before)
    resume_and_check(out, before, "--workers", "2")
