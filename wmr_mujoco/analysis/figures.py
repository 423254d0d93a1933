"""The paper's figures 3-9 for one run, drawn from its MCAP log alone.

The paper shows, for case (i) and again for case (ii): the trajectory against the
reference and the tracking errors (figs. 3, 7), the velocities against their commands
(figs. 4, 8), the disturbance against its estimate (figs. 5, 9) and the wheel torques
(fig. 6). One run gives one case, so :func:`plot_run` writes one file per kind of figure:

``trajectory.png``      x-y path of Pc against the reference path (m)
``errors.png``          e1, e2 (m) and e3 (rad) of eq. 5 against time
``velocities.png``      u against u* (m/s) and w against w* (rad/s)
``disturbance.png``     tau_d against its estimate tau_d_hat (eq. 23), right and left (N m)
``torques.png``         applied wheel torques, right and left (N m)
``d_hat.png``           the estimate d_hat (eq. 10) against the plant's d (m)
``sliding_surface.png`` s1, s2 of eq. 12

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas, never
through pyplot, so nothing needs a display and no figure outlives the call.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from wmr_mujoco.interrupts import usable_cpus
from wmr_mujoco.outputs import save_figure
from wmr_mujoco.plotter import map_forked
from wmr_mujoco.recording import REFERENCE_RGBA, TRAVELLED_RGBA, Log, LogError, load

__all__ = ["FIGURE_FILES", "plot_run"]

FIGURE_FILES: tuple[str, ...] = (
    "trajectory.png",
    "errors.png",
    "velocities.png",
    "disturbance.png",
    "torques.png",
    "d_hat.png",
    "sliding_surface.png",
)
"""File names written by :func:`plot_run`, in order."""

# Reference / commanded / estimated quantities in the reference colour (as in Foxglove's
# scene), true or applied ones in the travelled-path colour.
_REF = REFERENCE_RGBA[:3]
_TRUE = TRAVELLED_RGBA[:3]
_DPI = 120


def stacked_figure(
    rows: int,
    title: str,
    height: float,
    *,
    cols: int = 1,
    width: float = 8.0,
    dpi: int = _DPI,
    sharex: bool = True,
) -> tuple[Figure, list[Axes]]:
    """A headless (Agg) figure of ``rows x cols`` gridded panels (sizes in inches).

    With ``sharex`` (one column only) the panels share the x axis (time) and only the
    bottom one is labelled. Also used by :mod:`wmr_mujoco.compare` and
    :mod:`wmr_mujoco.reproduce`.
    """
    fig = Figure(figsize=(width, height), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(rows * cols)]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if sharex and cols == 1:
        for ax in axes[:-1]:
            ax.sharex(axes[-1])
            ax.tick_params(labelbottom=False)
    fig.suptitle(title)
    return fig, axes


def _legend(ax: Axes) -> None:
    """The legend right of the panel: it never hides a curve, and costs nothing to place
    (``loc="best"`` scans every point of every line: seconds for a 60 s run at 1 kHz)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _save(fig: Figure, path: Path) -> Path:
    # zlib level 1: a tenth larger files than the default 6, written noticeably sooner.
    return save_figure(fig, path, pil_kwargs={"compress_level": 1})


def _title(log: Log, title: str | None) -> str:
    if title is not None:
        return title
    scenario = log.metadata.get("scenario", {})
    return scenario.get("name") or log.path.stem


def _true_d(log: Log) -> float | None:
    text = log.metadata.get("wmr.recording", {}).get("d_m")
    if text is None:
        return None
    try:
        d = float(json.loads(text))
    except (ValueError, TypeError):
        raise LogError(
            f"{log.path}: wmr.recording metadata record: d_m = {text[:40]!r} is not a number"
        ) from None
    return d


Signals = Mapping[str, NDArray[np.float64]]


