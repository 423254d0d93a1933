"""``wmr tune``: Optuna studies on the batch engine, checked against known truth.

A constructed case with a known optimum is recovered; an interrupted study resumed gives
the same trials as one that ran through, and no trial twice; bad input is one line and
exit 2 with nothing run; a stored trial's row is what ``wmr run`` gives with its keys; a
study on a real Dask cluster stores rows that the local pool reproduces.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from sweep_helpers import comparable, db_rows
from tune_helpers import CONSTANT_TOML, SMALL, TRUE_TAU_D, StopAfter

from wmr_mujoco import cli, config
from wmr_mujoco.sim.summary import TIMING_COLUMNS
from wmr_mujoco.sweep import RunPlan, RunResult
from wmr_mujoco.sweep.executors import execute_pool
from wmr_mujoco.sweep.space import parse_objective, parse_param, parse_set_spec, plants_over
from wmr_mujoco.sweep.store import METRIC_COLUMNS, flatten_summary
from wmr_mujoco.sweep.tune import TUNE_JOB, TuneOptions, make_study, run_tune

optuna = pytest.importorskip("optuna")


def small(out: Path, **kw: Any) -> TuneOptions:
    return TuneOptions(**{**SMALL, "out": out, "executor": "inline", "report": False, **kw})


def trial_params(out: Path) -> dict[int, dict[str, Any]]:
    """Every COMPLETE trial of ``out/study.db``: number -> params."""
    study = optuna.load_study(study_name="wmr-tune", storage=f"sqlite:///{out / 'study.db'}")
    done = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    return {t.number: t.params for t in done}


# --------------------------------------------------------------------------- parsing
def test_spaces_sets_and_objectives_parse_as_written() -> None:
    sp = parse_param("controller.torque.K_d=loguniform(1e-3, 2)")
    assert (sp.key, sp.kind, sp.low, sp.high) == ("controller.torque.K_d", "loguniform", 1e-3, 2.0)
    assert parse_param("sim.seed=int(0,5)").kind == "int"
    assert parse_param("controller.type=choice(asmc,smc)").choices == ("asmc", "smc")
    joint = parse_set_spec("robot.m_c,robot.I_c=[15,5.625],[45,25.625]")
    assert joint.keys == ("robot.m_c", "robot.I_c")
    plants = plants_over([joint, parse_set_spec("robot.d=0.2,0.3")])
    assert plants == [
        {"robot.m_c": 15, "robot.I_c": 5.625, "robot.d": 0.2},
        {"robot.m_c": 15, "robot.I_c": 5.625, "robot.d": 0.3},
        {"robot.m_c": 45, "robot.I_c": 25.625, "robot.d": 0.2},
        {"robot.m_c": 45, "robot.I_c": 25.625, "robot.d": 0.3},
    ]
    obj = parse_objective("tau_d_hat_relative_error + 10*chattering_index")
    assert obj.terms == ((1.0, "tau_d_hat_relative_error"), (10.0, "chattering_index"))
    assert obj.value({"tau_d_hat_relative_error": 0.5, "chattering_index": 0.02}) == 0.7


def test_a_pair_key_takes_the_sampled_value_on_both_entries(tmp_path: Path) -> None:
    study = make_study(small(tmp_path / "s"))
    (plan, *_) = study.plan(3, {"controller.torque.K_d": 0.25, "controller.torque.K": 0.5})
    assert plan.scenario.controller.torque.K_d == (0.25, 0.25)
    assert plan.overrides == {
        "robot.m_c": 15.0,
        "controller.torque.K_d": [0.25, 0.25],
        "controller.torque.K": [0.5, 0.5],
    }
    # The scenario's own gains (K_d = 2, K = 0.09) are outside K's space: no first trial.
    assert study.scenario_params() is None
    wide = make_study(small(tmp_path / "w", params=("controller.torque.K_d=loguniform(1,3)",)))
    assert wide.scenario_params() == {"controller.torque.K_d": 2.0}


# --------------------------------------------------------------------------- known optimum
def test_tuning_recovers_the_known_optimum_of_a_constructed_case(tmp_path: Path) -> None:
    """Constant tau_d = (4, -3) N m, a slow estimator: the estimate error RMS is
    |tau_d_hat(0) - tau_d| (worse wheel), so tau_d_hat(0) must come out at tau_d."""
    scenario = tmp_path / "constant.toml"
    scenario.write_text(CONSTANT_TOML, encoding="utf-8")
    outcome = run_tune(
        TuneOptions(
            scenario=scenario,
            params=(
                "controller.torque.tau_d_hat0.0=uniform(-10,10)",
                "controller.torque.tau_d_hat0.1=uniform(-10,10)",
            ),
            over=("robot.m_c=15,45",),
            objectives=("tau_d_hat_error_rms_last10s_Nm",),
            trials=40,
            seed=1,
            out=tmp_path / "study",
            executor="inline",
            report=False,
        )
    )
    assert outcome.exit_code == 0
    assert len(outcome.trials) == 40
    best = outcome.best
    assert best is not None
    got = (
        best.params["controller.torque.tau_d_hat0.0"],
        best.params["controller.torque.tau_d_hat0.1"],
    )
    # Tolerance: 0.6 N m of a 20 N m wide space, after 40 trials.
    assert got == pytest.approx(TRUE_TAU_D, abs=0.6)
    assert best.values[0] < 0.6
    # The best gains as a scenario that `wmr run` accepts, and gives the same numbers.
    best_toml = tmp_path / "study" / "best.toml"
    assert (
        cli.main(
            [
                "run",
                str(best_toml),
                "--set",
                "robot.m_c=15",
                "--out",
                str(tmp_path / "rerun"),
                "--no-plots",
            ]
        )
        == 0
    )
    summary = json.loads((tmp_path / "rerun" / "summary.json").read_text())
    row = next(r for r in db_rows(tmp_path / "study") if r["run_id"] == best.run_ids[0])
    assert summary["tau_d_hat_error_rms_last10s_Nm"] == [
        row["tau_d_hat_error_rms_last10s_Nm_right"],
        row["tau_d_hat_error_rms_last10s_Nm_left"],
    ]


# --------------------------------------------------------------------------- resume
def test_interrupted_study_resumes_without_duplicates_to_the_same_trials(tmp_path: Path) -> None:
    opts = {"trials": 10, "batch": 3, "seed": 4}
    through = run_tune(small(tmp_path / "through", **opts))
    assert through.exit_code == 0

    cut = tmp_path / "cut"
    # 7 runs: three trials of two plants, and one run of the fourth trial.
    first = run_tune(small(cut, **opts), job=StopAfter(7, tmp_path / "count"))
    assert first.exit_code == 130
    assert len(first.trials) == 3
    assert len(db_rows(cut)) == 7  # every finished run is kept, the 8th never ran
    resumed = run_tune(small(cut, resume=True, **opts))
    assert resumed.exit_code == 0
    assert resumed.ran == 20 - 7  # only what was missing

    done = trial_params(cut)
    assert sorted(done) == list(range(10))  # ten trials, each once
    assert done == trial_params(tmp_path / "through")  # as if never interrupted
    rows = db_rows(cut)
    assert len({r["run_id"] for r in rows}) == len(rows) == 20
    assert comparable(sorted(rows, key=lambda r: r["run_id"])) == comparable(
        sorted(db_rows(tmp_path / "through"), key=lambda r: r["run_id"])
    )
    # A finished study resumed with more trials goes on; with as many, it runs nothing.
    assert run_tune(small(cut, resume=True, **opts)).ran == 0
    assert run_tune(small(cut, resume=True, **{**opts, "trials": 12})).ran == 4
    assert sorted(trial_params(cut)) == list(range(12))


def test_ctrl_c_while_the_study_is_made_leaves_a_study_that_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A Ctrl-C that lands while ``study.db`` and ``results.sqlite`` are made (between the
    two, here) is delivered once both are whole: the study resumes and gives the trials of
    one that ran through. (Found by Ctrl-C at 1.8 and 2.2 s of a real ``wmr tune``: a
    folder with ``results.sqlite`` alone, or a ``study.db`` without its study, which
    ``--resume`` refused and a new study would not overwrite.)"""
    import os
    import signal

    from wmr_mujoco.sweep import tune as tune_mod

    opts = {"trials": 3, "batch": 3, "seed": 4}
    through = run_tune(small(tmp_path / "through", **opts))
    real = tune_mod.ResultStore.create

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C after the study, before the store
        return real(*args, **kwargs)

    monkeypatch.setattr(tune_mod.ResultStore, "create", interrupted)
    cut = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        run_tune(small(cut, **opts))
    monkeypatch.setattr(tune_mod.ResultStore, "create", real)
    assert sorted(p.name for p in cut.iterdir()) == ["results.sqlite", "study.db"]
    resumed = run_tune(small(cut, resume=True, **opts))
    assert resumed.exit_code == through.exit_code == 0
    assert trial_params(cut) == trial_params(tmp_path / "through")


