"""The report of ``wmr identify RUN.mcap``: ``identify.json``, ``identify.md`` and figures.

:func:`identify_log` reads a log, identifies its plant (:func:`~wmr_mujoco.analysis.identify.
identify`, on the plant and robot the log's own scenario names) and writes, in ``out_dir``:

``identify.json``        by parameter name (``m``, ``I``, ``d``, ...): estimate, 95 % interval,
                         logged truth, error, whether the interval covers the truth, the
                         adaptive estimate (``d_hat`` for ``d``), identified or why not; then
                         the window, the excitation (condition number), the fit's residuals
                         and the model check, and the refinement's line
``identify.md``          the same as a table, for a reader
``identify_fit.png``     the force and moment lines of eq. 2: measured, fitted, residual
``identify_estimates.png`` each estimate with its interval beside the truth (and ``d_hat``)
``identify_d_hat.png``   the adaptive ``d_hat`` (eq. 10) over the run against the true ``d``
                         and the identified ``d`` over its window

Every file is written under a temporary name and renamed into place, after the whole
identification has run: a bad window, a log cut short or rows holding NaN leave nothing
behind, and a run stopped meanwhile leaves no half file.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from wmr_mujoco.analysis.compare import LoggedRun, logged_run
from wmr_mujoco.analysis.figures import stacked_figure
from wmr_mujoco.analysis.identify import (
    DEFAULT_PARAMS,
    MAX_CONDITION,
    MIN_EXCITATION,
    PARAMETERS,
    Identification,
    IdentifyError,
    identify,
    quadrature_of,
)
from wmr_mujoco.analysis.identify_sysid import Refinement, refine
from wmr_mujoco.outputs import OutputError, made_whole, prepare_dir, write_json
from wmr_mujoco.recording import LogError, load

__all__ = ["FIGURES", "identify_log", "identify_run"]

FIGURES: tuple[str, ...] = ("identify_fit.png", "identify_estimates.png", "identify_d_hat.png")
"""The figures :func:`identify_log` writes, in order."""

_DPI = 120


def identify_run(
    run: LoggedRun,
    *,
    params: Iterable[str] = DEFAULT_PARAMS,
    window: tuple[float | None, float | None] = (None, None),
) -> Identification:
    """:func:`~wmr_mujoco.analysis.identify.identify` on a log read by
    :func:`~wmr_mujoco.analysis.compare.logged_run`, on its own plant and robot.

    Raises:
        IdentifyError: the log lacks a signal the fit needs, or see ``identify``.
    """
    missing = sorted({"v", "tau", "tau_d", "wheel_speed"} & set(_missing(run)))
    if missing:
        raise IdentifyError(f"the log holds no {', '.join(missing)} "
                            "(written by an older wmr-mujoco?)")  # fmt: skip
    quadrature = quadrature_of(run.plant, run.substeps)
    return identify(run.signals, run.params, run.control_dt, params=params, window=window,
                    quadrature=quadrature)  # fmt: skip


def _missing(run: LoggedRun) -> list[str]:
    """The signals of the log that are NaN from the first row to the last."""
    return [name for name, values in run.signals.items()
            if len(values) and not np.isfinite(values).any()]  # fmt: skip


def identify_log(
    path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
    *,
    params: Iterable[str] = DEFAULT_PARAMS,
    window: tuple[float | None, float | None] = (None, None),
    refinement: bool = True,
    echo: bool = False,
) -> dict[str, object]:
    """Identify the plant of the log at ``path`` and write the report (module docstring).

    Args:
        path: a ``run.mcap``.
        out_dir: the report's folder (default: ``identify/`` beside the log), created.
        params: the parameters to estimate (:data:`~wmr_mujoco.analysis.identify.PARAMETERS`).
        window: ``(t0, t1)`` (s), either end ``None`` for the log's.
        refinement: refine ``m``, ``I``, ``d`` with ``mujoco.sysid`` on the log's MuJoCo
            model (:mod:`~wmr_mujoco.analysis.identify_sysid`) when it can.
        echo: print the table and where the report is.

    Returns:
        The content of ``identify.json``.

    Raises:
        IdentifyError: the window or the rows cannot be used (nothing is written).
        LogError: not a readable log of this project (nothing is written).
        OutputError: ``out_dir`` cannot be written.
    """
    try:
        log = load(path)
        run = logged_run(log)
    except LogError:
        raise
    except ValueError as exc:  # a log that does not explain itself (names the file)
        raise IdentifyError(str(exc)) from None
    try:
        ident = identify_run(run, params=params, window=window)
    except IdentifyError as exc:
        raise IdentifyError(f"{run.path}: {exc}") from None
    out = prepare_dir(out_dir if out_dir is not None else Path(run.path).parent / "identify")
    if refinement:
        xml = log.attachments.get("model.xml")
        refined = refine(run, ident, None if xml is None else xml.decode("utf-8"))
    else:
        refined = Refinement("refinement with mujoco.sysid: not asked for (--no-refine)", {})
    report = _report(run, ident, refined)
    figures = {
        "identify_fit.png": lambda: _plot_fit(ident, run.scenario.name),
        "identify_estimates.png": lambda: _plot_estimates(ident, run.scenario.name),
        "identify_d_hat.png": lambda: _plot_d_hat(run, ident),
    }
    for name, draw in figures.items():
        _save(draw(), out / name)
    _write_text(out / "identify.md", _markdown(report))
    write_json(out / "identify.json", report)
    if echo:
        print(_table(report))
        print(report["excitation"]["line"])
        print(report["refinement"]["line"])
        if refined.estimates:
            print(_table(report, refined=True))
        print(f"outputs in {out}/")
    return report


# --------------------------------------------------------------------------- the report
def _report(run: LoggedRun, ident: Identification, refined: Refinement) -> dict[str, Any]:
    body = ident.as_dict()
    names = list(ident.estimates)
    line = (
        f"excitation {'sufficient' if ident.excitation_sufficient else 'INSUFFICIENT'}: "
        f"condition number {ident.condition_number:.3g} of the weighted regressor "
        f"(sufficient below {MAX_CONDITION:g}, every parameter excited at least "
        f"{MIN_EXCITATION:g})"
    )
    check = ident.coriolis_check
    if check is not None and "d" in ident.estimates:
        m_c = ident.estimates["m"].estimate if "m" in ident.estimates else ident.held["m"]
        m_c -= 2.0 * run.params.m_w
        gap = abs(check["force_line"] - check["moment_line"])
        check_line = (
            f"model check: c = m_c d fitted on the force line alone {check['force_line']:.6g} "
            f"kg m, on the moment line alone {check['moment_line']:.6g} kg m; the plant departs "
            f"from eq. 2 by about {gap / m_c:.2g} m of d, which the interval does not hold"
        )
    else:
        check_line = "model check: not made (it needs d estimated and no torque bias)"
    return {
        **{name: body[name] for name in names},
        "log": str(run.path),
        "scenario": run.scenario.name,
        "plant": run.plant,
        "control_dt_s": run.control_dt,
        "parameters": {
            p.name: {"unit": p.unit, "doc": p.doc} for p in PARAMETERS if p.name in names
        },
        **{k: v for k, v in body.items() if k not in names},
        "excitation": {"line": line, "sufficient": ident.excitation_sufficient},
        "model_check": check_line,
        "method": (
            "linear least squares on eq. 2 (wmr_mujoco.laws.identification), force and moment "
            "lines weighted by their residual RMS, accelerations by forward difference over "
            "one control period, slipping periods left out; 95 % intervals from a "
            "Newey-West covariance (Andrews AR(1) bandwidth)"
        ),
        "refinement": refined.as_dict(),
        "figures": list(FIGURES),
    }


def _fmt(x: Any, digits: int = 6) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return "-" if math.isnan(x) else f"{x:.{digits}g}"
    return str(x)


def _rows(report: Mapping[str, Any], *, refined: bool = False) -> list[list[str]]:
    """The table of the linear fit, or (``refined``) of the refinement."""
    head = ["parameter", "estimate", "95 % interval", "truth", "error", "covered"]
    head += [] if refined else ["adaptive", "identified"]
    rows = [head]
    source = report["refinement"]["estimates"] if refined else report
    for p in PARAMETERS:
        e = source.get(p.name)
        if e is None:
            continue
        low, high = e["ci95"]
        digits = 10 if refined else 6
        row = [f"{p.name} ({p.unit})", _fmt(e["estimate"], digits),
               f"[{_fmt(low, digits)}, {_fmt(high, digits)}]", _fmt(e["truth"]),
               _fmt(e["error"], 3), _fmt(e["covered"])]  # fmt: skip
        if not refined:
            row += [_fmt(e["adaptive"], 4), "yes" if e["identified"] else f"no: {e['note']}"]
        rows.append(row)
    return rows


def _table(report: Mapping[str, Any], *, refined: bool = False) -> str:
    rows = _rows(report, refined=refined)
    if refined:
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True))
                         for r in rows)  # fmt: skip
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    lines = ["  ".join([*(c.ljust(w) for c, w in zip(r, widths, strict=False)), r[-1]])
             for r in rows]  # fmt: skip
    t0, t1 = report["window_s"]
    lines.insert(0, f"{report['log']}: {report['scenario']} on {report['plant']}, window "
                    f"{t0:g} to {t1:g} s, {report['periods']} rolling periods "
                    f"({report['slipping_periods']} slipping left out)")  # fmt: skip
    return "\n".join(lines)


def _markdown(report: Mapping[str, Any]) -> str:
    rows = _rows(report)
    t0, t1 = report["window_s"]
    out = [
        f"# Identification of the plant: {report['scenario']} ({report['plant']})",
        "",
        f"Log `{report['log']}`, window {t0:g} to {t1:g} s: {report['periods']} rolling "
        f"control periods of {report['control_dt_s']:g} s ({report['slipping_periods']} "
        "with a slipping wheel left out).",
        "",
        "| " + " | ".join(rows[0]) + " |",
        "|" + "---|" * len(rows[0]),
        *("| " + " | ".join(r) + " |" for r in rows[1:]),
        "",
        f"- {report['excitation']['line']}.",
        f"- {report['model_check']}.",
        f"- Residual RMS of the fit: force {_fmt(report['residual_rms'][0], 3)} N, moment "
        f"{_fmt(report['residual_rms'][1], 3)} N m (of {_fmt(report['response_rms'][0], 3)} N "
        f"and {_fmt(report['response_rms'][1], 3)} N m fitted).",
        f"- Held at the scenario's values: {_fmt(report['held']) if report['held'] else 'none'}.",
        f"- Method: {report['method']}; HAC bandwidth {report['hac_bandwidth_periods']} "
        "periods (`docs/identify.md`).",
        f"- {report['refinement']['line']}.",
        *_refined_markdown(report),
        "",
        *(f"![{name}]({name})" for name in report["figures"]),
        "",
    ]
    return "\n".join(out)


def _refined_markdown(report: Mapping[str, Any]) -> list[str]:
    if not report["refinement"]["ran"]:
        return []
    rows = _rows(report, refined=True)
    return ["", "| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0]),
            *("| " + " | ".join(r) + " |" for r in rows[1:])]  # fmt: skip


# --------------------------------------------------------------------------- figures
def _plot_fit(ident: Identification, name: str) -> Figure:
    fig, axes = stacked_figure(4, f"{name}: the two lines of eq. 2, measured and fitted", 9.0)
    t = ident.series["t"]
    meas, fitted = ident.series["measured"], ident.series["fitted"]
    for i, (label, unit) in enumerate((("force", "N"), ("moment about P0", "N m"))):
        ax = axes[2 * i]
        ax.plot(t, meas[:, i], color="k", lw=0.8, label=f"{label}: B (tau + tau_d), less I_w")
        ax.plot(t, fitted[:, i], "--", color="tab:green", lw=0.8, label="fitted regressor")
        ax.set_ylabel(f"{label} ({unit})")
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[2 * i + 1]
        ax.plot(t, meas[:, i] - fitted[:, i], color="tab:green", lw=0.6)
        ax.set_ylabel(f"residual ({unit})")
    axes[-1].set_xlabel("time (s); rolling control periods of the window")
    return fig


def _plot_estimates(ident: Identification, name: str) -> Figure:
    ests = list(ident.estimates.values())
    fig, axes = stacked_figure(len(ests), f"{name}: estimates, 95 % intervals and truth",
                               1.3 * len(ests) + 0.8, sharex=False)  # fmt: skip
    for ax, e in zip(axes, ests, strict=True):
        err = [[e.estimate - e.low], [e.high - e.estimate]] if math.isfinite(e.se) else None
        ax.errorbar([e.estimate], [0], xerr=err, fmt="o", color="tab:green", capsize=4,
                    label="identified, 95 %")  # fmt: skip
        if e.truth is not None:
            ax.plot([e.truth], [0], "kx", ms=9, label="logged truth")
        if e.adaptive is not None:
            ax.plot([e.adaptive], [0], "s", color="tab:orange", label="adaptive d_hat")
        ax.set_yticks([])
        ax.ticklabel_format(axis="x", useOffset=False)
        ax.set_ylabel(e.name)
        ax.set_xlabel(e.unit + ("" if e.identified else "  (not identified)"))
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    return fig


def _plot_d_hat(run: LoggedRun, ident: Identification) -> Figure:
    fig, (ax,) = stacked_figure(1, f"{run.scenario.name}: d_hat (eq. 10) against d", 3.5)
    sig = run.signals
    ax.plot(sig["t"], sig["d_hat"], color="tab:orange", lw=1.0, label="adaptive d_hat")
    truth = sig.get("truth")
    if truth is not None and np.isfinite(truth).all():
        ax.plot(sig["t"], truth[:, 2], "k", lw=1.0, label="true d")
    e = ident.estimates.get("d")
    if e is not None and math.isfinite(e.se):
        t0, t1 = ident.window
        ax.fill_between([t0, t1], e.low, e.high, color="tab:green", alpha=0.3)
        ax.plot([t0, t1], [e.estimate] * 2, color="tab:green", lw=1.5, label="identified d")
    ax.set_ylabel("d (m)")
    ax.set_xlabel("time (s)")
    ax.legend(loc="best", fontsize=8)
    return fig


# --------------------------------------------------------------------------- files
def _save(fig: Figure, path: Path) -> None:
    _atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=_DPI))


def _write_text(path: Path, text: str) -> None:
    _atomic(path, lambda tmp: tmp.write_text(text, "utf-8"))


def _atomic(path: Path, write: Callable[[Path], Any]) -> None:
    """``write`` to a dot-name beside ``path``, renamed into place once complete."""
    try:
        with made_whole(path) as tmp:
            write(tmp)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