def _trajectory(sig: Signals, name: str, d: float | None) -> Figure:
    """Figs. 3a, 7a: the tracked point is Pc for both robot and reference."""
    fig = Figure(figsize=(7.0, 6.0), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(sig["q_r"][:, 0], sig["q_r"][:, 1], "--", color=_REF, label="reference $(x_r, y_r)$")
    ax.plot(sig["pose"][:, 0], sig["pose"][:, 1], color=_TRUE, label="robot $(x, y)$ of Pc")
    if len(sig["pose"]):
        ax.plot(*sig["q_r"][0, :2], "o", color=_REF, label="reference start")
        ax.plot(*sig["pose"][0, :2], "s", color=_TRUE, label="robot start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(xlabel="x (m)", ylabel="y (m)", title=f"{name}: trajectory")
    ax.grid(True, alpha=0.3)
    _legend(ax)
    return fig


def _errors(sig: Signals, name: str, d: float | None) -> Figure:
    """Figs. 3b, 7b."""
    fig, axes = stacked_figure(3, f"{name}: tracking errors (eq. 5)", 6.5)
    for ax, i, label in zip(axes, range(3), ("$e_1$ (m)", "$e_2$ (m)", "$e_3$ (rad)"), strict=True):
        ax.plot(sig["t"], sig["e"][:, i], color=_TRUE)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(label)
    axes[-1].set_xlabel("time (s)")
    return fig


def _velocities(sig: Signals, name: str, d: float | None) -> Figure:
    """Figs. 4, 8: the velocities against the kinematic command."""
    fig, axes = stacked_figure(2, f"{name}: velocities and commands (eq. 9)", 5.5)
    for ax, i, sym, unit in zip(axes, range(2), ("u", "w"), ("m/s", "rad/s"), strict=True):
        ax.plot(sig["t"], sig["v_star"][:, i], "--", color=_REF, label=f"${sym}^*$")
        ax.plot(sig["t"], sig["v"][:, i], color=_TRUE, label=f"${sym}$")
        ax.set_ylabel(f"${sym}$ ({unit})")
        _legend(ax)
    axes[-1].set_xlabel("time (s)")
    return fig


def _disturbance(sig: Signals, name: str, d: float | None) -> Figure:
    """Figs. 5, 9: the disturbance and its estimate."""
    fig, axes = stacked_figure(2, f"{name}: disturbance and estimate (eq. 23)", 5.5)
    for ax, i, side in zip(axes, range(2), ("right", "left"), strict=True):
        ax.plot(sig["t"], sig["tau_d"][:, i], color=_TRUE, label=rf"$\tau_d$ {side}")
        ax.plot(sig["t"], sig["tau_d_hat"][:, i], "--", color=_REF, label=rf"$\hat\tau_d$ {side}")
        ax.set_ylabel(f"{side} wheel (N m)")
        _legend(ax)
    axes[-1].set_xlabel("time (s)")
    return fig


def _torques(sig: Signals, name: str, d: float | None) -> Figure:
    """Fig. 6: the wheel torques."""
    fig, axes = stacked_figure(2, f"{name}: wheel torques", 5.5)
    for ax, i, side in zip(axes, range(2), ("right", "left"), strict=True):
        ax.plot(sig["t"], sig["tau"][:, i], color=_TRUE, label=rf"$\tau$ {side} (applied)")
        ax.set_ylabel(f"{side} wheel (N m)")
        _legend(ax)
    axes[-1].set_xlabel("time (s)")
    return fig


def _d_hat(sig: Signals, name: str, d: float | None) -> Figure:
    """The adaptive estimate of d (eq. 10): it need not converge to d
    (docs/errata.md#d_hat-limit)."""
    fig, axes = stacked_figure(1, f"{name}: estimate of d (eq. 10)", 4.0)
    axes[0].plot(sig["t"], sig["d_hat"], color=_REF, label=r"$\hat d$")
    if d is not None:
        axes[0].axhline(d, color=_TRUE, ls=":", label=f"plant $d$ = {d:g} m")
    axes[0].set(xlabel="time (s)", ylabel=r"$\hat d$ (m)")
    _legend(axes[0])
    return fig


def _sliding_surface(sig: Signals, name: str, d: float | None) -> Figure:
    """The sliding surface (eq. 12)."""
    fig, axes = stacked_figure(2, f"{name}: sliding surface (eq. 12)", 5.5)
    for ax, i in zip(axes, range(2), strict=True):
        ax.plot(sig["t"], sig["s"][:, i], color=_TRUE)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(f"$s_{i + 1}$")
    axes[-1].set_xlabel("time (s)")
    return fig


_FIGURES: dict[str, tuple[Callable[[Signals, str, float | None], Figure], tuple[str, ...]]] = {
    "trajectory.png": (_trajectory, ("q_r", "pose")),
    "errors.png": (_errors, ("t", "e")),
    "velocities.png": (_velocities, ("t", "v_star", "v")),
    "disturbance.png": (_disturbance, ("t", "tau_d", "tau_d_hat")),
    "torques.png": (_torques, ("t", "tau")),
    "d_hat.png": (_d_hat, ("t", "d_hat")),
    "sliding_surface.png": (_sliding_surface, ("t", "s")),
}
"""Each figure's drawing and the signals it reads."""

assert tuple(_FIGURES) == FIGURE_FILES


def _draw(task: tuple[str, Path, str, float | None, Signals]) -> Path:
    file, path, name, d, sig = task
    return _save(_FIGURES[file][0](sig, name, d), path)


def plot_run(
    log_or_path: Log | str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    title: str | None = None,
) -> list[Path]:
    """Write the run's figures as PNG files (see the module docstring for the list), on
    every core (one figure each at a time; ``wmr_mujoco.plotter.map_forked``).

    Args:
        log_or_path: a :class:`~wmr_mujoco.recording.Log` or the path of a ``.mcap`` file.
        out_dir: directory for the PNGs (created if missing); existing files are replaced.
        title: prefix of every figure title; default the scenario name from the log's
            ``scenario`` metadata record, else the file name.

    Returns:
        The written paths, in the order of :data:`FIGURE_FILES`.
    """
    log = log_or_path if isinstance(log_or_path, Log) else load(log_or_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sig = log.signals()
    name, d = _title(log, title), _true_d(log)
    tasks = [
        (file, out / file, name, d, {k: sig[k] for k in keys})
        for file, (_, keys) in _FIGURES.items()
    ]
    return map_forked(_draw, tasks, processes=usable_cpus())
