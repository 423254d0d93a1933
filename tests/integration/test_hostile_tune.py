"""Hostile input to ``wmr tune`` (and the folders of ``batch`` and ``stress``): inputs
checked against each other, bounded studies, study databases that are not the study's
refused without a byte written, infeasible trials that say why.

Real Optuna studies in real SQLite files, on the analytic plant so that a study takes
seconds; the databases are crafted with ``sqlite3`` from real ones.
"""

from __future__ import annotations

import csv
import shutil
import sqlite3
import tracemalloc
from pathlib import Path
from typing import Any

import pytest
from sweep_helpers import db_rows
from tune_helpers import SMALL, StopAfter

from wmr_mujoco import cli
from wmr_mujoco.signals import WIDTH
from wmr_mujoco.sweep.tune import TuneOptions, make_study, run_tune
from wmr_mujoco.sweep.tune_report import validate

optuna = pytest.importorskip("optuna")

BASE = ["tune", "paper-uncertain", "--plant", "analytic", "--set", "sim.duration=2",
        "--over", "robot.m_c=15,45", "--trials", "2", "--batch", "2"]  # fmt: skip
K = ["--param", "controller.torque.K=uniform(0.05,0.2)"]


def small(out: Path, **kw: Any) -> TuneOptions:
    return TuneOptions(**{**SMALL, "out": out, "executor": "inline", "report": False, **kw})


