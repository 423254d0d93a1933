"""The figures of a batch, drawn with matplotlib, in a helper process started early.

:class:`FigureSpec` says what one PNG shows (the rows it reads, the metric's columns, the
varied keys); :func:`draw` draws it (heat map, lines or scatter); :func:`draw_all` draws
several on up to ``processes`` forked processes. What a batch draws is the batch's
business (``wmr_mujoco.sweep.report.figures``); this module knows nothing of batches, so
that it imports no more than numpy: ``wmr batch`` forks its :class:`Plotter` before the
command's own imports (MuJoCo's, the package's), and the plotter imports matplotlib on
the other core while they, the checks and the runs go on.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, TypeVar

import numpy as np

from wmr_mujoco.interrupts import child_signals, forking, mp_context, usable_cpus

_T = TypeVar("_T")
_R = TypeVar("_R")

Row = Mapping[str, Any]
"""A batch's row: a run's varied values, status and summary metrics."""


def finite_number(v: Any) -> bool:
    """Whether ``v`` is a finite int or float (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class FigureSpec:
    """One PNG to draw: a metric's ``columns`` (one panel per wheel) over ``keys``."""

    kind: Literal["heatmap", "line", "scatter"]
    path: Path
    keys: tuple[str, ...]
    name: str
    columns: tuple[str, ...]
    unit: str
    rows: tuple[Row, ...]

    @property
    def label(self) -> str:
        return f"{self.name} ({self.unit})"


def draw(fig: FigureSpec) -> Path:
    """Draw one figure into its PNG."""
    from matplotlib.figure import Figure  # no pyplot: no global backend state

    if fig.kind == "heatmap":
        mpl = _heatmap(Figure, fig)
    elif len(fig.keys) == 1:
        mpl = _lines(Figure, fig, scatter=fig.kind == "scatter")
    else:
        mpl = _scatter(Figure, fig)
    # zlib level 1: a tenth larger files than the default 6, drawn noticeably sooner.
    mpl.savefig(fig.path, dpi=110, pil_kwargs={"compress_level": 1})
    return fig.path


def draw_all(todo: Sequence[FigureSpec], *, processes: int = 1) -> list[Path]:
    """Draw ``todo`` (their folders created), on up to ``processes`` forked processes (one
    figure each at a time); the PNGs' paths in ``todo``'s order."""
    for fig in todo:
        fig.path.parent.mkdir(parents=True, exist_ok=True)
    return map_forked(draw, todo, processes=processes)


def map_forked(fn: Callable[[_T], _R], items: Sequence[_T], *, processes: int) -> list[_R]:
    """``[fn(x) for x in items]``, on up to ``processes`` forked processes (one item each
    at a time), in this process where fork is not the start method or one is enough."""
    processes = min(processes, len(items))
    if processes <= 1 or mp_context().get_start_method() != "fork":
        return [fn(x) for x in items]
    with forking(), ProcessPoolExecutor(processes, mp_context=mp_context()) as pool:
        return list(pool.map(fn, items))


def _axis(values: Sequence[Any]) -> tuple[list[Any], bool]:
    """Distinct values in first-seen order (sorted if numeric) and whether numeric."""
    distinct = list(dict.fromkeys(values))
    numeric = all(finite_number(v) for v in distinct)
    return (sorted(distinct) if numeric else distinct), numeric


def _fmt(v: Any) -> str:
    """A cell annotation: 4 significant digits."""
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _tick(v: Any) -> str:
    """An axis tick: the varied value as typed, up to 6 significant digits (25.625)."""
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _value(r: Row, col: str) -> float:
    v: Any = r.get(col)
    return float(v) if r["status"] == "ok" and finite_number(v) else math.nan


def _side(col: str) -> str | None:
    side = col.rsplit("_", 1)[-1]
    return side if side in ("right", "left") else None


def _heatmap(Figure: Any, fig: FigureSpec) -> Any:
    kx, ky = fig.keys
    rows = fig.rows
    xs, _ = _axis([r[kx] for r in rows])
    ys, _ = _axis([r[ky] for r in rows])
    panels = len(fig.columns)
    mpl = Figure(figsize=(4.2 + 3.8 * panels, 4.6))
    # The outer texts are the varied values (x rotated by 45 degrees, about 0.08 in a
    # character at 10 pt) and the colorbars' numbers: margins from their lengths.
    x_chars = max(len(_tick(x)) for x in xs)
    y_chars = max(len(_tick(y)) for y in ys)
    left = 0.45 + 0.085 * y_chars
    _margins(mpl, left=left, bottom=0.5 + 0.06 * x_chars, right=0.25, top=0.6)
    # Between panels, the next panel's y ticks and label; the colorbar keeps its own room.
    gap = left + 0.3
    width = (mpl.get_size_inches()[0] - left - 0.25 - (panels - 1) * gap) / panels
    mpl.subplots_adjust(wspace=gap / width)
    axes = mpl.subplots(1, panels, squeeze=False)[0]
    cells = {(r[kx], r[ky]): r for r in rows}
    for ax, col in zip(axes, fig.columns, strict=True):
        grid = np.full((len(ys), len(xs)), np.nan)
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                if (x, y) in cells:
                    grid[i, j] = _value(cells[(x, y)], col)
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        finite = grid[np.isfinite(grid)]
        mid = float(np.mean([finite.min(), finite.max()])) if finite.size else 0.0
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                r = cells.get((x, y))
                v = grid[i, j]
                text = _fmt(float(v)) if np.isfinite(v) else (r["status"] if r else "-")
                # Light cells and empty ones (an error run, a missing point) get black.
                color = "white" if np.isfinite(v) and v <= mid else "black"
                ax.text(j, i, text, ha="center", va="center", fontsize=7, color=color)
        ax.set_xticks(range(len(xs)), [_tick(x) for x in xs], rotation=45)
        ax.set_yticks(range(len(ys)), [_tick(y) for y in ys])
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        if (side := _side(col)) is not None:
            ax.set_title(f"{side} wheel", fontsize=9)
        mpl.colorbar(im, ax=ax, label=fig.label)
    mpl.suptitle(f"{fig.name} over {kx} x {ky} (ok runs)")
    return mpl


def _positions(values: Sequence[Any]) -> tuple[list[float], list[Any] | None]:
    """x positions of values: themselves if numeric, else category indices (with labels)."""
    order, numeric = _axis(values)
    if numeric:
        return [float(v) for v in values], None
    index = {v: i for i, v in enumerate(order)}
    return [float(index[v]) for v in values], order


def _margins(mpl: Any, *, left: float, bottom: float, right: float, top: float) -> None:
    """Fixed margins in inches, for figures whose outer texts are known in advance (axis
    labels, tick labels of at most a few characters): drawing them costs about half what
    the constrained layout costs, which measures every text first."""
    w, h = mpl.get_size_inches()
    mpl.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h)


