"""Tests of ``wmr batch``: specs, the validated plan, SQLite results, outputs, worker deaths,
Ctrl-C / SIGKILL of the main process and ``--resume``.

Every batch here runs the analytic plant for 2 s (a fraction of a second per run), so the
file runs in well under a minute on two cores.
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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from wmr_mujoco import batch, cli, runner, scenario
from wmr_mujoco.batch import TIMING_COLUMNS, parse_vary, plan_runs

FAST = ["--plant", "analytic", "--set", "sim.duration=2"]
GRID = ["--vary", "robot.m_c=15:45:3", "--vary", "robot.I_c=5.625,25.625"]


def wmr_batch(
    capsys: pytest.CaptureFixture[str], *argv: str, scn: str = "paper-uncertain"
) -> tuple[int, str, str]:
    """``wmr batch`` in this process: (exit code, stdout, stderr)."""
    rc = cli.main(["batch", scn, *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def db_rows(out: Path) -> list[dict[str, Any]]:
    """Every row of ``results.sqlite``, in plan order, read with a fresh connection."""
    conn = sqlite3.connect(out / "results.sqlite")
    try:
        cur = conn.execute("SELECT * FROM runs ORDER BY idx")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r, strict=True)) for r in cur]
    finally:
        conn.close()


def comparable(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without what measures the machine or the executor (timing, attempts, clock)."""
    drop = {*TIMING_COLUMNS, "attempts", "finished_utc"}
    return [{k: v for k, v in r.items() if k not in drop} for r in rows]


def base_scenario(*sets: str) -> scenario.Scenario:
    return scenario.load("paper-uncertain", ["sim.duration=2", "sim.plant=analytic", *sets])


# --------------------------------------------------------------------------- specs and plan
def test_grid_spec_includes_both_ends() -> None:
    assert parse_vary("robot.m_c=15:45:7").values == (15, 20, 25, 30, 35, 40, 45)
    assert parse_vary("robot.I_c=5.625:25.625:5").values == pytest.approx(
        (5.625, 10.625, 15.625, 20.625, 25.625), abs=1e-12
    )
    assert parse_vary("sim.dt=0.001:0.002:3").values == pytest.approx((0.001, 0.0015, 0.002))
    assert parse_vary("robot.m_c=30:30:1").values == (30,)


def test_list_spec_keeps_toml_types() -> None:
    assert parse_vary("controller.type=asmc,smc").values == ("asmc", "smc")
    assert parse_vary("robot.m_c=30, 45.5").values == (30, 45.5)
    assert parse_vary("controller.torque.K=[1,2],[3,4]").values == ([1, 2], [3, 4])
    assert parse_vary("controller.type=asmc").values == ("asmc",)


def test_monte_carlo_spec() -> None:
    s = parse_vary("robot.m_c = uniform(20, 40)")
    assert (s.key, s.kind, s.params, s.monte_carlo) == ("robot.m_c", "uniform", (20.0, 40.0), True)
    s = parse_vary("robot.I_c=normal(15.625,2.5)")
    assert (s.kind, s.params) == ("normal", (15.625, 2.5))


def test_grid_cross_product_in_vary_order_with_canonical_values() -> None:
    specs = [parse_vary("robot.m_c=15:45:3"), parse_vary("robot.I_c=5.625,25.625")]
    plans = plan_runs(base_scenario(), specs, samples=None, seed=0)
    got = [(p.overrides["robot.m_c"], p.overrides["robot.I_c"]) for p in plans]
    # The last key varies fastest; the integer grid 15:45:3 becomes floats (robot.m_c is a
    # float key), so 15 and 15.0 name the same run.
    assert got == [(15.0, 5.625), (15.0, 25.625), (30.0, 5.625), (30.0, 25.625),
                   (45.0, 5.625), (45.0, 25.625)]  # fmt: skip
    assert all(isinstance(m, float) for m, _ in got)
    assert [p.index for p in plans] == list(range(6))
    assert len({p.run_id for p in plans}) == 6
    assert len({p.seed for p in plans}) == 6
    again = plan_runs(base_scenario(), specs, samples=None, seed=0)
    assert again == plans


def test_run_id_and_seed_are_hashes_of_the_overrides() -> None:
    a = {"robot.m_c": 30.0, "robot.I_c": 15.625}
    b = {"robot.I_c": 15.625, "robot.m_c": 30.0}
    assert batch.run_id(a) == batch.run_id(b)
    assert batch.run_id(a) != batch.run_id({**a, "robot.m_c": 30.5})
    assert batch.run_seed(0, a) == batch.run_seed(0, b)
    assert batch.run_seed(0, a) != batch.run_seed(1, a)
    assert 0 <= batch.run_seed(7, a) < 2**31
    # The batch seed changes each run's sim.seed, not which run it is.
    p0 = plan_runs(base_scenario(), [parse_vary("robot.m_c=30,40")], samples=None, seed=0)
    p1 = plan_runs(base_scenario(), [parse_vary("robot.m_c=30,40")], samples=None, seed=1)
    assert [p.run_id for p in p0] == [p.run_id for p in p1]
    assert all(x.seed != y.seed for x, y in zip(p0, p1, strict=True))


