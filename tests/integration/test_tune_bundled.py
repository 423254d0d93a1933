"""The bundled study (``robust-asmc``) on MuJoCo, cut to a few trials (seed 0): without the
soft start its trials fail by start-up wheel spin; with ``reference.soft_start = 2`` its
best beats the paper's gains on the held-out plants it never saw, except where the
objective could not see the cost (the chattering under sensor noise)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from wmr_mujoco.sweep.study import DEFAULT_STUDY, TuneOptions, read_study
from wmr_mujoco.sweep.tune import TuneOutcome, run_tune

pytest.importorskip("optuna")

SOFT_START = "reference.soft_start=2.0"


def _bundled(out: Path, trials: int, sets: tuple[str, ...] = ()) -> TuneOutcome:
    study = read_study(DEFAULT_STUDY)
    assert study is not None and study["seed"] == 0
    return run_tune(
        TuneOptions(
            scenario=study["scenario"],
            params=study["params"],
            over=study["over"],
            holdout=study["holdout"],
            objectives=study["objectives"],
            sets=[*study["sets"], *sets],
            trials=trials,
            seed=study["seed"],
            out=out,
            progress=False,
            study=DEFAULT_STUDY,
        )
    )


@pytest.mark.slow
def test_without_the_soft_start_the_trials_fail_by_start_up_wheel_spin(tmp_path: Path) -> None:
    outcome = _bundled(tmp_path / "off", trials=8)
    assert outcome.best is None  # no trial survives the start on every plant
    spun = [t for t in outcome.trials if "): start-up wheel spin (a wheel slipped" in t.infeasible]
    assert len(spun) >= len(outcome.trials) // 2, [t.infeasible for t in outcome.trials]


@pytest.fixture(scope="module")
def soft(tmp_path_factory: pytest.TempPathFactory) -> tuple[TuneOutcome, dict[str, Any]]:
    out = tmp_path_factory.mktemp("bundled") / "on"
    outcome = _bundled(out, trials=20, sets=(SOFT_START,))
    return outcome, json.loads((out / "report.json").read_text("utf-8"))


@pytest.mark.slow
def test_the_best_beats_the_paper_s_gains_on_the_held_out_plants(
    soft: tuple[TuneOutcome, dict[str, Any]],
) -> None:
    """On every held-out plant without sensor noise the study's objective, measured on
    that plant alone, is lower with the tuned gains than with the paper's, and neither
    diverges; under velocity noise the tuned gains chatter more than the paper's (a cost the
    noiseless robust set does not show the objective)."""
    outcome, report = soft
    assert outcome.best is not None and outcome.exit_code == 0
    plants = report["holdout"]["tuned"]["plants"]
    assert len(plants) == 7
    assert report["holdout"]["tuned"]["diverged_plants"] == []
    assert report["holdout"]["scenario"]["diverged_plants"] == []
    own, tuned = report["holdout_objective"]["scenario"], report["holdout_objective"]["tuned"]
    noisy = [i for i, p in enumerate(plants) if "sim.sensor.velocity_noise" in p]
    assert len(noisy) == 1
    for i, plant in enumerate(plants):
        if i not in noisy:
            assert tuned[i] < own[i], (plant, tuned[i], own[i])
    (n,) = noisy
    chatter = [max(report["holdout"][g]["summaries"][n]["chattering_index"])
               for g in ("tuned", "scenario")]  # fmt: skip
    assert chatter[0] > 1.5 * chatter[1]
    text = (outcome.out / "REPORT.md").read_text("utf-8")
    assert "Under sensor noise (velocity_noise=[0.01,0.01]) the tuned gains chatter" in text
