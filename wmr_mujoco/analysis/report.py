"""Reproduce the paper's simulation section and check its claims (``wmr reproduce --out DIR``).

Runs, each on the MuJoCo plant and on the analytic plant (the scenario's
``sim.analytic_model``), ``duration`` seconds of simulated time (the paper's 60 s by default):

- case i: ``paper-disturbance`` (nominal robot, ``tau_d = [10 sin 3t, 10 cos 3t]``);
- case ii: the four corners of the paper's ``m_c = 30 +- 15 kg``, ``I_c = 15.625 +- 10 kg m^2``
  on the plant (``paper-uncertain`` with ``robot.m_c`` and ``robot.I_c`` set), the
  controller's nominal model unchanged at 30 kg and 15.625 kg m^2.

and two short analytic runs of case i started with ``d_hat(0) = 2 d`` under the printed
and the corrected law of eq. 10 (docs/errata.md#eq-10-sign).

It writes ``DIR/REPORT.md`` (metrics table, figures, one section per claim of the paper
with the measured numbers and a verdict by a rule stated in the report),
``DIR/reproduce.json`` (the same numbers), ``DIR/runs/<case>-<plant>/`` (``summary.json``;
``run.mcap`` and the paper's figures for the MuJoCo runs) and ``DIR/figures/*.png``
(overlays across the cases). Nothing is tuned: the scenarios run as bundled.

A reproduction cut short (Ctrl-C stops it at the run it reached) is completed with
``resume``: each run whose folder holds a whole run of the planned length is read back
from its log (bit for bit the signals it had), the others run again, and the report is
written as if nothing had stopped it.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import platform
import sys
from collections.abc import Mapping, Sequence
from importlib.metadata import version
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from wmr_mujoco import config, runner
from wmr_mujoco.analysis.claims import (
    CASES,
    RULE_1,
    RULE_2,
    RULE_3,
    SKIP,
    Case,
    CaseRun,
    cancellation,
    claim_estimate,
    claim_torques,
    claim_tracking,
    d_hat_summary,
    disturbance_omega,
    fit_sinusoid,
    position_error,
    verdict_estimate,
    verdict_torques,
    verdict_tracking,
)
from wmr_mujoco.analysis.figures import plot_run, stacked_figure
from wmr_mujoco.names import PLANTS
from wmr_mujoco.outputs import clear_run_outputs, save_figure, write_json, write_text
from wmr_mujoco.recording import load
from wmr_mujoco.sim.summary import RANK, showing

__all__ = ["CASES", "PLANTS", "Case", "fit_sinusoid", "reproduce"]

_COLOURS = ("k", "tab:blue", "tab:orange", "tab:green", "tab:red")
_DPI = 110


# --------------------------------------------------------------------------- figures
def _fig(rows: int, title: str, height: float, cols: int = 1) -> tuple[Figure, list[Any]]:
    return stacked_figure(rows, title, height, cols=cols, width=9.0, dpi=_DPI, sharex=False)


def _figures(runs: Sequence[CaseRun], out: Path, duration: float) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    mj = [r for r in runs if r.plant == "mujoco"]
    files: dict[str, Path] = {}
    zoom = max(duration - 5.0, 0.0)

    # Torques of case i and every case ii corner (figs. 6 and 9 in one), full and zoomed.
    fig, axes = _fig(2, "MuJoCo: wheel torques, case i against the case ii corners", 8.0, 2)
    for col, lo in enumerate((0.0, zoom)):
        for row, side in enumerate(("right", "left")):
            ax = axes[2 * row + col]
            for r, c in zip(mj, _COLOURS, strict=False):
                t = r.signals["t"]
                k = t >= lo
                ax.plot(t[k], r.signals["tau"][k, row], color=c, lw=0.8, label=r.case.label)
            ax.set_ylabel(f"tau {side} (N m)")
            ax.set_xlabel("time (s)")
        axes[col].set_title("whole run" if col == 0 else f"last {duration - zoom:g} s")
    axes[1].legend(loc="best", fontsize=7)
    files["torques"] = out / "torques_cases.png"
    save_figure(fig, files["torques"])

    # Disturbance and its estimate (figs. 5 and 8), zoomed on the last 5 s.
    fig, axes = _fig(2, f"MuJoCo: tau_d and its estimate (eq. 23), last {duration - zoom:g} s", 6.5)
    for row, side in enumerate(("right", "left")):
        ax = axes[row]
        r0 = mj[0]
        t = r0.signals["t"]
        k = t >= zoom
        ax.plot(
            t[k],
            r0.signals["tau_d"][k, row],
            color="grey",
            lw=2.5,
            alpha=0.6,
            label="tau_d (all cases)",
        )
        for r, c in zip(mj, _COLOURS, strict=False):
            t = r.signals["t"]
            k = t >= zoom
            ax.plot(
                t[k],
                r.signals["tau_d_hat"][k, row],
                "--",
                color=c,
                lw=0.9,
                label=f"estimate, {r.case.label}",
            )
        ax.set_ylabel(f"{side} wheel (N m)")
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("time (s)")
    files["disturbance"] = out / "disturbance_cases.png"
    save_figure(fig, files["disturbance"])

    # Position error of every run, log scale: convergence or a floor?
    fig, axes = _fig(1, "distance of Pc to the reference, every run", 4.5)
    for r, c in zip(mj, _COLOURS, strict=False):
        axes[0].semilogy(
            r.signals["t"],
            position_error(r.signals),
            color=c,
            lw=0.8,
            label=f"{r.case.label} MuJoCo",
        )
    for r, c in zip([r for r in runs if r.plant == "analytic"], _COLOURS, strict=False):
        axes[0].semilogy(
            r.signals["t"],
            position_error(r.signals),
            ":",
            color=c,
            lw=0.8,
            label=f"{r.case.label} analytic",
        )
    axes[0].set(xlabel="time (s)", ylabel="|(x, y) - (x_r, y_r)| (m)")
    axes[0].legend(loc="best", fontsize=7, ncol=2)
    files["position_error"] = out / "position_error_cases.png"
    save_figure(fig, files["position_error"])

    # Tracking errors e1, e2, e3 of every MuJoCo run (figs. 3b-d, 7b-d).
    fig, axes = _fig(3, "MuJoCo: tracking errors (eq. 5), every case", 7.0)
    for i, label in enumerate(("e1 (m)", "e2 (m)", "e3 (rad)")):
        for r, c in zip(mj, _COLOURS, strict=False):
            axes[i].plot(r.signals["t"], r.signals["e"][:, i], color=c, lw=0.8, label=r.case.label)
        axes[i].axhline(0.0, color="k", lw=0.5)
        axes[i].set_ylabel(label)
    axes[0].legend(loc="best", fontsize=7, ncol=5)
    axes[-1].set_xlabel("time (s)")
    files["errors"] = out / "errors_cases.png"
    save_figure(fig, files["errors"])

    # d_hat (eq. 10) of every run.
    fig, axes = _fig(1, "estimate d_hat (eq. 10), every run", 4.0)
    for r, c in zip(mj, _COLOURS, strict=False):
        axes[0].plot(
            r.signals["t"], r.signals["d_hat"], color=c, lw=0.8, label=f"{r.case.label} MuJoCo"
        )
    for r, c in zip([r for r in runs if r.plant == "analytic"], _COLOURS, strict=False):
        axes[0].plot(
            r.signals["t"],
            r.signals["d_hat"],
            ":",
            color=c,
            lw=0.8,
            label=f"{r.case.label} analytic",
        )
    axes[0].axhline(mj[0].d, color="grey", ls="--", label=f"plant d = {mj[0].d:g} m")
    axes[0].set(xlabel="time (s)", ylabel="d_hat (m)")
    axes[0].legend(loc="best", fontsize=7, ncol=2)
    files["d_hat"] = out / "d_hat_cases.png"
    save_figure(fig, files["d_hat"])
    return files


# --------------------------------------------------------------------------- report
def fmt_value(x: Any, digits: int = 3) -> str:
    """A value for a report table: ``digits`` significant digits, ``-`` for none or
    non-finite, ``yes``/``no``, sequences and tables joined by `` / ``."""
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (list, tuple)):
        return " / ".join(fmt_value(v, digits) for v in x)
    if isinstance(x, dict):
        return " / ".join(fmt_value(v, digits) for v in x.values())
    if isinstance(x, float):
        return f"{x:.{digits}g}" if math.isfinite(x) else "-"
    return str(x)


_f = fmt_value  # the short name the tables below use


_TABLE_FIELDS: tuple[tuple[str, str], ...] = (
    ("diverged", "diverged"),
    *((m.name, m.title) for m in showing("table")),
)


def _rel(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix()


def _report(
    out: Path,
    runs: Sequence[CaseRun],
    analysis: Mapping[str, Any],
    figures: Mapping[str, Path],
    duration: float,
    command: str,
) -> str:
    L: list[str] = []
    add = L.append
    v = analysis["versions"]
    add("# Reproduction of Koubaa et al., simulation results")
    add("")
    add(f"- date (UTC): {analysis['date']}")
    add(f"- command: `{command}`")
    add("- versions: " + ", ".join(f"{k} {val}" for k, val in v.items()))
    add(
        f"- simulated time per run: {duration:g} s; physics and control step "
        f"{_f(runs[0].summary.get('control_dt_s', 1e-3))} s as bundled"
    )
    add(
        "- scenarios as bundled, nothing tuned: case i `paper-disturbance`; case ii "
        "`paper-uncertain` with `--set robot.m_c=...` and `--set robot.I_c=...` at the four "
        "corners of m_c = 30 +- 15 kg, I_c = 15.625 +- 10 kg m^2 (controller nominal 30, 15.625)."
    )
    add(
        "- kinematic law: eq. 10 "
        + analysis["d_hat_law"]
        + " (docs/errata.md#eq-10-sign; see below); "
        "torque controller `asmc` (eqs. 12-23), dynamic model of the controller: "
        + analysis["controller_model"]
        + "; analytic plant model: "
        + analysis["analytic_model"]
        + "."
    )
    add("")
    add("## Metrics (summary.json of each run)")
    add("")
    head = ["case", "plant", "m_c", "I_c", *(h for _, h in _TABLE_FIELDS)]
    add("| " + " | ".join(head) + " |")
    add("|" + "---|" * len(head))
    for r in runs:
        s = r.summary
        p = analysis["plant_params"][f"{r.case.label}-{r.plant}"]
        cells = [r.case.label, r.plant, _f(p["m_c"]), _f(p["I_c"])]
        cells += [_f(s.get(k)) for k, _ in _TABLE_FIELDS]
        add("| " + " | ".join(cells) + " |")
    add("")
    add("## Figures")
    add("")
    for key, title in (
        ("position_error", "Distance to the reference, every run (log scale)"),
        ("errors", "Tracking errors e1, e2, e3 (figs. 3b-d, 7b-d), MuJoCo"),
        ("disturbance", "Disturbance and estimate (figs. 5, 8), last seconds, MuJoCo"),
        ("torques", "Wheel torques, case i against the case ii corners (figs. 6, 9), MuJoCo"),
        ("d_hat", "Estimate d_hat (eq. 10), every run"),
    ):
        add(f"### {title}")
        add("")
        add(f"![{title}]({_rel(figures[key], out)})")
        add("")
    add("Per-run figures of the paper (MuJoCo plant):")
    add("")
    for r in runs:
        if not r.figures:
            continue
        links = ", ".join(
            f"[{p.stem}]({_rel(p, out)})"
            for p in r.figures
            if p.stem in ("trajectory", "errors", "disturbance", "torques")
        )
        add(f"- {r.case.title}: {links}")
    add("")

    c1, c2, c3 = analysis["claim1"], analysis["claim2"], analysis["claim3"]
    verdicts = analysis["verdicts"]
    add("## Claim 1: the tracking errors converge to zero asymptotically (Fig. 3(b-d), 7)")
    add("")
    add(
        f"Rule: {RULE_1}. The trend ratio is the RMS of the last "
        f"{_f(c1[runs[0].case.label + '-mujoco']['trend_window_s'])} s over the RMS of the "
        "same span before it."
    )
    add("")
    add(
        "| run | pos. RMS per 10 s window (m) | max last 10 s (m) | last / first | "
        "trend ratio | e1, e2, e3 RMS last 10 s | e1, e2, e3 mean last 10 s | "
        "share of e variance at omega | e1, e2, e3 amplitude at omega, last 10 s | "
        "same, the 10 s before |"
    )
    add("|---|---|---|---|---|---|---|---|---|---|")
    for key, x in c1.items():
        add(
            f"| {key} | {_f(x['window_rms_m'])} "
            f"| {_f(x['position_max_last10s_m'])} | {_f(x['ratio_last_to_first'])} "
            f"| {_f(x['trend_ratio'])} | {_f(x['e_rms_last10s'])} | {_f(x['e_mean_last10s'])} "
            f"| {_f(x['e_variance_share_at_omega'], 2)} "
            f"| {_f(x['e_amplitude_at_omega_last10s'])} "
            f"| {_f(x['e_amplitude_at_omega_previous10s'])} |"
        )
    add("")
    add(analysis["text"]["claim1"])
    add("")
    add(f"**Verdict: {verdicts['claim1']}.**")
    add("")
    add(
        "## Claim 2: the estimated disturbance is almost equal to the actual one "
        '("almost confused", Fig. 5, 8)'
    )
    add("")
    add(
        f"Rule: {RULE_2}. Over the last 10 s, a sinusoid at the disturbance's omega is "
        "fitted (least squares) to tau_d and to tau_d_hat; gain = amplitude ratio, lag = "
        "phase of tau_d minus phase of the estimate (positive: the estimate lags)."
    )
    add("")
    add(
        "| run | error RMS / tau_d RMS, R / L | gain R / L | lag R / L (rad) | "
        "lag R / L (deg) | offset R / L (N m) |"
    )
    add("|---|---|---|---|---|---|")
    for key, x in c2.items():
        deg = [math.degrees(p) for p in x["lag_rad"]]
        add(
            f"| {key} | {_f(x['relative_error_rms'])} | {_f(x['gain'])} | {_f(x['lag_rad'])} "
            f"| {_f(deg)} | {_f(x['offset_Nm'])} |"
        )
    add("")
    add(
        f"Which part of the control law cancels the disturbance (from t = {SKIP:g} s): the "
        "projection <P, -tau_d> / <tau_d, tau_d> of each part P of tau = tau_eq (eq. 15) + "
        "tau_fb (K s, eq. 21) + tau_comp (-tau_d_hat, eq. 20); 1 means P alone cancels tau_d."
    )
    add("")
    add("| run | tau_eq R / L | tau_fb = K s R / L | tau_comp = -tau_d_hat R / L | tau R / L |")
    add("|---|---|---|---|---|")
    for key, x in analysis["cancellation"].items():
        add(
            f"| {key} | {_f(x['tau_eq'])} | {_f(x['tau_fb'])} | {_f(x['tau_comp'])} "
            f"| {_f(x['tau'])} |"
        )
    add("")
    add(analysis["text"]["claim2"])
    add("")
    add(f"**Verdict: {verdicts['claim2']}.**")
    add("")
    add(
        "## Claim 3: the torques of case ii resemble those of case i "
        '("indifference toward dynamic uncertainties", Fig. 6 vs 9)'
    )
    add("")
    add(
        f"Rule: {RULE_3}. Compared from t = {SKIP:g} s on (the start-up spike excluded), "
        'per wheel; "net" is tau + tau_d, the part of the torque that is not cancelling the '
        "disturbance (the same in every case)."
    )
    add("")
    add(
        "| plant | corner | correlation R / L | RMS diff. / case i RMS | net correlation | "
        "net RMS diff. / case i net RMS |"
    )
    add("|---|---|---|---|---|---|")
    for plant, per in c3.items():
        for corner, x in per.items():
            if corner.startswith("case_i"):
                continue
            add(
                f"| {plant} | {corner} | {_f(x['correlation'])} "
                f"| {_f(x['relative_rms_difference'])} | {_f(x['net_correlation'])} "
                f"| {_f(x['net_relative_rms_difference'])} |"
            )
    add("")
    add(analysis["text"]["claim3"])
    add("")
    add(f"**Verdict: {verdicts['claim3']}.**")
    add("")
    add("## The estimate d_hat (eq. 10; docs/errata.md#d_hat-limit)")
    add("")
    add("| run | plant d (m) | d_hat final (m) | min / max last 10 s (m) | change last 10 s (m) |")
    add("|---|---|---|---|---|")
    for key, x in analysis["d_hat"].items():
        add(
            f"| {key} | {_f(x['d_m'])} | {_f(x['final_m'])} "
            f"| {_f([x['min_last10s_m'], x['max_last10s_m']])} | {_f(x['change_last10s_m'])} |"
        )
    add("")
    add(analysis["text"]["d_hat"])
    add("")
    add("## The sign of eq. 10 (docs/errata.md#eq-10-sign)")
    add("")
    add(analysis["text"]["erratum"])
    add("")
    return "\n".join(L) + "\n"


def _span(values: Sequence[float], digits: int = 3) -> str:
    """``"a-b"`` for the range of ``values`` (or one number when they agree to ``digits``)."""
    lo, hi = _f(min(values), digits), _f(max(values), digits)
    return lo if lo == hi else f"{lo} to {hi}"


def _texts(analysis: Mapping[str, Any], duration: float) -> dict[str, str]:
    """Plain statements of what the numbers show; every qualitative word is conditional
    on a number stated next to it."""
    c1 = analysis["claim1"]
    mj1 = [x for k, x in c1.items() if k.endswith("mujoco")]
    last = [x["position_rms_last10s_m"] for x in mj1]
    trend = [x["trend_ratio"] for x in mj1]
    share = [min(x["e_variance_share_at_omega"][:2]) for x in mj1]
    amp = [max(x["e_amplitude_at_omega_last10s"][:2]) for x in mj1]
    amp_ratio = [
        a / b
        for x in mj1
        if x["e_amplitude_at_omega_previous10s"] is not None
        for a, b in zip(
            x["e_amplitude_at_omega_last10s"][:2],
            x["e_amplitude_at_omega_previous10s"][:2],
            strict=True,
        )
    ]
    if max(trend) < 0.7:
        state = "still falling fast at the end of the run"
    elif max(trend) < 0.95:
        state = "still falling, slowly"
    else:
        state = "no longer falling: it has settled to a bounded residual"
    t1 = (
        f"On MuJoCo the distance to the reference falls from "
        f"{_span([x['position_rms_first10s_m'] for x in mj1])} m RMS in the first 10 s to "
        f"{_span(last)} m RMS in the last 10 s (ratio "
        f"{_span([x['ratio_last_to_first'] for x in mj1])}). The trend ratio of the final "
        f"window is {_span(trend)}: the error is {state}. At least {_f(min(share), 2)} of "
        f"the variance of e1 and of e2 in the last 10 s is at the disturbance frequency "
        f"({_f(mj1[0]['omega_rad_s'])} rad/s), with amplitudes up to {_f(max(amp))} m"
        + (
            f", {_span(amp_ratio)} times their amplitude in the 10 s before: what falls is "
            "the slow part of the error, while the oscillation forced by tau_d decays by at "
            f"most {_f(100 * (1 - min(amp_ratio)), 2)}% per 10 s. "
            if amp_ratio
            else " (too short a run to compare its amplitude with an earlier window). "
        )
        + "Eqs. 33-34 only prove ultimate boundedness of s (docs/errata.md#ultimate-boundedness) "
        "and the paper's "
        "own disturbance violates its assumption tau_d' = 0, so a forced residual is what "
        "the analysis allows; the analytic plant shows the same numbers (rows '-analytic'), "
        "so this is the controller, not MuJoCo."
    )
    c2 = {k: x for k, x in analysis["claim2"].items() if k.endswith("mujoco")}
    rel = [v for x in c2.values() for v in x["relative_error_rms"]]
    gain = [v for x in c2.values() for v in x["gain"]]
    lag = [v for x in c2.values() for v in x["lag_rad"]]
    canc = analysis["cancellation"]["i-mujoco"]
    t2 = (
        f"On MuJoCo, over the last 10 s, the estimation error is {_span(rel)} of the tau_d "
        f"RMS ({_f(10 / math.sqrt(2))} N m for the paper's amplitude 10)"
        + ("; an estimate of zero would score 1.0. " if max(rel) > 1.0 else ". ")
        + f"At {_f(mj1[0]['omega_rad_s'])} rad/s the estimate has gain {_span(gain)} and lags "
        f"by {_span(lag)} rad ({_span([math.degrees(x) for x in lag])} deg). A linearised "
        "analysis of the printed gains (docs/errata.md#estimator-bandwidth) puts the "
        "estimator's bandwidth below 3 rad/s, hence lag and undershoot; "
        + (
            "that is what is measured, and by a wide margin."
            if max(lag) > 0.1 or min(gain) < 0.9
            else "the measurement does not show it."
        )
        + " The disturbance is nonetheless rejected, by the rest of the control law: in "
        f"case i the feedback K s cancels {_f(canc['tau_fb'])} of tau_d (R / L), the "
        f"equivalent control {_f(canc['tau_eq'])}, the estimate {_f(canc['tau_comp'])}. "
        "With the printed gains and this implementation (the e_v'' term of eq. 22 realised "
        f"as `{analysis['realisation']}`, docs/modelling.md#eq-22-realisation), Fig. 5 is not "
        "reproduced; the analytic "
        "plant gives the same numbers."
    )
    c3 = analysis["claim3"]["mujoco"]
    corners = {k: x for k, x in c3.items() if not k.startswith("case_i")}
    corr = [v for x in corners.values() for v in x["correlation"]]
    rd = [v for x in corners.values() for v in x["relative_rms_difference"]]
    ncorr = [v for x in corners.values() for v in x["net_correlation"]]
    nrd = [v for x in corners.values() for v in x["net_relative_rms_difference"]]
    cm = c3["case_i_correlation_with_minus_tau_d"]
    nr = c3["case_i_net_rms_over_total_rms"]
    base = analysis["summaries"]["i-mujoco"][RANK.name]
    ii = [
        s[RANK.name] / base
        for k, s in analysis["summaries"].items()
        if k.startswith("ii") and k.endswith("mujoco")
    ]
    t3 = (
        f"On MuJoCo the case ii torques correlate with case i at {_span(corr)} with an RMS "
        f"difference of {_span(rd)} of case i's RMS. This similarity is mostly the "
        f"disturbance: case i's torque correlates with -tau_d at {_f(cm)} (R / L), and the "
        f"net torque tau + tau_d is only {_f(nr)} of the total RMS. The net torques, which "
        f"carry the robot's dynamics, correlate at {_span(ncorr)} and differ by {_span(nrd)} "
        "of case i's net RMS: the controller does react to the mass and inertia (as it "
        "must); the disturbance compensation dominates the total. Tracking is indeed "
        f"insensitive to the plant: the last-10 s position error RMS of the corners is "
        f"{_span(ii)} times that of case i."
    )
    dh = analysis["d_hat"]
    finals = [x["final_m"] for x in dh.values()]
    changes = [abs(x["change_last10s_m"]) for x in dh.values()]
    d = next(iter(dh.values()))["d_m"]
    moving = (
        "has settled"
        if max(changes) < 1e-3
        else f"is still drifting (by up to {_f(max(changes))} m over the last 10 s)"
    )
    t4 = (
        f"d_hat ends at {_span(finals)} m against the plant's d = {_f(d)} m and {moving}. "
        "Eqs. 11/27 drive e1 + d_hat (1 - cos e3) and sin e3 to zero, not d_hat - d "
        "(docs/errata.md#d_hat-limit), and the tracking errors that remain are small, so d_hat' is "
        "small and d_hat stays wherever the transient left it"
        + (", here with the wrong sign" if max(finals) < 0 < d else "")
        + ". The paper does not claim that d_hat converges to d and does not show d_hat."
    )
    er = analysis["erratum"]
    t5 = (
        "The printed eq. 10, d_hat' = (u_r cos e3 - u)(1 - cos e3) + u_r sin^2 e3, does not "
        "give eq. 11 from eqs. 8-9; requiring eq. 11 gives a minus before u_r sin^2 e3. "
        f"Every run above uses the `{analysis['d_hat_law']}` law. Case i on the analytic "
        f"plant started with d_hat(0) = {_f(er['d_hat0'])} m (> d), "
        f"{_f(duration)} s: "
        + "; ".join(
            f"`{law}` law: position RMS last 10 s {_f(x[RANK.name])} m, "
            f"d_hat final {_f(x['d_hat_final_m'])} m"
            + (f", diverged ({x['divergence_reason']})" if x["diverged"] else "")
            for law, x in er["runs"].items()
        )
        + "."
    )
    return {"claim1": t1, "claim2": t2, "claim3": t3, "d_hat": t4, "erratum": t5}


# --------------------------------------------------------------------------- entry point
def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("wmr-mujoco", "mujoco", "numpy", "matplotlib"):
        try:
            out[pkg] = version(pkg)
        except Exception:  # pragma: no cover - an uninstalled package
            out[pkg] = "?"
    return out


def _one(
    case: Case, plant: str, out: Path, duration: float | None, echo: bool, resume: bool = False
) -> CaseRun:
    """Run one case on one plant into ``out/runs/<case>-<plant>/`` (with ``resume``, read
    it back instead when the folder holds it whole: :func:`_kept`)."""
    scn = config.load(case.scenario).with_overrides(dict(case.sets))
    if duration is not None:
        scn = scn.with_overrides({"sim.duration": duration})
    run_dir = out / "runs" / f"{case.label}-{plant}"
    mujoco = plant == "mujoco"
    omega = disturbance_omega(scn.disturbance_terms)
    kept = _kept(run_dir, scn, mujoco) if resume else None
    if kept is not None:
        summary, signals = kept
        figures = plot_run(run_dir / "run.mcap", run_dir / "plots")
        if echo:
            print(f"  {case.label:>16} {plant:>8}: kept from {run_dir}", flush=True)
        return CaseRun(case, plant, run_dir, summary, signals, figures, omega, scn.robot.d)
    clear_run_outputs(run_dir)  # what an interrupted attempt left there
    outcome = runner.run(scn, run_dir, plant=plant, log=mujoco)
    if outcome.result.interrupted:  # the reproduction stops here: --resume completes it
        raise KeyboardInterrupt
    figures = plot_run(run_dir / "run.mcap", run_dir / "plots") if mujoco else []
    summary = {**outcome.summary.as_json(), "control_dt_s": scn.sim.control_dt}
    if echo:
        print(
            f"  {case.label:>16} {plant:>8}: position RMS last 10 s "
            f"{_f(summary[RANK.name])} m "
            f"({_f(summary['wall_time_s'])} s wall)",
            flush=True,
        )
    signals = dict(outcome.result.signals or {})
    return CaseRun(case, plant, run_dir, summary, signals, figures, omega, scn.robot.d)


def _kept(
    run_dir: Path, scn: config.Scenario, mujoco: bool
) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """``(summary, signals)`` of a whole MuJoCo run of ``scn`` in ``run_dir`` (its summary
    says so, and its log reads back with as many steps), else ``None`` (run it again). An
    analytic run keeps no log: it always runs again, in about a second."""
    if not mujoco or not run_dir.is_dir():
        return None
    try:
        summary = json.loads((run_dir / "summary.json").read_text("utf-8"))
        log = load(run_dir / "run.mcap")
    except (OSError, ValueError):  # missing, cut short, not JSON, not a log (LogError)
        return None
    if not isinstance(summary, dict) or summary.get("interrupted"):
        return None
    steps = len(log.rows)
    whole = steps == scn.sim.n_steps() or (summary.get("diverged") and steps > 0)
    if not whole or summary.get("scenario") != scn.name or summary.get("duration_s") is None:
        return None
    return {**summary, "control_dt_s": scn.sim.control_dt}, dict(log.signals())


def _erratum_runs(duration: float) -> dict[str, object]:
    """Case i on the analytic plant from d_hat(0) = 2 d under both laws of eq. 10."""
    scn = config.load("paper-disturbance").with_overrides({"sim.duration": duration})
    d_hat0 = 2.0 * scn.robot.d
    runs = {}
    for law in ("printed", "corrected"):
        s = scn.with_overrides(
            {"controller.kinematic.d_hat_law": law, "controller.kinematic.d_hat0": d_hat0}
        )
        runs[law] = runner.run(s, plant="analytic").summary.as_json()
    return {"d_hat0": d_hat0, "runs": runs}


def _mujoco(per_run: Mapping[str, Any]) -> list[Any]:
    """The entries of the MuJoCo runs (keys ``<case>-mujoco``): what the verdicts judge."""
    return [v for k, v in per_run.items() if k.endswith("mujoco")]


def reproduce(
    out_dir: Path, *, echo: bool = False, duration: float | None = None, resume: bool = False
) -> Path:
    """Run case i and the case ii corners on both plants and write ``out_dir/REPORT.md``.

    Args:
        out_dir: output folder (created if missing). Like ``run.mcap``, an earlier
            reproduction is never overwritten: ``FileExistsError`` if ``out_dir`` already
            holds ``REPORT.md`` or ``runs/`` (unless ``resume``).
        echo: print progress and the verdicts.
        duration: simulated time per run (s); default the scenarios' own (60 s). At
            least 12 s, so that the first and the last 10 s are distinct windows.
        resume: complete the reproduction in ``out_dir`` (module docstring): give the
            ``duration`` it was started with.

    Returns:
        The path of ``REPORT.md``.

    Raises:
        KeyboardInterrupt: a run was interrupted (Ctrl-C): the runs before it are kept.
    """
    out = Path(out_dir)
    if duration is not None and duration < 12.0:
        raise ValueError(f"duration must be at least 12 s, got {duration!r}")
    for existing in (out / "REPORT.md", out / "runs"):
        if existing.exists() and not resume:
            raise FileExistsError(
                f"refusing to overwrite an earlier reproduction: {existing} exists (complete "
                "one cut short with --resume)"
            )
    out.mkdir(parents=True, exist_ok=True)
    if echo:
        print(f"reproducing the paper's cases in {out}/ ({len(CASES) * len(PLANTS)} runs)")
    runs = [_one(c, p, out, duration, echo, resume) for c in CASES for p in PLANTS]
    dur = float(runs[0].summary["duration_s"]) if duration is None else float(duration)
    scn0 = config.load(CASES[0].scenario)
    analysis: dict[str, Any] = {
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "versions": _versions(),
        "duration_s": dur,
        "d_hat_law": scn0.controller.kinematic.d_hat_law,
        "controller_model": scn0.controller.model,
        "realisation": scn0.controller.torque.realisation,
        "analytic_model": scn0.analytic_model,
        "plant_params": {},
        "summaries": {},
        "claim1": {},
        "claim2": {},
        "d_hat": {},
        "cancellation": {},
    }
    for r in runs:
        key = f"{r.case.label}-{r.plant}"
        scn = config.load(r.case.scenario).with_overrides(dict(r.case.sets))
        analysis["plant_params"][key] = scn.robot.as_dict()
        analysis["summaries"][key] = r.summary
        analysis["claim1"][key] = claim_tracking(r, dur)
        analysis["claim2"][key] = claim_estimate(r, dur)
        analysis["d_hat"][key] = d_hat_summary(r, dur)
        analysis["cancellation"][key] = cancellation(r)
    analysis["claim3"] = {p: claim_torques(runs, p) for p in PLANTS}
    analysis["erratum"] = _erratum_runs(dur)
    analysis["verdicts"] = {
        "claim1": verdict_tracking(
            [v for k, v in analysis["claim1"].items() if k.endswith("mujoco")]
        ),
        "claim2": verdict_estimate(
            [v for k, v in analysis["claim2"].items() if k.endswith("mujoco")]
        ),
        "claim3": verdict_torques(analysis["claim3"]["mujoco"]),
    }
    analysis["text"] = _texts(analysis, dur)
    figures = _figures(runs, out / "figures", dur)
    analysis["figures"] = {k: _rel(p, out) for k, p in figures.items()}
    command = (
        f"wmr reproduce --out {out}"
        if duration is None
        else f"python -c 'from wmr_mujoco.reproduce import reproduce; "
        f'reproduce(Path("{out}"), duration={duration:g})\''
    )
    if duration is None and sys.argv and Path(sys.argv[0]).name == "wmr":
        command = " ".join(["wmr", *sys.argv[1:]])
    analysis["command"] = command
    report = out / "REPORT.md"
    write_text(report, _report(out, runs, analysis, figures, dur, command))
    write_json(out / "reproduce.json", analysis)
    if echo:
        for claim, verdict in analysis["verdicts"].items():
            print(f"{claim}: {verdict}")
        print(f"wrote {report}")
    return report
