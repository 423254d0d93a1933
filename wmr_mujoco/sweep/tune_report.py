"""What a ``wmr tune`` study leaves besides its databases.

- ``results.csv``: the rows of ``results.sqlite`` (one per plant and trial), as ``wmr batch``;
- ``history.csv`` and ``history.png``: every finished trial (parameters, objectives, each
  term at its worst over the set, the plants that failed) and the best objective so far;
- ``pareto.png``: the trade-offs over the feasible trials, the non-dominated ones joined:
  tracking error against chattering and against peak torque, estimate error against the
  spread of the estimate error over the plants of the set;
- ``best.toml``: the scenario with the best gains, which ``wmr run`` accepts;
- ``summary.json``: the study, counts, the best trial;
- with a complete study, ``REPORT.md`` and ``report.json``: the scenario's own gains and
  the tuned ones run again on every plant of the set and of the held-out set (on this
  process, the signals kept), the three claims of ``wmr reproduce`` measured and judged
  by the same rules and functions (:mod:`wmr_mujoco.analysis.claims`), the held-out
  results, and ``estimate.png`` (``tau_d`` and both estimates, last seconds).
"""

from __future__ import annotations

import csv
import datetime as _dt
import math
import platform
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np

from wmr_mujoco import runner
from wmr_mujoco.analysis.claims import (
    RULE_1,
    RULE_2,
    RULE_3,
    Case,
    CaseRun,
    claim_estimate,
    claim_torques,
    claim_tracking,
    disturbance_omega,
    verdict_estimate,
    verdict_torques,
    verdict_tracking,
)
from wmr_mujoco.analysis.report import fmt_value as _f
from wmr_mujoco.outputs import save_figure, text_file, write_json, write_text
from wmr_mujoco.sim.summary import RANK
from wmr_mujoco.sweep.failure import why_failed
from wmr_mujoco.sweep.plan import get_dotted, run_seed
from wmr_mujoco.sweep.report import export_csv
from wmr_mujoco.sweep.space import TERMS, plant_label
from wmr_mujoco.sweep.store import ResultStore
from wmr_mujoco.sweep.study import Study, TrialResult
from wmr_mujoco.sweep.tune_holdout import holdout_objective_text, holdout_text, plant_objectives

#: The estimate target of a bundled study (claim 2's "supported" rule, on every plant).
TARGET = "gain within 10 % of 1 and lag under 0.1 rad on every plant of the set, no divergence"
TAIL_S = 3.0
"""Seconds at the end of each validation run kept for ``estimate.png``."""


def write_outputs(
    study: Study,
    trials: Sequence[TrialResult],
    best: TrialResult | None,
    store: ResultStore,
    out: Path,
    *,
    report: bool,
    echo: Callable[..., None],
) -> list[Path]:
    """Write everything of the module docstring that the finished ``trials`` allow."""
    files = [export_csv(store.rows(), store.varied, out / "results.csv")]
    files.append(write_history(study, trials, out / "history.csv"))
    if trials:
        files.append(plot_history(study, trials, best, out / "history.png"))
        files.append(plot_pareto(study, trials, best, out / "pareto.png"))
    if best is not None:
        files.append(write_best(study, best, out / "best.toml"))
    summary = {
        "study": study.definition(),
        "trials_requested": study.options.trials,
        "trials_finished": len(trials),
        "trials_feasible": sum(t.feasible for t in trials),
        "best": None if best is None else _trial_json(best),
        "plants": [dict(p) for p in study.plants],
        "holdout_plants": [dict(p) for p in study.holdout_plants],
    }
    write_json(out / "summary.json", summary)
    files.append(out / "summary.json")
    if report and best is not None:
        echo(
            f"wmr tune: validating the scenario's gains and the best on "
            f"{len(study.plants)} + {len(study.holdout_plants)} held-out plants",
            file=sys.stderr,
        )
        files.extend(write_report(study, trials, best, out, store.rows()))
    return files