def refused(argv: list[str], capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error: " in err, err
    for needle in needles:
        assert needle in err, err
    return err


# --------------------------------------------------------------------------- checked together
@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        ([*K, "--objective", "1.2.3*position_error_rms_m"],
         ["--objective 1.2.3*position_error_rms_m: weight '1.2.3' of position_error_rms_m is "
          "not a number"]),
        ([*K, "--objective", "1e308*position_error_rms_m+1e308*chattering_index"],
         ["the weights add up to more than a float holds"]),
        ([*K, "--param", "controller.torque.K.0=uniform(0.05,0.2)"],
         ["--param controller.torque.K.0=uniform(0.05,0.2): controller.torque.K.0 lies in or "
          "holds controller.torque.K"]),
        ([*K, "--over", "controller.torque.K.0=0.1,0.2"],
         ["--over controller.torque.K.0=0.1,0.2: controller.torque.K.0 overlaps "
          "controller.torque.K, tuned"]),
        (["--param", "controller.torque.K.1=uniform(0.05,0.2)", "--holdout",
          "controller.torque.K=[0.1,0.1]"],
         ["--holdout controller.torque.K=[0.1,0.1]: controller.torque.K overlaps "
          "controller.torque.K.1, tuned"]),
        (["--param", "controller.torque.K=choice(1,1)"],
         ["wmr tune: error: --param controller.torque.K=choice(1,1): value 1 is repeated"]),
        ([*K, "--over", "robot.I_c=10:20:1000", "--over", "robot.d=0.1:0.3:1000"],
         ["a study of 8,000,000 runs (2 trials x 2,000,000 plants + 4,000,000 validation runs), "
          "more than the limit of 100,000 runs of a study (raise it with --max-runs N)"]),
        ([*K, "--trials", "1000000000"],
         ["a study of 2,000,000,004 runs (1,000,000,000 trials x 2 plants + 4 validation runs)"]),
        ([*K, "--max-runs", "7"], ["a study of 8 runs (2 trials x 2 plants + 4 validation runs), "
                                   "more than the limit of 7 runs"]),
        ([*K, "--over", "disturbance.scale=0,1"],
         ["the default objective (tau_d_hat_relative_error + ", "plant {'robot.m_c': 15, "
          "'disturbance.scale': 0} has no disturbance; give an --objective without it"]),
    ],
)  # fmt: skip
def test_inputs_that_cannot_make_a_study_are_refused_before_anything_is_made(
    argv: list[str], needles: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    out = tmp_path / "study"
    refused([*BASE, *argv, "--out", str(out)], capsys, *needles)
    assert not out.exists()


def test_the_default_objective_on_a_scenario_without_a_disturbance_is_refused_not_infeasible(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    """It was "no trial was feasible", exit 1, after every run had run."""
    err = refused(["tune", "paper-nominal", *K, "--plant", "analytic", "--out",
                   str(tmp_path / "s")], capsys)  # fmt: skip
    assert err == (
        "wmr tune: error: the default objective (tau_d_hat_relative_error + "
        "10*position_error_rms_last10s_m + 10*chattering_index + 0.005*torque_peak_Nm): "
        "tau_d_hat_relative_error is relative to the tau_d RMS, and the scenario has no "
        "disturbance; give an --objective without it\n"
    )
    assert "--objective" not in err.split(":")[1]  # it names no flag the user did not type


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ('[study]\nscenario = "paper-uncertain"\nsampler = "tpee"\n',
         "study.sampler: 'tpee' is not a sampler; expected one of auto, tpe, nsga2, random "
         "(did you mean 'tpe'?)"),
        ('[study]\nscenario = "paper-uncertain"\nparams = ["controller.torque.K=uniform(1,2)"]'
         '\n[robot]\nm_c = 40.0\n',
         "[robot]: a study file holds only its [study] table; put scenario keys in the "
         "scenario file it names (study.scenario) or in study.sets"),
    ],
)  # fmt: skip
def test_a_study_files_typo_or_ignored_table_is_refused(
    body: str, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    study = tmp_path / "study.toml"
    study.write_text(body, encoding="utf-8")
    refused(["tune", str(study), "--out", str(tmp_path / "out")], capsys, f"{study}: {needle}")
    assert not (tmp_path / "out").exists()


def test_the_largest_seed_is_a_valid_bound_exactly(tmp_path: Path):
    top = 2**63 - 1
    study = make_study(small(tmp_path / "s", params=(f"sim.seed=int({top - 1},{top})",)))
    (space,) = study.spaces
    assert (space.low, space.high) == (top - 1, top)  # not 9223372036854775808.0
    outcome = run_tune(small(tmp_path / "s", params=(f"sim.seed=int({top - 1},{top})",),
                             trials=2, batch=2))  # fmt: skip
    assert outcome.exit_code == 0
    assert {r["seed"] for r in db_rows(tmp_path / "s")} <= {top - 1, top}


def test_a_batch_takes_the_largest_seed_as_an_integer(tmp_path: Path):
    top = 2**63 - 1
    out = tmp_path / "b"
    argv = ["batch", "paper-nominal", "--vary", f"sim.seed={top}:{top}:1", "--plant",
            "analytic", "--set", "sim.duration=0.2", "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    (row,) = db_rows(out)
    assert row["seed"] == top and row["sim.seed"] == top


# --------------------------------------------------------------------------- study databases
@pytest.fixture(scope="module")
def studies(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two finished studies of different definitions, and a batch and a stress run."""
    root = tmp_path_factory.mktemp("studies")
    a, b = root / "a", root / "b"
    assert cli.main([*BASE, *K, "--no-report", "--out", str(a)]) == 0
    assert cli.main([*BASE, "--param", "controller.torque.K_d=loguniform(0.5,5)", "--no-report",
                     "--out", str(b)]) == 0  # fmt: skip
    batch = root / "batch"
    assert cli.main(["batch", "paper-uncertain", "--vary", "robot.m_c=15,45", "--plant",
                     "analytic", "--set", "sim.duration=2", "--out", str(batch)]) == 0  # fmt: skip
    return {"a": a, "b": b, "batch": batch}


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _empty(db: Path, studies: dict[str, Path]) -> None:
    db.write_bytes(b"")


def _foreign(db: Path, studies: dict[str, Path]) -> None:
    db.unlink()
    with sqlite3.connect(db) as c:
        c.execute("CREATE TABLE accounts (id INTEGER PRIMARY KEY, owner TEXT)")
    c.close()


def _another_studys(db: Path, studies: dict[str, Path]) -> None:
    shutil.copy(studies["b"] / "study.db", db)


def _attributes_deleted(db: Path, studies: dict[str, Path]) -> None:
    with sqlite3.connect(db) as c:
        c.execute("DELETE FROM trial_user_attributes WHERE key IN ('worst', 'run_ids')")
    c.close()


def _renamed(db: Path, studies: dict[str, Path]) -> None:
    with sqlite3.connect(db) as c:
        c.execute("UPDATE studies SET study_name = 'someone-elses'")
    c.close()


@pytest.mark.parametrize(
    ("craft", "needle"),
    [
        (_empty, "empty file; expected the study.db of a wmr tune study"),
        (_foreign, "not an Optuna database (accounts); expected the study.db of a wmr tune"),
        (_another_studys, "the study of another definition than its folder's results.sqlite"),
        (_attributes_deleted, "trial 0 lacks its attributes run_ids, worst (edited?)"),
        (_renamed, "holds no wmr tune study (studies: ['someone-elses'])"),
    ],
    ids=["empty", "foreign", "another-study", "attributes-deleted", "renamed"],
)
def test_resume_refuses_a_study_db_that_is_not_the_studys_and_writes_nothing(
    craft: Any,
    needle: str,
    studies: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
):
    out = tmp_path / "a"
    shutil.copytree(studies["a"], out)
    craft(out / "study.db", studies)
    before = snapshot(out)
    refused([*BASE, *K, "--no-report", "--out", str(out), "--resume"], capsys,
            f"wmr tune: error: {out / 'study.db'}: {needle}")  # fmt: skip
    assert snapshot(out) == before  # byte for byte, and no -wal, -shm or journal beside


@pytest.mark.parametrize(
    ("command", "folder", "needle"),
    [
        ([*BASE, *K, "--no-report"], "batch", "holds a wmr batch, not a wmr tune study"),
        (["batch", "paper-uncertain", "--vary", "robot.m_c=15,45", "--plant", "analytic",
          "--set", "sim.duration=2"], "a", "holds a wmr tune study, not a wmr batch"),
        (["stress", "--effects", "encoder", "--duration", "2"], "a",
         "holds a wmr tune study, not a wmr stress run"),
        (["stress", "--effects", "encoder", "--duration", "2"], "batch",
         "holds a wmr batch, not a wmr stress run"),
    ],
)  # fmt: skip
def test_resume_refuses_a_folder_of_another_kind(
    command: list[str],
    folder: str,
    needle: str,
    studies: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
):
    out = tmp_path / folder
    shutil.copytree(studies[folder], out)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    refused([*command, "--out", str(out), "--resume"], capsys, f"--resume: {out} {needle}")
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


# --------------------------------------------------------------------------- what was done
def test_an_infeasible_trial_says_why(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "s"
    argv = [*BASE, *K, "--set", "sim.max_position_error=1e-6", "--no-report", "--out", str(out)]
    assert cli.main(argv) == 1  # no trial feasible
    with (out / "history.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2
    for r in rows:
        assert r["feasible"] == "0"
        assert r["infeasible"].startswith(
            "diverged on 2 of 2 plants; plant 0 (m_c=15): diverged at 0.001 s: position error "
        ), r["infeasible"]
        assert "exceeds sim.max_position_error = 1e-06 m" in r["infeasible"]
    study = optuna.load_study(study_name="wmr-tune", storage=f"sqlite:///{out / 'study.db'}")
    assert all(t.user_attrs["infeasible"].startswith("diverged on 2") for t in study.trials)


def test_a_trial_that_is_not_a_valid_scenario_says_why(tmp_path: Path):
    outcome = run_tune(
        small(tmp_path / "s", params=("sim.dt=uniform(0.0005,0.001)",), trials=3, batch=3)
    )
    assert [t.feasible for t in outcome.trials] == [True, False, False]
    for t in outcome.trials[1:]:
        assert t.infeasible.startswith("not a valid scenario: trial ")
        assert "sim.control_dt" in t.infeasible


def test_an_interrupted_study_counts_the_runs_it_recorded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    """It said "ran 0 runs" (or the runs of whole rounds only) while it kept more."""
    cut = tmp_path / "cut"
    first = run_tune(small(cut, trials=10, batch=3, seed=4, echo=True),
                     job=StopAfter(7, tmp_path / "count"))  # fmt: skip
    assert first.exit_code == 130
    assert first.ran == len(db_rows(cut)) == 7  # three trials of two plants, one of the fourth
    assert "ran 7 runs" in capsys.readouterr().out


def test_validation_memory_does_not_grow_by_a_run_per_plant(tmp_path: Path):
    """The report's validation keeps the first plant's torques and one run at a time (it
    kept every run's rows: 1.4 GB at 200 plants): beyond that, a plant costs the last
    seconds of three signals that estimate.png draws, a fraction of a run's rows."""
    study = make_study(small(tmp_path / "s", over=("robot.m_c=15:45:16",)))
    run_bytes = round(study.base.sim.duration / study.base.sim.control_dt) * WIDTH * 8

    def peak(plants: int) -> int:
        tracemalloc.start()
        try:
            validate(study, {}, list(study.plants[:plants]), "scenario's gains")
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    peak(2)  # the first runs load what every run shares
    few, many = peak(4), peak(16)
    per_plant = (many - few) / 12
    assert per_plant < 0.25 * run_bytes, (few, many, run_bytes)