def _lines(Figure: Any, fig: FigureSpec, *, scatter: bool) -> Any:
    (key,) = fig.keys
    mpl = Figure(figsize=(6.4, 4.2))
    _margins(mpl, left=0.95, bottom=0.6, right=0.5, top=0.4)
    ax = mpl.subplots()
    xs, cats = _positions([r[key] for r in fig.rows])
    order = np.argsort(xs, kind="stable")
    for col in fig.columns:
        ys = [_value(r, col) for r in fig.rows]
        if scatter:
            ax.scatter(xs, ys, s=14, label=_side(col))
        else:
            ax.plot(np.asarray(xs)[order], np.asarray(ys)[order], marker="o", label=_side(col))
    if cats is not None:
        ax.set_xticks(range(len(cats)), [_tick(c) for c in cats])
    ax.set_xlabel(key)
    ax.set_ylabel(fig.label)
    ax.grid(alpha=0.3)
    if len(fig.columns) > 1:
        ax.legend(title="wheel")
    ax.set_title(f"{fig.name} over {key} (ok runs)")
    return mpl


def _scatter(Figure: Any, fig: FigureSpec) -> Any:
    mpl = Figure(figsize=(3.6 * len(fig.keys) + 1.0, 4.0))
    _margins(mpl, left=0.95, bottom=0.6, right=0.2, top=0.45)
    mpl.subplots_adjust(wspace=0.06)
    axes = mpl.subplots(1, len(fig.keys), squeeze=False, sharey=True)[0]
    for ax, key in zip(axes, fig.keys, strict=True):
        xs, cats = _positions([r[key] for r in fig.rows])
        for col in fig.columns:
            ax.scatter(xs, [_value(r, col) for r in fig.rows], s=12, label=_side(col))
        if cats is not None:
            ax.set_xticks(range(len(cats)), [_tick(c) for c in cats])
        ax.set_xlabel(key)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(fig.label)
    if len(fig.columns) > 1:
        axes[0].legend(title="wheel")
    mpl.suptitle(f"{fig.name} (ok runs)")
    return mpl


# --------------------------------------------------------------------------- the plotter
def _load_matplotlib() -> None:
    """Import matplotlib's figure and Agg canvas and draw a first, throwaway figure with
    text, which loads the font cache: what the first real figure would otherwise pay."""
    from matplotlib.figure import Figure

    warm = Figure(figsize=(1, 1))
    warm.subplots().set_title("0.1")
    warm.savefig(io.BytesIO(), format="png", dpi=20)


def _plotter_main(conn: Connection, parent_end: Connection) -> None:
    """The plotter process: load matplotlib, then serve one request. It ends when the
    main process closes its end of the pipe (or dies): ``parent_end`` is closed here so
    that only the main process holds it."""
    parent_end.close()
    child_signals()  # the main process closes the plotter, Ctrl-C or not
    _load_matplotlib()
    try:
        todo, processes = conn.recv()
    except (EOFError, OSError):  # the batch ended without plots
        return
    try:
        reply: tuple[str, Any] = ("ok", draw_all(todo, processes=processes))
    except Exception as exc:  # sent back, raised in the main process
        reply = ("error", f"{type(exc).__name__}: {exc}")
    conn.send(reply)


class Plotter:
    """A helper process that loads matplotlib at once and draws figures later.

    Start it as early as possible (a context manager; leaving it ends the process):
    ``wmr batch`` forks it before its own imports. :meth:`draw_all` hands it the figures
    and waits; if the process is gone, they are drawn in this process instead.
    """

    def __init__(self) -> None:
        ctx = mp_context()
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_plotter_main, args=(child, self._conn), name="wmr-batch-plots"
        )
        with forking():
            self._proc.start()
        child.close()
        self._asked = False

    def draw_all(self, todo: Sequence[FigureSpec]) -> list[Path]:
        """:func:`draw_all` in the plotter, on every core."""
        processes = usable_cpus()
        self._asked = True
        try:
            self._conn.send((list(todo), processes))
            status, payload = self._conn.recv()
        except (EOFError, OSError):  # the plotter died: draw here
            return draw_all(todo)
        if status != "ok":
            raise RuntimeError(f"drawing the figures: {payload}")
        return list(payload)

    def close(self) -> None:
        """End the process: at once if it was never asked to draw (it may still be
        loading matplotlib), else when it has answered."""
        self._conn.close()
        if self._asked:
            self._proc.join(timeout=5)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()

    def __enter__(self) -> Plotter:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