def _trial_json(t: TrialResult) -> dict[str, object]:
    return {
        "number": t.number,
        "params": t.params,
        "values": [v if math.isfinite(v) else None for v in t.values],
        "feasible": t.feasible,
        "failed_plants": list(t.failed),
        "infeasible": t.infeasible or None,
        "worst": {k: (v if math.isfinite(v) else None) for k, v in t.worst.items()},
        "run_ids": list(t.run_ids),
    }


# --------------------------------------------------------------------------- history
def write_history(study: Study, trials: Sequence[TrialResult], path: Path) -> Path:
    """``history.csv``: one line per finished trial, in trial order; ``infeasible`` says why
    a trial is (empty for a feasible one)."""
    keys = [s.key for s in study.spaces]
    objs = [f"objective_{i}" for i in range(len(study.objectives))]
    cols = ["trial", "feasible", "failed_plants", *objs, "best_so_far", *keys, *TERMS,
            "infeasible"]  # fmt: skip
    best = math.inf
    with text_file(path, newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for t in trials:
            if t.feasible:
                best = min(best, t.values[0])
            w.writerow(
                [t.number, int(t.feasible), " ".join(map(str, t.failed))]
                + [_cell(v) for v in t.values]
                + [_cell(best)]
                + [t.params[k] for k in keys]
                + [_cell(t.worst[name]) for name in TERMS]
                + [t.infeasible]
            )
    return path


def _cell(v: float) -> str:
    return "" if not math.isfinite(v) else repr(v)


def _figure(width: float, height: float) -> Any:
    from matplotlib.figure import Figure  # no pyplot: no global backend state

    return Figure(figsize=(width, height), layout="constrained")


def plot_history(
    study: Study, trials: Sequence[TrialResult], best: TrialResult | None, path: Path
) -> Path:
    """``history.png``: the first objective of each trial and the best so far (log scale
    unless an objective is 0); infeasible trials as crosses on the top edge."""
    fig = _figure(8.0, 4.2)
    ax = fig.subplots()
    ok = [t for t in trials if t.feasible]
    bad = [t for t in trials if not t.feasible]
    if ok:
        # A log scale where it can show every value (an objective of 0 cannot be drawn on one).
        draw = ax.semilogy if min(t.values[0] for t in ok) > 0 else ax.plot
        draw(
            [t.number for t in ok],
            [t.values[0] for t in ok],
            "o",
            ms=4,
            color="tab:blue",
            label="feasible trial",
        )
        xs, ys, cur = [], [], math.inf
        for t in trials:
            if t.feasible and t.values[0] < cur:
                cur = t.values[0]
            if math.isfinite(cur):
                xs.append(t.number)
                ys.append(cur)
        ax.step(xs, ys, where="post", color="k", lw=1.2, label="best so far")
    if bad:
        top = max((t.values[0] for t in ok), default=1.0) * 1.5
        ax.plot(
            [t.number for t in bad],
            [top] * len(bad),
            "x",
            color="tab:red",
            label="diverged or failed on a plant",
        )
    ax.set_xlabel("trial")
    ax.set_ylabel("objective (worst over the set)")
    title = study.objectives[0].text
    ax.set_title(title if len(title) < 90 else title[:87] + "...", fontsize=8)
    ax.legend(loc="best", fontsize=8)
    return save_figure(fig, path, dpi=110)


def pareto_mask(x: Sequence[float], y: Sequence[float]) -> list[bool]:
    """Which points are non-dominated when both coordinates are minimised."""
    idx = sorted(range(len(x)), key=lambda i: (x[i], y[i]))
    mask = [False] * len(x)
    best_y = math.inf
    for i in idx:
        if y[i] < best_y:
            mask[i] = True
            best_y = y[i]
    return mask


def plot_pareto(
    study: Study, trials: Sequence[TrialResult], best: TrialResult | None, path: Path
) -> Path:
    """``pareto.png`` (module docstring); the scenario's gains (trial 0 when they lie in
    the spaces) and the best trial marked."""
    ok = [t for t in trials if t.feasible]
    panels = (
        (RANK.name, "chattering_index"),
        (RANK.name, "torque_peak_Nm"),
        ("tau_d_hat_relative_error", "tau_d_hat_spread"),
    )
    fig = _figure(13.0, 4.3)
    axes = fig.subplots(1, 3)
    first = study.scenario_params()
    for ax, (kx, ky) in zip(axes, panels, strict=True):
        pts = [(t, t.worst.get(kx, math.nan), _y(t, ky)) for t in ok]
        pts = [(t, x, y) for t, x, y in pts if math.isfinite(x) and math.isfinite(y)]
        if pts:
            xs, ys = [p[1] for p in pts], [p[2] for p in pts]
            front = pareto_mask(xs, ys)
            ax.scatter(xs, ys, s=12, color="tab:blue", alpha=0.5, label="feasible trials")
            fx = sorted((x, y) for (x, y, f) in zip(xs, ys, front, strict=True) if f)
            ax.plot(
                [p[0] for p in fx],
                [p[1] for p in fx],
                "o-",
                color="tab:orange",
                ms=4,
                label="non-dominated",
            )
            for t, x, y in pts:
                if first is not None and t.params == first:
                    ax.plot(x, y, "s", color="k", ms=8, label="scenario's gains")
                if best is not None and t.number == best.number:
                    ax.plot(x, y, "*", color="tab:red", ms=14, label="best")
            # Log axes only over a decade or more, ticked at 1, 2 and 5 of each decade.
            for values, axis, scale in (
                (xs, ax.xaxis, ax.set_xscale),
                (ys, ax.yaxis, ax.set_yscale),
            ):
                if max(values) > 10 * min(values) > 0:
                    scale("log")
                    _log_ticks(axis)
        ax.set_xlabel(f"{kx} ({TERMS[kx].unit}), worst plant")
        ax.set_ylabel(
            "estimate error spread (worst / best plant)"
            if ky == "tau_d_hat_spread"
            else f"{ky} ({TERMS[ky].unit}), worst plant"
        )
        if pts:
            ax.legend(loc="best", fontsize=7)
        else:
            ax.text(0.5, 0.5, "no feasible trial", ha="center", transform=ax.transAxes)
    fig.suptitle(f"wmr tune: trade-offs over {len(ok)} feasible trials", fontsize=10)
    return save_figure(fig, path, dpi=110)


def _log_ticks(axis: Any) -> None:
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def _y(t: TrialResult, key: str) -> float:
    return t.spread if key == "tau_d_hat_spread" else t.worst.get(key, math.nan)


# --------------------------------------------------------------------------- best.toml
def best_scenario(study: Study, best: TrialResult) -> Any:
    """The scenario with the best trial's parameters."""
    return study.base.with_overrides(study.params_overrides(best.params))


def write_best(study: Study, best: TrialResult, path: Path) -> Path:
    """``best.toml``: the resolved scenario with the tuned gains (``wmr run best.toml``)."""
    scn = best_scenario(study, best)
    head = [
        f"# Tuned by wmr tune: trial {best.number} of the study in this folder, objective "
        f"{best.values[0]:.6g} (worst over {len(study.plants)} plants).",
        "# The tuned keys: "
        + ", ".join(f"{k} = {get_dotted(scn.table, k)!r}" for k in best.params)
        + ".",
        "# Every other key is the study's scenario, resolved; a plant of the set is "
        "`wmr run best.toml --set KEY=VALUE ...`.",
    ]
    return write_text(path, "\n".join(head) + "\n" + scn.to_toml())


# --------------------------------------------------------------------------- validation
@dataclass
class Validation:
    """The runs of one set of gains on a list of plants, measured for the claims."""

    label: str
    plants: list[dict[str, Any]]
    summaries: list[dict[str, Any]]
    tracking: list[dict[str, Any] | None]
    estimate: list[dict[str, Any] | None]
    torques: dict[str, Any] | None
    tails: list[dict[str, Any] | None]

    def diverged(self) -> list[int]:
        return [i for i, s in enumerate(self.summaries) if s.get("diverged")]


def validate(
    study: Study, over: Mapping[str, Any], plants: Sequence[Mapping[str, Any]], label: str
) -> Validation:
    """Run the scenario with the overrides ``over`` (gains) on each plant (seeds as in the
    trials), keeping only what the claims and the figure need of each run's signals. The
    first plant is claim 3's base."""
    summaries: list[dict[str, Any]] = []
    tracking: list[dict[str, Any] | None] = []
    estimate: list[dict[str, Any] | None] = []
    tails: list[dict[str, Any] | None] = []
    # Claim 3 compares each plant's torques with the first plant's: that one is kept, each
    # other compared as it ends and let go, so the memory does not grow with the plants.
    base_run: CaseRun | None = None
    pairs: dict[str, Any] = {}
    labels = []
    for i, plant in enumerate(plants):
        seed = {**plant, **over}.get("sim.seed", run_seed(study.options.seed, plant))
        scn = study.base.with_overrides({**plant, **over, "sim.seed": seed})
        outcome = runner.run(scn, log=False)
        summaries.append(outcome.summary.as_json())
        name = f"p{i}"
        labels.append(name)
        res = outcome.result
        if res.diverged or res.signals is None or len(res) < 2:
            tracking.append(None)
            estimate.append(None)
            tails.append(None)
            continue
        sig = dict(res.signals)
        run = CaseRun(
            Case(name, scn.name, dict(plant)),
            scn.plant,
            Path(),
            {},
            sig,
            [],
            disturbance_omega(scn.disturbance_terms),
            scn.robot.d,
        )
        duration = scn.sim.duration
        tracking.append(claim_tracking(run, duration))
        estimate.append(claim_estimate(run, duration) if _sinusoid(scn) else None)
        keep = sig["t"] >= duration - TAIL_S - 1e-9
        tails.append({k: np.array(sig[k][keep]) for k in ("t", "tau_d", "tau_d_hat")})
        torque_run = CaseRun(
            run.case,
            run.plant,
            Path(),
            {},
            {k: np.array(sig[k]) for k in ("t", "tau", "tau_d")},  # copies: the rows go
            [],
            run.omega,
            run.d,
        )
        if i == 0:
            base_run = torque_run
        elif base_run is not None:
            pairs.update(claim_torques([base_run, torque_run], run.plant, base_label="p0"))
        del sig, run, res, outcome  # this run's rows are let go before the next one
    torques = None
    if len(plants) > 1 and base_run is not None and all(x is not None for x in tracking):
        torques = {**pairs, **claim_torques([base_run], base_run.plant, base_label="p0")}
        torques = {
            (plant_label(plants[int(k[1:])]) if k.startswith("p") and k[1:].isdigit() else k): v
            for k, v in torques.items()
        }
    return Validation(
        label, [dict(p) for p in plants], summaries, tracking, estimate, torques, tails
    )


def _sinusoid(scn: Any) -> bool:
    return any(t["kind"] == "sinusoid" for t in scn.disturbance_terms)


def verdicts(v: Validation) -> dict[str, str]:
    """The three claims judged by the rules of ``wmr reproduce``; a divergence on any plant
    fails every claim (its rule speaks of every run)."""
    if v.diverged():
        why = f"not supported (diverged on {len(v.diverged())} of {len(v.plants)} plants)"
        return {"claim1": why, "claim2": why, "claim3": why}
    track = [x for x in v.tracking if x is not None]
    est = [x for x in v.estimate if x is not None]
    return {
        "claim1": verdict_tracking(track) if track else "not measured",
        "claim2": verdict_estimate(est) if len(est) == len(v.plants) else "not measured",
        "claim3": verdict_torques(v.torques) if v.torques is not None else "not measured",
    }


def meets_target(v: Validation) -> bool:
    """Claim 2's ``supported`` rule on every plant, no divergence."""
    return not v.diverged() and verdicts(v)["claim2"] == "supported"


# --------------------------------------------------------------------------- the report
def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("wmr-mujoco", "mujoco", "numpy", "optuna"):
        try:
            out[pkg] = version(pkg)
        except Exception:  # pragma: no cover - an uninstalled package
            out[pkg] = "?"
    return out


def _worst_estimate(v: Validation) -> dict[str, float]:
    est = [x for x in v.estimate if x is not None]
    if not est:
        return {"gain_error": math.nan, "lag_rad": math.nan, "relative_error": math.nan}
    return {
        "gain_error": max(abs(g - 1) for x in est for g in x["gain"]),
        "lag_rad": max(abs(p) for x in est for p in x["lag_rad"]),
        "relative_error": max(r for x in est for r in x["relative_error_rms"]),
    }


def write_report(
    study: Study,
    trials: Sequence[TrialResult],
    best: TrialResult,
    out: Path,
    rows: Sequence[Mapping[str, Any]],
) -> list[Path]:
    """Validate, then write ``REPORT.md``, ``report.json`` and ``estimate.png``."""
    own = {s.key: get_dotted(study.base.table, s.key) for s in study.spaces}
    tuned = study.params_overrides(best.params)
    sets = {
        "scenario": validate(study, {}, list(study.plants), "scenario's gains"),
        "tuned": validate(study, tuned, list(study.plants), "tuned gains"),
    }
    held = {}
    if study.holdout_plants:
        held = {
            "scenario": validate(study, {}, list(study.holdout_plants), "scenario's gains"),
            "tuned": validate(study, tuned, list(study.holdout_plants), "tuned gains"),
        }
    fig = plot_estimate(sets, out / "estimate.png")
    data = {
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "versions": _versions(),
        "study": study.definition(),
        "best": _trial_json(best),
        "scenario_values": own,
        "robust_set": {k: _val_json(v) for k, v in sets.items()},
        "holdout": {k: _val_json(v) for k, v in held.items()},
        "holdout_objective": {
            k: [x if math.isfinite(x) else None for x in plant_objectives(study, v)]
            for k, v in held.items()
        },
        "target": TARGET,
        "target_met": meets_target(sets["tuned"]),
        "divergences": divergences(study, trials, rows),
    }
    write_json(out / "report.json", data)
    text = _markdown(study, trials, best, sets, held, data)
    write_text(out / "REPORT.md", text)
    return [out / "REPORT.md", out / "report.json", fig]


def _val_json(v: Validation) -> dict[str, object]:
    return {
        "plants": v.plants,
        "summaries": v.summaries,
        "claim1": v.tracking,
        "claim2": v.estimate,
        "claim3": v.torques,
        "verdicts": verdicts(v),
        "diverged_plants": v.diverged(),
        "worst_estimate": _worst_estimate(v),
    }


def plot_estimate(sets: Mapping[str, Validation], path: Path) -> Path:
    """``estimate.png``: ``tau_d`` and both estimates over the last seconds of each plant
    of the set, right wheel."""
    n = len(sets["tuned"].plants)
    fig = _figure(10.0, 1.9 * n + 0.6)
    axes = fig.subplots(n, 1, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        for key, style, color in (("scenario", "--", "tab:blue"), ("tuned", "-", "tab:red")):
            tail = sets[key].tails[i]
            if tail is None:
                continue
            if key == "tuned" or sets["tuned"].tails[i] is None:
                ax.plot(
                    tail["t"], tail["tau_d"][:, 0], color="grey", lw=3, alpha=0.5, label="tau_d"
                )
            ax.plot(
                tail["t"],
                tail["tau_d_hat"][:, 0],
                style,
                color=color,
                lw=1,
                label=f"tau_d_hat, {sets[key].label}",
            )
        ax.set_ylabel("N m", fontsize=8)
        ax.set_title(plant_label(sets["tuned"].plants[i]), fontsize=8)
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:  # the first plant drawn (none if both diverged)
            ax.legend(loc="upper right", fontsize=7, ncol=3)
            break
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("right wheel: tau_d and its estimate (eq. 23), last seconds", fontsize=10)
    return save_figure(fig, path, dpi=100)


def _markdown(
    study: Study,
    trials: Sequence[TrialResult],
    best: TrialResult,
    sets: Mapping[str, Validation],
    held: Mapping[str, Validation],
    data: Mapping[str, Any],
) -> str:
    L: list[str] = []
    add = L.append
    opts = study.options
    tuned, own = sets["tuned"], sets["scenario"]
    plant_kind = study.base.plant
    add("# wmr tune: report")
    add("")
    add(f"- date (UTC): {data['date']}")
    add("- command: `" + " ".join(["wmr", *sys.argv[1:]]) + "`")
    add("- versions: " + ", ".join(f"{k} {v}" for k, v in data["versions"].items()))
    add(
        f"- scenario `{study.base.name}` on the {plant_kind} plant, "
        f"{study.base.sim.duration:g} s per run; sampler {study.sampler} (Optuna), seed "
        f"{opts.seed}, {len(trials)} trials in rounds of {opts.batch}, "
        f"{sum(t.feasible for t in trials)} feasible"
    )
    add(
        "- objective"
        + ("s" if len(study.objectives) > 1 else "")
        + ": "
        + "; ".join(f"`{o.text}`" for o in study.objectives)
        + " (each term at its worst over the plants of the set; a divergence on any plant "
        "makes a trial infeasible)"
    )
    add("")
    add("## Gains")
    add("")
    add("| key | scenario | tuned (trial " + str(best.number) + ") |")
    add("|---|---|---|")
    scn_best = best_scenario(study, best)
    for s in study.spaces:
        add(
            f"| `{s.key}` | {_f(get_dotted(study.base.table, s.key))} "
            f"| {_f(get_dotted(scn_best.table, s.key))} |"
        )
    add("")
    add(
        "`best.toml` holds the tuned scenario: `wmr run best.toml` (one plant of the set: "
        "`--set KEY=VALUE` as in the table below)."
    )
    add("")
    add("## Every plant of the set: the scenario's gains against the tuned ones")
    add("")
    add(_plant_table(own, tuned))
    add("")
    add("## The claims of `wmr reproduce`, re-judged")
    add("")
    rules_on = (
        "MuJoCo"
        if plant_kind == "mujoco"
        else f"{plant_kind} (the study's plant; the rules speak of MuJoCo runs)"
    )
    add(
        f"The same measurements and rules as `wmr reproduce`, applied to every plant of the "
        f"set on the {rules_on} plant; claim 3 compares each plant with the first, "
        f"`{plant_label(study.plants[0])}`, which plays case i."
    )
    add("")
    vo, vt = verdicts(own), verdicts(tuned)
    for key, title, rule in (
        ("claim1", "Claim 1: the tracking errors converge to zero", RULE_1),
        ("claim2", "Claim 2: the estimated disturbance is almost equal to the actual one", RULE_2),
        ("claim3", "Claim 3: the torques of case ii resemble those of case i", RULE_3),
    ):
        add(f"### {title}")
        add("")
        add(f"Rule: {rule}.")
        add("")
        add(f"- scenario's gains: **{vo[key]}**")
        add(f"- tuned gains: **{vt[key]}**")
        add("")
    add(_claim_numbers(own, tuned))
    add("")
    add("## The target")
    add("")
    add(_target_text(study, own, tuned))
    add("")
    add(_divergence_text(study, data["divergences"]))
    add("")
    add("## Held-out validation")
    add("")
    if held:
        add(
            "Plants the optimiser never saw (`--holdout`), each one change from the "
            "scenario; the same seeds rule as the trials."
        )
        add("")
        add(_plant_table(held["scenario"], held["tuned"]))
        add("")
        add(holdout_text(held["tuned"], held["scenario"]))
        add("")
        add(holdout_objective_text(study, held["tuned"], held["scenario"]))
    else:
        add(
            "No held-out set was given (`--holdout KEY=VALUES`): the tuned gains are judged "
            "only on the plants they were tuned on."
        )
    add("")
    add("## Figures")
    add("")
    for name, title in (
        ("history.png", "Optimisation history"),
        ("pareto.png", "Trade-offs of the feasible trials"),
        ("estimate.png", "tau_d and its estimate, scenario's gains against tuned"),
    ):
        add(f"### {title}")
        add("")
        add(f"![{title}]({name})")
        add("")
    return "\n".join(L) + "\n"


def _row_cells(v: Validation, i: int) -> list[str]:
    s = v.summaries[i]
    est = v.estimate[i]
    if s.get("diverged"):
        what = why_failed({**s, "status": "diverged"})
        return [f"**{what.text if what else 'diverged'}**", "-", "-", "-", "-", "-", "-"]
    return [
        "no",
        _f(s.get(RANK.name)),
        _f(est["relative_error_rms"]) if est else "-",
        _f(est["gain"]) if est else "-",
        _f(est["lag_rad"]) if est else "-",
        _f(s.get("chattering_index")),
        _f(s.get("torque_peak_Nm")),
    ]


def _plant_table(own: Validation, tuned: Validation) -> str:
    head = (
        "| plant | gains | diverged | pos. RMS last 10 s (m) | estimate error / tau_d RMS "
        "R / L | gain R / L | lag R / L (rad) | chattering R / L (N m/step) | "
        "peak torque R / L (N m) |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    for i, plant in enumerate(tuned.plants):
        for v in (own, tuned):
            cells = [plant_label(plant) if v is own else "", v.label, *_row_cells(v, i)]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _claim_numbers(own: Validation, tuned: Validation) -> str:
    parts = []
    for v in (own, tuned):
        track = [x for x in v.tracking if x is not None]
        if not track:
            continue
        last = [x["position_rms_last10s_m"] for x in track]
        trend = [x["trend_ratio"] for x in track]
        we = _worst_estimate(v)
        text = (
            f"With the {v.label}: position error RMS in the last 10 s {_f(min(last))} to "
            f"{_f(max(last))} m, trend ratio up to {_f(max(trend))}; estimate error up to "
            f"{_f(we['relative_error'])} of the tau_d RMS, gain error up to "
            f"{_f(we['gain_error'])}, lag up to {_f(we['lag_rad'])} rad"
        )
        if v.torques is not None:
            corr = [
                c
                for k, x in v.torques.items()
                if not k.startswith("case_i")
                for c in x["correlation"]
            ]
            text += f"; torque correlation with the first plant {_f(min(corr))} at least"
        parts.append(text + ".")
    return " ".join(parts)


def _target_text(study: Study, own: Validation, tuned: Validation) -> str:
    we = _worst_estimate(tuned)
    if meets_target(tuned):
        return (
            f"Reached: {TARGET} (worst gain error {_f(we['gain_error'])}, worst lag "
            f"{_f(we['lag_rad'])} rad, worst estimate error {_f(we['relative_error'])} of the "
            "tau_d RMS)."
        )
    if tuned.diverged():
        names = ", ".join(plant_label(tuned.plants[i]) for i in tuned.diverged())
        return f"Not reached: the tuned gains diverge on {names}."
    limits = []
    if we["gain_error"] >= 0.1:
        limits.append(f"the gain error ({_f(we['gain_error'])})")
    if we["lag_rad"] >= 0.1:
        limits.append(f"the lag ({_f(we['lag_rad'])} rad)")
    if we["relative_error"] >= 0.1:
        limits.append(f"the error RMS ({_f(we['relative_error'])} of tau_d's)")
    return (
        f"Not reached ({TARGET}): closest, {' and '.join(limits) or 'a measure'} on the worst "
        "plant. What stopped the trials that went further is below (and the infeasible "
        "trials in `history.png`)."
    )


def divergences(
    study: Study, trials: Sequence[TrialResult], rows: Sequence[Mapping[str, Any]]
) -> dict[str, object]:
    """What made trials infeasible: when and how their runs diverged, on which plants, and
    the range of each parameter over the feasible trials against the range tried."""
    by_id = {r["run_id"]: r for r in rows}
    bad = [t for t in trials if not t.feasible]
    runs = [
        by_id[t.run_ids[i]]
        for t in bad
        for i in t.failed
        if i < len(t.run_ids) and t.run_ids[i] in by_id  # an invalid trial has no runs
    ]
    times = sorted(float(r["duration_s"]) for r in runs if r.get("duration_s") is not None)
    reasons: dict[str, int] = {}
    for r in runs:
        what = why_failed(r)
        bound = str(r.get("divergence_reason") or r.get("error") or "?")
        key = (
            "torque bound"
            if bound.startswith("torque")
            else ("position bound" if bound.startswith("position") else bound[:60])
        )
        if what is not None and what.kind == "start-up wheel spin":
            key = f"{what.kind}, then the {key}"
        reasons[key] = reasons.get(key, 0) + 1
    plants: dict[str, int] = {}
    for t in bad:
        for i in t.failed:
            label = plant_label(study.plants[i])
            plants[label] = plants.get(label, 0) + 1
    ranges = {}
    ok = [t for t in trials if t.feasible]
    for sp in study.spaces:
        if sp.kind == "choice":
            continue
        tried = [float(t.params[sp.key]) for t in trials]
        good = [float(t.params[sp.key]) for t in ok]
        ranges[sp.key] = {
            "tried": [min(tried), max(tried)],
            "feasible": [min(good), max(good)] if good else None,
        }
    return {
        "trials": len(trials),
        "infeasible": len(bad),
        "runs_failed": len(runs),
        "time_s": {"min": times[0], "median": times[len(times) // 2], "max": times[-1]}
        if times
        else None,
        "reasons": reasons,
        "plants": dict(sorted(plants.items(), key=lambda kv: -kv[1])),
        "ranges": ranges,
    }


def _divergence_text(study: Study, d: Mapping[str, Any]) -> str:
    if not d["infeasible"]:
        return f"Every one of the {d['trials']} trials ran on every plant without a divergence."
    t = d["time_s"]
    text = (
        f"{d['infeasible']} of {d['trials']} trials were infeasible: {d['runs_failed']} runs "
        "ended before their time"
        + (
            f", after {_f(t['min'])} to {_f(t['max'])} s of simulated time (median "
            f"{_f(t['median'])} s)"
            if t
            else ""
        )
        + ", by "
        + ", ".join(f"the {k} ({n})" for k, n in d["reasons"].items())
        + "; most often on "
        + ", ".join(f"{k} ({n})" for k, n in list(d["plants"].items())[:3])
        + ". Parameters over the feasible trials against the range tried: "
        + "; ".join(
            f"`{k}` {_f(r['feasible'][0])} to {_f(r['feasible'][1])} "
            f"(tried {_f(r['tried'][0])} to {_f(r['tried'][1])})"
            for k, r in d["ranges"].items()
            if r["feasible"] is not None
        )
        + "."
    )
    return text