def test_varied_sim_seed_is_the_run_seed() -> None:
    plans = plan_runs(base_scenario(), [parse_vary("sim.seed=3:7:3")], samples=None, seed=11)
    assert [p.seed for p in plans] == [3, 5, 7]


def test_monte_carlo_samples_come_from_default_rng_of_the_batch_seed() -> None:
    specs = [parse_vary("robot.m_c=uniform(20,40)"), parse_vary("robot.I_c=normal(15,2)")]
    plans = plan_runs(base_scenario(), specs, samples=5, seed=3)
    rng = np.random.default_rng(3)
    m_c, i_c = rng.uniform(20, 40, 5), rng.normal(15, 2, 5)  # key by key, in --vary order
    assert [p.overrides["robot.m_c"] for p in plans] == m_c.tolist()
    assert [p.overrides["robot.I_c"] for p in plans] == i_c.tolist()
    other = plan_runs(base_scenario(), specs, samples=5, seed=4)
    assert all(a.overrides != b.overrides for a, b in zip(plans, other, strict=True))


def test_grid_times_monte_carlo_reuses_the_same_samples() -> None:
    specs = [parse_vary("controller.type=asmc,smc"), parse_vary("robot.m_c=uniform(20,40)")]
    plans = plan_runs(base_scenario(), specs, samples=3, seed=0)
    assert [p.overrides["controller.type"] for p in plans] == ["asmc"] * 3 + ["smc"] * 3
    draws = np.random.default_rng(0).uniform(20, 40, 3).tolist()
    assert [p.overrides["robot.m_c"] for p in plans] == draws + draws


