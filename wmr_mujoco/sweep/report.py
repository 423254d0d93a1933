"""What a batch leaves besides its database: ``results.csv``, ``summary.json`` and figures.

- ``results.csv``: one row per recorded run in plan order: ``run_id``, a column per varied
  key (named by the key), ``seed``, ``status``, ``error`` and the summary metrics.
- ``summary.json``: counts by status, the worst ok run, min/mean/median/max of every
  metric over the ok runs, the diverged and failed runs.
- ``plots/*.png`` (a complete batch only): the main metrics (:data:`PLOT_METRICS`) over
  the varied keys: heat maps when exactly two keys vary on a grid or list, line plots when
  one does, scatter plots otherwise.

This module says what the figures show (:func:`figures`); :mod:`wmr_mujoco.plotter` draws
them, through a :class:`~wmr_mujoco.plotter.Plotter`: a helper process started with the
batch (by ``wmr batch`` before its own imports), which imports matplotlib while the runs go
on and then draws the figures on every core, so neither the import nor the drawing stands
alone at the end of a batch.
"""

from __future__ import annotations

import csv
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

from wmr_mujoco.analysis.identify import PLOT_METRICS as IDENTIFY_METRICS
from wmr_mujoco.outputs import text_file, write_json
from wmr_mujoco.plotter import FigureSpec, Plotter, Row, draw_all, finite_number
from wmr_mujoco.sim.summary import RANK, showing
from wmr_mujoco.sweep.plan import VarySpec
from wmr_mujoco.sweep.store import EXECUTION_COLUMNS, METRIC_COLUMNS, STATUSES, ResultStore

#: (summary key, columns, unit) of the metrics drawn in the plots (those that show in
#: ``plot``, :mod:`wmr_mujoco.sim.summary`).
PLOT_METRICS: tuple[tuple[str, tuple[str, ...], str], ...] = tuple(
    (m.name, m.columns, m.unit) for m in showing("plot")
)


# --------------------------------------------------------------------------- CSV, summary
def csv_columns(varied: Sequence[str], rows: Sequence[Row]) -> list[str]:
    """``run_id``, the varied keys, ``seed``, ``status``, ``error``, the metrics, then any
    other column of the rows (a metric the summary gained), sorted."""
    cols = ["run_id", *varied, "seed", "status", "error", *METRIC_COLUMNS]
    extra = sorted({k for r in rows for k in r} - set(cols) - set(EXECUTION_COLUMNS))
    return cols + extra


def export_csv(rows: Sequence[Row], varied: Sequence[str], path: Path) -> Path:
    """``results.csv`` of ``rows`` (the store's, in plan order), written atomically."""
    cols = csv_columns(varied, rows)
    with text_file(path, newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow(["" if r.get(c) is None else r.get(c) for c in cols])
    return path


def summarize_batch(
    rows: Sequence[Row], varied: Sequence[str], definition: Mapping[str, Any], total: int
) -> dict[str, object]:
    """``summary.json``: counts by status, the worst ok run by the metric that ranks runs
    (:data:`~wmr_mujoco.sim.summary.RANK`), min/mean/median/max of each metric over ok runs,
    and the ids of diverged and failed runs."""
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    ok = [r for r in rows if r["status"] == "ok"]
    metrics: dict[str, dict[str, float | int]] = {}
    for col in METRIC_COLUMNS:
        vals = [float(r[col]) for r in ok if finite_number(r.get(col))]
        if col in ("diverged", "interrupted") or not vals:
            continue
        metrics[col] = {
            "min": min(vals),
            "mean": statistics.fmean(vals),
            "median": statistics.median(vals),
            "max": max(vals),
            "n": len(vals),
        }
    key = RANK.name
    scored = [r for r in ok if finite_number(r.get(key))]
    worst = max(scored, key=lambda r: r[key]) if scored else None

    def brief(r: Row) -> dict[str, object]:
        return {"run_id": r["run_id"], **{k: r.get(k) for k in varied}}

    return {
        "batch": dict(definition),
        "runs_planned": total,
        "runs_recorded": len(rows),
        "complete": len(rows) == total,
        "counts": counts,
        "worst_run": None if worst is None else {**brief(worst), key: worst[key]},
        "metrics": metrics,
        "diverged_runs": [
            {**brief(r), "reason": r.get("divergence_reason")}
            for r in rows
            if r["status"] == "diverged"
        ],
        "error_runs": [
            {**brief(r), "error": r.get("error")} for r in rows if r["status"] == "error"
        ],
    }


# --------------------------------------------------------------------------- figures
def figures(rows: Sequence[Row], specs: Sequence[VarySpec], out: Path) -> list[FigureSpec]:
    """The figures of a batch (module docstring), one per metric of :data:`PLOT_METRICS`,
    and of the identification's (``wmr batch --identify``) when the rows hold them."""
    keys = tuple(s.key for s in specs)
    grid_only = not any(s.monte_carlo for s in specs)
    if grid_only and len(keys) == 2:
        kind: Literal["heatmap", "line", "scatter"] = "heatmap"
    elif len(keys) == 1:
        kind = "line" if grid_only else "scatter"
    else:
        kind = "scatter"
    held = {k for r in rows for k, v in r.items() if v is not None}
    metrics = [*PLOT_METRICS, *(m for m in IDENTIFY_METRICS if set(m[1]) <= held)]
    return [
        FigureSpec(kind, out / f"{kind}_{name}.png", keys, name, cols, unit, tuple(rows))
        for name, cols, unit in metrics
    ]


def write_plots(
    rows: Sequence[Row], specs: Sequence[VarySpec], out: Path, *, processes: int = 1
) -> list[Path]:
    """Draw the batch's figures into ``out`` (created), on up to ``processes`` forked
    processes; the PNGs' paths in :data:`PLOT_METRICS` order."""
    return draw_all(figures(rows, specs, out), processes=processes)


def write_outputs(
    store: ResultStore,
    specs: Sequence[VarySpec],
    out: Path,
    total: int,
    *,
    plots: bool = True,
    plotter: Plotter | None = None,
) -> tuple[dict[str, Any], list[Path]]:
    """``results.csv``, ``summary.json`` and, for a complete batch with ``plots``,
    ``plots/`` (drawn by ``plotter`` when given): the summary and the files written."""
    rows = store.rows()
    files = [export_csv(rows, store.varied, out / "results.csv")]
    summary = summarize_batch(rows, store.varied, store.definition, total)
    write_json(out / "summary.json", summary)
    files.append(out / "summary.json")
    if plots and summary["complete"] and rows:
        todo = figures(rows, specs, out / "plots")
        files.extend(plotter.draw_all(todo) if plotter is not None else draw_all(todo))
    return summary, files
