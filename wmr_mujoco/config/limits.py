"""Bounds on what a scenario may ask for, and the memory a run of it needs.

Validation must itself be bounded: a scenario file is read whole, parsed and walked, so
its size and nesting depth are capped (:data:`MAX_SCENARIO_BYTES`, :data:`MAX_NESTING`), and
so are the counts that make a build cost more than linear (:data:`MAX_WAYPOINTS`: the
spline through waypoints solves a dense system) or per-step work (:data:`MAX_TERMS`).

A run keeps every row of its result in memory and, with figures, reads its log back; the
reference robot's heading table grows with the run. :func:`estimate_run_bytes` adds these
up before anything is built, so a run that would need more memory than
:attr:`Limits.max_memory_bytes` (default: the machine's physical memory) is refused with
the estimate, naming ``--max-memory`` that raises the limit where the command has it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from wmr_mujoco import reference as ref_mod
from wmr_mujoco.signals import WIDTH

MAX_SCENARIO_BYTES = 4 * 1024 * 1024
"""Largest scenario file read (bytes): far above any real scenario (a 2000-waypoint path
is about 60 kB), small enough that reading and parsing it takes well under a second."""

MAX_NESTING = 32
"""Deepest nesting of tables and lists in a scenario or a ``--set`` value (the schema needs
4: ``reference.points[i][j]``). Python's TOML parser recurses once per level."""

MAX_WAYPOINTS = 2000
"""Most points of a ``waypoints`` reference: its spline solves a dense ``(n-2, n-2)``
system, 32 MB and about a second at this size."""

MAX_TERMS = 100
"""Most disturbance terms: each is evaluated at every physics step."""

BASE_BYTES = 320 * 1024 * 1024
"""Resident memory of a run before its first step (Python, MuJoCo, numba, the writer
process), measured at about 210 MiB for a 30 s run without figures; rounded up."""

ROW_BYTES = 8 * WIDTH
"""Memory per control step kept by the result (one float64 row of every signal)."""

FIGURE_BYTES_PER_STEP = 5 * 1024
"""Memory per control step while the figures are drawn from the log (the log is read back
whole): measured 4.8 kB per step between a 30 s and a 150 s run; rounded up."""

HEADING_NODE_BYTES = 200
"""Memory per node of the reference robot's heading table while it is built: two float64
in the table (with room to grow) plus the RK4 stages' Python floats."""

DELAY_STEP_BYTES = 320
"""Memory per control period of sensor delay (the buffer of delayed measurements)."""


def machine_memory_bytes() -> int:
    """Physical memory of this machine (bytes); 8 GiB where the OS does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # not every OS has these names
        return 8 * 1024**3


@dataclass(frozen=True)
class Limits:
    """Resource limits a scenario is validated against.

    Attributes:
        max_memory_bytes: the most memory one run may be estimated to need (bytes);
            ``wmr run --max-memory GIB`` sets it.
        flag: the command-line flag that sets the limit, named in the message of a run
            refused by it; ``None`` where there is none (a batch, a study, Python).
    """

    max_memory_bytes: int = field(default_factory=machine_memory_bytes)
    flag: str | None = None


def format_bytes(n: float) -> str:
    """``n`` bytes as a short human string (``1.5 GiB``)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{n:.0f} B"
        n /= 1024
    raise AssertionError("unreachable")


def path_max_speed(path: ref_mod.Path) -> float:
    """``max |p'|`` (m/s) over the part of ``path`` that differs (one period, or up to its
    ``end_time``), sampled at 2001 times as :class:`~wmr_mujoco.reference.PathReference`
    samples it to choose its table step."""
    span = path.period if path.period is not None else path.end_time
    jets = path.evaluate(np.linspace(0.0, min(span, 1e9), 2001))
    return max(float(np.max(np.hypot(jets[:, 1, 0], jets[:, 1, 1]))), 1e-9)


def heading_table_nodes(
    *,
    period: float | None,
    end_time: float,
    max_speed: float,
    d: float,
    phi0: float | str,
    duration: float,
) -> float:
    """Nodes of the heading table :class:`~wmr_mujoco.reference.PathReference` builds for a
    run of ``duration`` (s), as a float (it may be astronomically large).

    The table's step is ``DEFAULT_STEP_S``, reduced to ``d / (4 max |p'|)`` for ``d > 0``
    (the rule of ``PathReference``); it covers one period of a periodic path started on its
    orbit, else the whole run.
    """
    step = ref_mod.DEFAULT_STEP_S
    if d > 0.0:
        step = min(step, 0.25 * d / max_speed)
    if period is not None and (phi0 in ("auto", "periodic") or d == 0.0):
        return period / step + 1.0
    return max(duration, end_time) / step + 2.0


def estimate_run_bytes(
    *, n_steps: float, figures: bool, heading_nodes: float, delay_steps: float
) -> float:
    """Peak memory (bytes) of one run of ``n_steps`` control periods (a float: no overflow)."""
    per_step = ROW_BYTES + (FIGURE_BYTES_PER_STEP if figures else 0)
    return (
        BASE_BYTES
        + n_steps * per_step
        + heading_nodes * HEADING_NODE_BYTES
        + delay_steps * DELAY_STEP_BYTES
    )
