"""The held-out part of a study's report: how both sets of gains fare on the plants the
optimiser never saw, the study's objective plant by plant, the chattering under noise.
Each function takes the report's validations (``tune_report.Validation``: plants,
summaries, estimates) as they are, without importing that module."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from wmr_mujoco.analysis.report import fmt_value as _f
from wmr_mujoco.sweep.space import TERMS, plant_label, term_of
from wmr_mujoco.sweep.store import flatten_summary
from wmr_mujoco.sweep.study import Study


def plant_objectives(study: Study, v: Any) -> list[float]:
    """The study's first objective on each plant of ``v`` alone (its terms on that plant's
    run; ``inf`` where the run diverged, NaN where a term was not measured)."""
    out = []
    for summary, est in zip(v.summaries, v.estimate, strict=True):
        if summary.get("diverged"):
            out.append(math.inf)
            continue
        row = flatten_summary(summary)
        if est is not None:
            for i, side in enumerate(("right", "left")):
                row[f"tau_d_hat_relative_error_{side}"] = est["relative_error_rms"][i]
                row[f"tau_d_hat_gain_error_{side}"] = abs(est["gain"][i] - 1.0)
                row[f"tau_d_hat_lag_rad_{side}"] = abs(est["lag_rad"][i])
        out.append(study.objectives[0].value({name: term_of(row, name) for name in TERMS}))
    return out


def _chatter(summary: Mapping[str, Any]) -> float:
    c = summary.get("chattering_index")
    return max(c) if isinstance(c, list) and c else math.nan


def holdout_objective_text(study: Study, tuned: Any, own: Any) -> str:
    """The objective plant by plant, and the chattering under sensor noise, of both gains."""
    mine, theirs = plant_objectives(study, tuned), plant_objectives(study, own)
    better = [i for i, (a, b) in enumerate(zip(mine, theirs, strict=True)) if a < b]
    text = (
        f"The objective (`{study.objectives[0].text}`) on each held-out plant alone is lower "
        f"with the tuned gains on {len(better)} of {len(mine)}: "
        + "; ".join(
            f"{plant_label(p)} {_f(a)} against {_f(b)}"
            for p, a, b in zip(tuned.plants, mine, theirs, strict=True)
        )
        + "."
    )
    noisy = [i for i, p in enumerate(tuned.plants) if any("noise" in k for k in p)]
    for i in noisy:
        if tuned.summaries[i].get("diverged") or own.summaries[i].get("diverged"):
            continue
        a, b = _chatter(tuned.summaries[i]), _chatter(own.summaries[i])
        text += (
            f" Under sensor noise ({plant_label(tuned.plants[i])}) the tuned gains chatter "
            f"{_f(a)} N m/step against {_f(b)} with the scenario's ({_f(a / b)} times): the "
            "robust set has no noise, so the objective's chattering term did not see it; "
            "add the noise to `--over` (`--over sim.sensor.velocity_noise=0,0.01`) to tune "
            "against it."
        )
    return text


def holdout_text(tuned: Any, own: Any) -> str:
    n = len(tuned.plants)
    div = tuned.diverged()
    good = [
        i
        for i, e in enumerate(tuned.estimate)
        if e is not None
        and max(e["relative_error_rms"]) < 0.1
        and max(abs(g - 1) for g in e["gain"]) < 0.1
        and max(abs(p) for p in e["lag_rad"]) < 0.1
    ]
    text = (
        f"With the tuned gains the estimate meets claim 2's supported rule on {len(good)} of "
        f"{n} held-out plants"
        + (
            f" and diverges on {len(div)} ("
            + ", ".join(plant_label(tuned.plants[i]) for i in div)
            + ")"
            if div
            else ", with no divergence"
        )
        + f"; with the scenario's gains it diverges on {len(own.diverged())}."
    )
    bad = [plant_label(tuned.plants[i]) for i in range(n) if i not in good and i not in div]
    if bad:
        text += " It falls short on: " + ", ".join(bad) + "."
    return text


__all__ = ["holdout_objective_text", "holdout_text", "plant_objectives"]