def test_a_study_cut_short_while_it_is_made_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A study whose making fails half-way (here: after Optuna created its tables) leaves
    no ``study.db``, no half-made dot-file and no store: a new study into the folder
    starts."""
    real = optuna.Study.set_user_attr

    def broken(self: Any, key: str, value: Any) -> None:
        real(self, key, value)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(optuna.Study, "set_user_attr", broken)
    out = tmp_path / "study"
    with pytest.raises(OSError, match="No space left"):
        run_tune(small(out, trials=2))
    assert list(out.iterdir()) == []
    monkeypatch.setattr(optuna.Study, "set_user_attr", real)
    assert run_tune(small(out, trials=2)).exit_code == 0


# --------------------------------------------------------------------------- bad input
BASE = [
    "tune",
    "paper-uncertain",
    "--plant",
    "analytic",
    "--set",
    "sim.duration=3",
    "--over",
    "robot.m_c=15,45",
    "--trials",
    "2",
]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--param", "controller.torque.K_d=uniform(1,1)"], "empty space"),
        (["--param", "controller.torque.K_d=loguniform(5,1)"], "reversed space"),
        (["--param", "controller.torque.K_d=loguniform(0,1)"], "loguniform needs A > 0"),
        (["--param", "controller.torque.Kd=uniform(1,2)"], "did you mean 'controller.torque.K_d'"),
        (["--param", "controller.torque.K_d=uniform(-2,1)"], "value -2.0"),
        (["--param", "controller.torque.K_d=normal(1,2)"], "expected loguniform"),
        (
            ["--param", "controller.torque.K_d=uniform(1,2)", "--objective", "tracking_error"],
            "'tracking_error' is not a metric",
        ),
        (
            ["--param", "controller.torque.K_d=uniform(1,2)", "--objective=-1*chattering_index"],
            "weight of chattering_index must be > 0",
        ),
        (
            ["--param", "controller.torque.K_d=uniform(1,2)", "--over", "robot.I_c=1e9"],
            "--over robot.I_c=1e9",
        ),
        (
            [
                "--param",
                "controller.torque.K_d=uniform(1,2)",
                "--holdout",
                "robot.m_c,robot.I_c=[1]",
            ],
            "each value must be a list of 2",
        ),
        (["--param", "robot.m_c=uniform(10,20)"], "robot.m_c is also tuned"),
        (  # a held-out plant that is a tuning plant (BASE's --over): the optimiser saw it
            ["--param", "controller.torque.K_d=uniform(1,2)", "--holdout", "robot.m_c=20.0,45.0"],
            "--holdout robot.m_c=20.0,45.0: plant m_c=45 is the tuning plant m_c=45 "
            "(--over robot.m_c=15,45)",
        ),
        (  # within 1 % of one
            ["--param", "controller.torque.K_d=uniform(1,2)", "--holdout", "robot.m_c=45.2"],
            "plant m_c=45.2 lies within 1% (0.44%) of the tuning plant m_c=45",
        ),
        (["--param", "controller.torque.K_d=uniform(1,2)", "--trials", "0"], "--trials 0"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_is_created(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], expected: str
) -> None:
    out = tmp_path / "study"
    assert cli.main([*BASE, *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("wmr tune: error: "), err
    assert expected in err
    assert not out.exists()


def test_without_over_the_scenario_is_the_tuning_plant_a_holdout_may_not_repeat() -> None:
    params = ["controller.torque.K_d=uniform(1,2)"]
    with pytest.raises(config.ScenarioError, match=r"plant m_c=45 is the tuning plant scenario"):
        make_study(TuneOptions(scenario="paper-uncertain", params=params,
                               holdout=["robot.m_c=45.0"]))  # fmt: skip
    far = make_study(TuneOptions(scenario="paper-uncertain", params=params,
                                 holdout=["robot.m_c=45.5"]))  # fmt: skip
    assert far.holdout_plants == ({"robot.m_c": 45.5},)


def test_resume_with_another_studys_settings_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "study"
    argv = [*BASE, "--param", "controller.torque.K_d=loguniform(0.1,5)", "--no-report"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    before = db_rows(out)
    capsys.readouterr()
    other = [*BASE, "--param", "controller.torque.K_d=loguniform(0.2,5)", "--no-report"]
    assert cli.main([*other, "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds a different study (differs in: params)" in err
    assert db_rows(out) == before
    assert cli.main([*argv, "--out", str(out)]) == 2  # no --resume: refused, kept
    assert "holds a study already" in capsys.readouterr().err
    assert cli.main([*argv, "--out", str(out), "--resume", "--trials", "3"]) == 0
    assert len(trial_params(out)) == 3


def test_without_optuna_the_message_says_how_to_install(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "optuna", None)  # `import optuna` raises ImportError
    argv = [*BASE, "--param", "controller.torque.K_d=loguniform(0.1,5)"]
    assert cli.main([*argv, "--out", str(tmp_path / "s")]) == 2
    assert "pip install 'wmr-mujoco[tune]'" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


# --------------------------------------------------------------------------- outputs
def test_a_study_writes_its_outputs_and_a_report_with_the_claims(tmp_path: Path) -> None:
    out = tmp_path / "study"
    argv = [
        *BASE[:-1],
        "4",
        "--param",
        "controller.torque.K_d=loguniform(0.05,5)",
        "--holdout",
        "robot.m_c=30",
        "--holdout",
        "disturbance.terms.0.omega=[5.0,5.0]",
        "--set",
        "sim.duration=12",
        "--batch",
        "2",
    ]
    assert cli.main([*argv, "--out", str(out)]) == 0
    for name in (
        "results.sqlite",
        "study.db",
        "results.csv",
        "history.csv",
        "history.png",
        "pareto.png",
        "best.toml",
        "summary.json",
        "REPORT.md",
        "report.json",
        "estimate.png",
    ):
        assert (out / name).is_file(), name
    history = (out / "history.csv").read_text().splitlines()
    assert len(history) == 1 + 4
    report = (out / "REPORT.md").read_text()
    for claim in ("Claim 1", "Claim 2", "Claim 3", "Held-out validation", "## The target"):
        assert claim in report
    data = json.loads((out / "report.json").read_text())
    assert len(data["holdout"]["tuned"]["plants"]) == 2
    assert set(data["robust_set"]["tuned"]["verdicts"]) == {"claim1", "claim2", "claim3"}
    # Trial 0 is the scenario's own K_d = 2: its rows are the paper gains' on each plant.
    assert trial_params(out)[0] == {"controller.torque.K_d": 2.0}


def test_a_stored_row_is_what_wmr_run_gives_with_its_keys(tmp_path: Path) -> None:
    out = tmp_path / "study"
    argv = [*BASE, "--param", "controller.torque.K_d=loguniform(0.05,5)", "--no-report"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    row = db_rows(out)[-1]
    sets = [
        "--set",
        f"sim.seed={row['seed']}",
        "--set",
        f"robot.m_c={row['robot.m_c']}",
        "--set",
        f"controller.torque.K_d={row['controller.torque.K_d']}",
    ]
    run = tmp_path / "run"
    assert cli.main(
        [
            "run",
            "paper-uncertain",
            "--plant",
            "analytic",
            "--set",
            "sim.duration=3",
            *sets,
            "--out",
            str(run),
            "--no-plots",
        ]
    ) in (0, 1)
    summary = json.loads((run / "summary.json").read_text())
    flat = flatten_summary(summary)
    for col in METRIC_COLUMNS:
        if col not in TIMING_COLUMNS and col in flat:
            assert row[col] == flat[col], col  # bit for bit


# --------------------------------------------------------------------------- Dask
def test_a_study_on_dask_stores_rows_the_local_pool_reproduces(
    dask_cluster: str, tmp_path: Path
) -> None:
    out = tmp_path / "dask"
    outcome = run_tune(small(out, trials=6, batch=3, scheduler=dask_cluster))
    assert outcome.exit_code == 0
    assert len(outcome.trials) == 6
    stored = {r["run_id"]: r for r in db_rows(out)}
    assert len(stored) == 12

    study = make_study(small(out, trials=6, batch=3))
    plans = [p for t in outcome.trials for p in study.plan(t.number, t.params)]
    again: dict[str, dict[str, Any]] = {}

    def record(plan: RunPlan, result: RunResult, attempts: int) -> None:
        again[plan.run_id] = {"status": result.status, **flatten_summary(result.summary)}

    execute_pool(plans, record, workers=2, job=TUNE_JOB)
    assert set(again) == set(stored)
    # The study itself does not depend on where its runs went.
    assert run_tune(small(tmp_path / "inline", trials=6, batch=3)).exit_code == 0
    assert trial_params(tmp_path / "inline") == trial_params(out)
    for rid, row in again.items():
        for col, value in row.items():
            if col not in TIMING_COLUMNS:
                assert stored[rid][col] == value, (rid, col)  # bit for bit


# --------------------------------------------------------------------------- Ctrl-C
def test_ctrl_c_keeps_every_finished_trial_and_resume_completes_the_study(
    tmp_path: Path,
) -> None:
    """A real SIGINT to a running ``wmr tune`` (its process group, as a terminal sends it)."""
    import os
    import signal
    import subprocess

    from sweep_helpers import WMR, kill_group, wait_for_rows

    out = tmp_path / "study"
    argv = [
        str(WMR),
        "tune",
        "paper-uncertain",
        "--plant",
        "analytic",
        "--set",
        "sim.duration=4",
        "--param",
        "controller.torque.K_d=loguniform(0.05,5)",
        "--over",
        "robot.m_c=15,30,45",
        "--trials",
        "12",
        "--batch",
        "2",
        "--workers",
        "1",
        "--no-report",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        wait_for_rows(out, 7, proc)  # two trials and part of the third or more
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        kill_group(proc)
    assert proc.returncode == 130, err
    assert "--resume --out" in err
    kept = trial_params(out)
    rows = db_rows(out)
    assert len(kept) < 12  # stopped part-way
    assert len(rows) >= 3 * len(kept)  # every finished trial's runs are kept
    assert cli.main([*argv[1:], "--resume"]) == 0
    done = trial_params(out)
    assert sorted(done) == list(range(12))
    assert all(done[n] == p for n, p in kept.items())  # the kept trials are not re-asked
    final = db_rows(out)
    assert len({r["run_id"] for r in final}) == len(final)
    assert {r["run_id"]: r for r in final if r["run_id"] in {x["run_id"] for x in rows}} == {
        r["run_id"]: r for r in rows
    }


def test_the_pareto_front_is_the_non_dominated_points() -> None:
    from wmr_mujoco.sweep.tune_report import pareto_mask

    x = [1.0, 2.0, 3.0, 2.5, 0.5, 4.0]
    y = [5.0, 3.0, 1.0, 3.5, 6.0, 1.0]
    # (2.5, 3.5) is dominated by (2, 3); (4, 1) by (3, 1).
    assert pareto_mask(x, y) == [True, True, True, False, True, False]


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ('[study]\nscenario = "paper-uncertain"\nparam = ["x"]\n', "study.param: unknown key"),
        ('[study]\nscenario = "paper-uncertain"\ntrials = "many"\n', "study.trials: expected"),
        (
            '[study]\nscenario = "paper-uncertain"\nparams = "K_d"\n',
            "study.params: expected a list",
        ),
        ("[study]\ntrials = 3\n", "study.scenario: missing"),
    ],
)
def test_a_bad_study_file_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], body: str, expected: str
) -> None:
    study = tmp_path / "study.toml"
    study.write_text(body, encoding="utf-8")
    assert cli.main(["tune", str(study), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err, err
    assert not (tmp_path / "out").exists()


def test_the_bundled_study_is_valid_and_runs_by_default(tmp_path: Path) -> None:
    """The bundled study as `wmr tune` runs it (checked, not run: that takes minutes)."""
    from wmr_mujoco.sweep.tune import DEFAULT_STUDY, read_study, study_names

    assert DEFAULT_STUDY in study_names()
    table = read_study(DEFAULT_STUDY)
    assert table is not None
    study = make_study(
        TuneOptions(
            scenario=table["scenario"],
            params=table["params"],
            over=table["over"],
            holdout=table["holdout"],
            sets=table.get("sets", ()),
            trials=table["trials"],
        )
    )
    assert len(study.plants) == 5 and study.plants[0] == {"robot.m_c": 30.0, "robot.I_c": 15.625}
    assert len(study.holdout_plants) == 7
    # The paper's K_d = 2 lies outside the study's space (a fast estimator is its subject):
    # the report runs the paper's gains apart.
    assert study.scenario_params() is None
    assert study.base.plant == "mujoco"


def test_the_progress_bar_shows_the_best_objective_so_far(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    outcome = run_tune(small(tmp_path / "s", trials=4, batch=2, progress=True))
    err = capsys.readouterr().err
    assert outcome.best is not None
    assert "tune: 100%" in err and "4/4" in err
    assert f"best {outcome.best.values[0]:.4g} (trial {outcome.best.number})" in err


def test_two_objectives_make_a_multi_objective_study_with_nsga2(tmp_path: Path) -> None:
    out = tmp_path / "s"
    objectives = ("position_error_rms_last10s_m", "tau_d_hat_relative_error + chattering_index")
    outcome = run_tune(small(out, trials=6, batch=3, objectives=objectives))
    assert make_study(small(out, objectives=objectives)).sampler == "nsga2"
    assert outcome.exit_code == 0
    study = optuna.load_study(study_name="wmr-tune", storage=f"sqlite:///{out / 'study.db'}")
    assert len(study.directions) == 2
    header = (out / "history.csv").read_text().splitlines()[0].split(",")
    assert header[3:5] == ["objective_0", "objective_1"]
    for t in outcome.trials:
        if t.feasible:
            assert t.values == (
                t.worst["position_error_rms_last10s_m"],
                t.worst["tau_d_hat_relative_error"] + t.worst["chattering_index"],
            )


def test_values_valid_alone_that_clash_make_an_infeasible_trial_not_a_crash(
    tmp_path: Path,
) -> None:
    """sim.dt = 0.5 ms and 1 ms are valid; 0.7 ms is not a divisor of the 1 ms control step."""
    outcome = run_tune(
        small(tmp_path / "s", params=("sim.dt=uniform(0.0005,0.001)",), trials=3, batch=3)
    )
    assert len(outcome.trials) == 3
    # Trial 0 is the scenario's own sim.dt = 1 ms; the sampled ones clash with control_dt.
    assert [t.feasible for t in outcome.trials] == [True, False, False]
    assert [t.run_ids for t in outcome.trials[1:]] == [(), ()]
    assert outcome.exit_code == 0
    assert len(db_rows(tmp_path / "s")) == 2  # trial 0's two plants, nothing else ran


def test_no_feasible_trial_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Every run stops at once (a divergence bound no run can meet): exit 1, no best.toml."""
    out = tmp_path / "s"
    argv = [
        *BASE,
        "--param",
        "controller.torque.K_d=loguniform(0.1,5)",
        "--set",
        "sim.max_position_error=1e-6",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 1
    assert "0 feasible" in capsys.readouterr().out
    assert not (out / "best.toml").exists()
    assert len(trial_params(out)) == 2