def test_any_scenario_key_can_be_varied(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    specs = [
        parse_vary("controller.nominal.m_c=35"),
        parse_vary("controller.torque.K=[5,5]"),
        parse_vary("controller.kinematic.k1=1:3:2"),
        parse_vary("disturbance.scale=0,2"),
        parse_vary("disturbance.terms.0.omega=[3,3]"),
        parse_vary("sim.dt=0.0005,0.001"),
        parse_vary("controller.type=smc_boundary"),
    ]
    plans = plan_runs(base_scenario(), specs, samples=None, seed=0)
    assert len(plans) == 2**3
    # Each value reaches the resolved scenario of its run.
    p = plans[-1]
    scn = base_scenario().with_overrides(p.overrides)
    assert scn.controller.nominal.m_c == 35.0
    assert scn.controller.torque.K == (5.0, 5.0)
    assert scn.controller.kinematic.k1 == 3.0
    assert scn.disturbance_scale == 2.0
    assert scn.disturbance_terms[0]["omega"] == [3.0, 3.0]
    assert scn.sim.dt == 0.001
    assert scn.controller.type == "smc_boundary"
    # And the plant feels them: without the disturbance the estimate's error is smaller.
    out = tmp_path / "b"
    rc, _, _ = wmr_batch(capsys, "--vary", "disturbance.scale=0,1", *FAST, "--out", str(out))
    assert rc == 0
    calm, disturbed = db_rows(out)
    assert (
        calm["tau_d_hat_error_rms_last10s_Nm_right"]
        < disturbed["tau_d_hat_error_rms_last10s_Nm_right"]
    )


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
    ([], "at least one --vary"),
    (["--vary", "robot.m_c=30,40", "--workers", "0"], "--workers 0: must be >= 1"),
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
    wmr = Path(sys.executable).parent / "wmr"
    proc = subprocess.run(
        [str(wmr), "batch", "paper-uncertain", "--vary", "robot.m_c=1:2:0", *FAST],
        capture_output=True, text=True, timeout=60, cwd=tmp_path, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip() == "wmr batch: error: --vary robot.m_c=1:2:0: N must be >= 1, got 0"
    assert not (tmp_path / "batches").exists()


# --------------------------------------------------------------------------- a whole batch
def test_batch_rows_equal_single_runs_and_outputs_are_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b"
    rc, stdout, _ = wmr_batch(capsys, *GRID, *FAST, "--workers", "2", "--out", str(out))
    assert rc == 0
    assert "6/6 runs recorded (6 ok, 0 diverged, 0 error)" in stdout
    rows = db_rows(out)
    plans = plan_runs(
        base_scenario(),
        [parse_vary("robot.m_c=15:45:3"), parse_vary("robot.I_c=5.625,25.625")],
        samples=None, seed=0,
    )  # fmt: skip
    assert [r["run_id"] for r in rows] == [p.run_id for p in plans]
    assert {r["status"] for r in rows} == {"ok"}
    # Known truth: each row is exactly what a single run of the same scenario gives.
    for i in (0, 5):
        p, r = plans[i], rows[i]
        scn = base_scenario().with_overrides({**p.overrides, "sim.seed": p.seed})
        want = batch.flatten_summary(runner.run(scn).summary)
        assert (r["robot.m_c"], r["robot.I_c"], r["seed"]) == (
            p.overrides["robot.m_c"], p.overrides["robot.I_c"], p.seed,
        )  # fmt: skip
        for col in batch.METRIC_COLUMNS:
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
    assert pngs == [
        "heatmap_chattering_index.png",
        "heatmap_position_error_rms_last10s_m.png",
        "heatmap_tau_d_hat_error_rms_last10s_Nm.png",
        "heatmap_torque_peak_Nm.png",
    ]
    for p in (out / "plots").iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # One worker gives the same rows (timing aside).
    out1 = tmp_path / "one"
    rc, _, _ = wmr_batch(capsys, *GRID, *FAST, "--workers", "1", "--out", str(out1))
    assert rc == 0
    assert comparable(db_rows(out1)) == comparable(rows)


def test_failing_run_is_recorded_and_the_batch_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    plans = plan_runs(base_scenario(), [parse_vary("robot.m_c=20,30,40")], samples=None, seed=0)
    monkeypatch.setenv(batch.RAISE_ENV, plans[1].run_id)  # raises inside that run
    out = tmp_path / "b"
    vary = ["--vary", "robot.m_c=20,30,40"]
    rc, stdout, _ = wmr_batch(capsys, *vary, *FAST, "--workers", "2", "--out", str(out))
    assert rc == 1  # the batch completed, but a run could not produce a result
    rows = db_rows(out)
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    assert (
        rows[1]["error"] == f"RuntimeError: {batch.RAISE_ENV} asked run {plans[1].run_id} to fail"
    )
    assert rows[1]["position_error_rms_m"] is None
    assert rows[1]["attempts"] == 1  # an exception is a result, not a reason to retry
    assert "3/3 runs recorded (2 ok, 0 diverged, 1 error)" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["error_runs"] == [
        {"run_id": plans[1].run_id, "robot.m_c": 30.0, "error": rows[1]["error"]}
    ]


def test_diverged_run_is_a_result(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A divergence bound of 1 mm is crossed at once: the run diverges, the batch is fine.
    out = tmp_path / "b"
    vary = ["--vary", "sim.max_position_error=0.001,100"]
    rc, _, _ = wmr_batch(capsys, *vary, *FAST, "--out", str(out))
    assert rc == 0
    rows = db_rows(out)
    assert [r["status"] for r in rows] == ["diverged", "ok"]
    assert rows[0]["diverged"] == 1
    assert rows[0]["divergence_reason"]


def test_worker_death_is_retried(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    specs = [parse_vary("robot.m_c=20,30,40,50")]
    plans = plan_runs(base_scenario(), specs, samples=None, seed=0)
    victim = plans[1]
    monkeypatch.setenv(batch.DIE_ENV, f"{victim.run_id}:1")  # dies on its first attempt only
    out = tmp_path / "b"
    rc, _, _ = wmr_batch(capsys, "--vary", "robot.m_c=20,30,40,50", *FAST, "--workers", "2",
                         "--out", str(out))  # fmt: skip
    assert rc == 0
    rows = db_rows(out)
    assert [r["status"] for r in rows] == ["ok"] * 4
    attempts = {r["run_id"]: r["attempts"] for r in rows}
    assert attempts[victim.run_id] == 2
    # Nothing lost or changed: the same rows as an undisturbed batch.
    monkeypatch.delenv(batch.DIE_ENV)
    clean = tmp_path / "clean"
    rc, _, _ = wmr_batch(capsys, "--vary", "robot.m_c=20,30,40,50", *FAST, "--workers", "2",
                         "--out", str(clean))  # fmt: skip
    assert rc == 0
    assert comparable(rows) == comparable(db_rows(clean))


def test_run_that_always_kills_its_worker_is_recorded_as_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    plans = plan_runs(base_scenario(), [parse_vary("robot.m_c=20,30,40")], samples=None, seed=0)
    victim = plans[0]
    monkeypatch.setenv(batch.DIE_ENV, victim.run_id)
    out = tmp_path / "b"
    rc, _, _ = wmr_batch(capsys, "--vary", "robot.m_c=20,30,40", *FAST, "--workers", "2",
                         "--out", str(out))  # fmt: skip
    assert rc == 1
    rows = {r["run_id"]: r for r in db_rows(out)}
    assert rows[victim.run_id]["status"] == "error"
    assert rows[victim.run_id]["error"] == batch.WORKER_DIED
    # Once in the pool, then alone MAX_SOLO_DEATHS times; its neighbours are not blamed.
    assert rows[victim.run_id]["attempts"] == 1 + batch.MAX_SOLO_DEATHS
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


def test_default_out_never_overwrites(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        rc, _, _ = wmr_batch(capsys, "--vary", "robot.m_c=30", *FAST, "--workers", "1")
        assert rc == 0
    made = sorted(p.name for p in (tmp_path / "batches").iterdir())
    assert made == ["paper-uncertain-analytic-001", "paper-uncertain-analytic-002"]
    for name in made:
        assert len(db_rows(tmp_path / "batches" / name)) == 1


def test_line_and_scatter_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, _ = wmr_batch(capsys, "--vary", "robot.m_c=20,40", *FAST, "--out", str(tmp_path / "a"))
    assert rc == 0
    assert sorted(p.name for p in (tmp_path / "a" / "plots").iterdir()) == [
        f"line_{m}.png" for m in sorted(m for m, _, _ in batch.PLOT_METRICS)
    ]
    rc, _, _ = wmr_batch(capsys, "--vary", "robot.m_c=uniform(20,40)", "--vary",
                         "controller.type=asmc,smc", "--samples", "2", *FAST,
                         "--out", str(tmp_path / "b"))  # fmt: skip
    assert rc == 0
    assert sorted(p.name for p in (tmp_path / "b" / "plots").iterdir()) == [
        f"scatter_{m}.png" for m in sorted(m for m, _, _ in batch.PLOT_METRICS)
    ]


def test_save_logs_writes_one_mcap_per_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b"
    rc, _, _ = wmr_batch(capsys, "--vary", "robot.m_c=30,40", *FAST, "--out", str(out),
                         "--save-logs")  # fmt: skip
    assert rc == 0
    for r in db_rows(out):
        log = out / "logs" / r["run_id"] / "run.mcap"
        assert log.is_file()
        assert log.stat().st_size > 0


# --------------------------------------------------------------------------- Ctrl-C, SIGKILL
SLOW_RUNS = ["--vary", "robot.m_c=20:40:3", "--vary", "robot.I_c=10:20:4"]  # 12 runs


def start_batch(out: Path, *extra: str, duration: float = 6.0) -> subprocess.Popen[str]:
    """``wmr batch`` in its own session (so a group signal reaches its workers only)."""
    wmr = Path(sys.executable).parent / "wmr"
    argv = [str(wmr), "batch", "paper-uncertain", *SLOW_RUNS, "--plant", "analytic", "--set",
            f"sim.duration={duration}", "--workers", "2", "--out", str(out), *extra]  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k not in (batch.DIE_ENV, batch.RAISE_ENV)}
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env=env)  # fmt: skip


def wait_for_rows(out: Path, n: int, proc: subprocess.Popen[str], timeout: float = 60.0) -> int:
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


def kill_group(proc: subprocess.Popen[str]) -> None:
    """Leave nothing behind, whatever the test did."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)


def resume_and_check(out: Path, before: list[dict[str, Any]]) -> None:
    """``--resume`` runs exactly the runs that are missing and leaves the others alone."""
    proc = start_batch(out, "--resume")
    try:
        _, stderr = proc.communicate(timeout=120)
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


def test_ctrl_c_keeps_finished_runs_and_resume_completes(tmp_path: Path) -> None:
    out = tmp_path / "b"
    proc = start_batch(out)
    try:
        wait_for_rows(out, 3, proc)
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        _, stderr = proc.communicate(timeout=30)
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
    resume_and_check(out, before)


@pytest.mark.slow
def test_sigkill_of_the_main_process_keeps_finished_runs(tmp_path: Path) -> None:
    import psutil

    out = tmp_path / "b"
    proc = start_batch(out)
    try:
        wait_for_rows(out, 3, proc)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert children, "the pool has workers"
        os.kill(proc.pid, signal.SIGKILL)  # the main process only, no chance to clean up
        proc.wait(timeout=10)
        # Orphaned workers notice and exit instead of running on.
        _, alive = psutil.wait_procs(children, timeout=10)
        assert not alive, alive
    finally:
        kill_group(proc)
    before = db_rows(out)
    assert 3 <= len(before) < 12
    assert all(r["status"] == "ok" for r in before)
    resume_and_check(out, before)
