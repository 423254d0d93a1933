"""The heat maps of a stress report (``stress_<metric>.png``): one per effect, controllers
by severity, of a metric or of each run's outcome."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wmr_mujoco.outputs import save_figure


def outcome(cell: Mapping[str, Any]) -> str | None:
    """How a run counts on the outcome map: None (ok), ``error`` (beyond the bound, at the
    motor limit or not), ``diverged`` (whatever the cause), ``missing``."""
    if cell["status"] == "missing":
        return "missing"
    kind = cell.get("broken")
    if kind is None:
        return None
    return "error" if kind in ("error bound", "motor limit") else "diverged"


def heatmaps(report: Mapping[str, Any], path: Path, metric: str | None, label: str) -> Path:
    """One heat map per effect, controllers by severity: ``metric`` on a log scale, or
    (``None``) the outcome of each run."""
    from matplotlib.colors import ListedColormap, LogNorm
    from matplotlib.figure import Figure

    effects = report["effects"]
    ctrls = report["controllers"]
    n = len(effects)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(4.6 * cols, 2.0 + 0.45 * len(ctrls) * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    values = (
        [
            c.get(metric, math.nan)
            for e in effects.values()
            for line in e["runs"].values()
            for c in line
            if c["status"] == "ok"
        ]
        if metric
        else []
    )
    finite = [v for v in values if math.isfinite(v) and v > 0]
    norm = (
        LogNorm(min(finite), max(finite)) if len(finite) > 1 and min(finite) < max(finite) else None
    )
    outcome_map = ListedColormap(["tab:green", "tab:orange", "tab:red", "lightgrey"])
    image = None
    for ax, (name, e) in zip(axes, effects.items(), strict=False):
        grid = np.full((len(ctrls), len(e["severities"])), np.nan)
        for i, ctrl in enumerate(ctrls):
            for j, cell in enumerate(e["runs"][ctrl]):
                if metric is None:
                    how = outcome(cell)
                    grid[i, j] = {None: 0, "error": 1, "diverged": 2, "missing": 3}[how]
                    text = ["ok", "err", "div", "-"][int(grid[i, j])]
                elif cell["status"] == "ok":
                    grid[i, j] = cell[metric]
                    text = f"{cell[metric]:.2g}"
                else:
                    text = "div" if cell["status"] == "diverged" else cell["status"][:4]
                ax.text(j, i, text, ha="center", va="center", fontsize=7)
        if metric is None:
            ax.imshow(grid, cmap=outcome_map, vmin=-0.5, vmax=3.5, aspect="auto")
        else:
            image = ax.imshow(grid, cmap="viridis", norm=norm, aspect="auto")
        ax.set_xticks(range(len(e["severities"])), [f"{v:g}" for v in e["severities"]], fontsize=7)
        ax.set_yticks(range(len(ctrls)), ctrls, fontsize=7)
        unit = f" ({e['unit']})" if e["unit"] else ""
        ax.set_title(f"{name}: {e['key']}{unit}", fontsize=8)
    for ax in axes[n:]:
        ax.set_visible(False)
    if image is not None:
        fig.colorbar(image, ax=list(axes[:n]), label=label, shrink=0.8)
    what = "green ok, orange error beyond" if metric is None else label
    fig.suptitle(
        f"{report['scenario']}: {what}"
        + (f" {report['max_error_m']:g} m, red diverged" if metric is None else "")
        + "; severity grows to the right",
        fontsize=9,
    )
    return save_figure(fig, path, dpi=100)


__all__ = ["heatmaps", "outcome"]
