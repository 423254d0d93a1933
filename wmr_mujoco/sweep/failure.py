"""Why a recorded run failed, in one of four kinds, read off its result row.

A stress cell or a tune trial that fails says why (:func:`why_failed`):

- ``start-up wheel spin``: the run diverged within :data:`SPIN_HORIZON_S` and its wheels spun
  while it started (the summary's ``start_up_slip_time_s``, the time a wheel's ``|slip
  ratio|`` exceeds 0.1 in the first 2 s, at least :data:`SPIN_S` on a wheel): the paper's
  initial error met with a step of the reference speed asks for a torque beyond the grip, a
  failure of the start, not of the tracking (``reference.soft_start`` removes it). A later
  divergence is the tracking's (an ice patch reached at 49 s), and its line says the start
  spun too;
- ``diverged``: any other divergence, with the run's own reason (the bound it crossed) and
  the time;
- ``motor limit``: the run ended, beyond the error bound, with a motor at its driver's current
  limit (``motor_current_peak_A`` at ``motor.current_limit``);
- ``error bound``: the run ended with its tracking error beyond the bound.

A run whose job failed (status ``error``) is ``failed`` with the job's message.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

FailureKind = Literal["start-up wheel spin", "diverged", "motor limit", "error bound", "failed"]

START_UP_SLIP = "start_up_slip_time_s"
"""The summary metric (per wheel) of the wheels' slip while the run starts."""

START_UP_S = 2.0
"""Length (s) of the start-up window of :data:`START_UP_SLIP`."""

SPIN_S = 0.05
"""Time (s) a wheel must slip during the start-up for a divergence to count as start-up
wheel spin: 50 control steps of 1 ms; a wheel that grips slips not at all (below 1e-3)."""

SPIN_HORIZON_S = 5.0
"""A divergence later than this (s) is not the start's: the start-up's torque spike is over
within 0.2 s, and the runs it breaks diverge within about 1.3 s."""

AT_LIMIT = 1.0 - 1e-6
"""A motor's peak current at or above this fraction of its limit counts as at the limit."""


@dataclass(frozen=True)
class Failure:
    """Why a run failed: its kind and one line that says it with the numbers."""

    kind: FailureKind
    text: str


def _number(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return math.nan
    return float(v)


def metric(row: Mapping[str, Any], name: str) -> float:
    """A summary metric of a result row or a run's summary: the larger wheel's of a pair
    (``name_right`` and ``name_left``, or a ``[right, left]`` list), NaN where missing."""
    own = row.get(name)
    vals = [_number(v) for v in (own if isinstance(own, list) else [own])]
    vals += [_number(row.get(f"{name}_{side}")) for side in ("right", "left")]
    finite = [v for v in vals if math.isfinite(v)]
    return max(finite) if finite else math.nan


def start_up_slip(row: Mapping[str, Any]) -> float:
    """The larger wheel's slip time (s) in the start-up window. A run that ended within
    that window has slipped as long as it slipped at all (``slip_ratio_time_above_s``)."""
    v = metric(row, START_UP_SLIP)
    if math.isnan(v) and _number(row.get("duration_s")) <= START_UP_S:
        v = metric(row, "slip_ratio_time_above_s")
    return v


def why_failed(
    row: Mapping[str, Any],
    *,
    max_error: float | None = None,
    error_metrics: Sequence[str] = ("position_error_rms_last10s_m",),
    current_limit: float | None = None,
) -> Failure | None:
    """Why the run of ``row`` failed, or None if it did not.

    Args:
        row: a result row (``results.sqlite``'s columns, a run's flattened summary).
        max_error: the bound (m) on the error metrics (None: only divergences fail).
        error_metrics: the metrics bounded, each over its window: the worst of those the
            row holds counts (none held: the run counts as beyond the bound).
        current_limit: the motors' current limit (A), if they have one (else the row's
            ``motor.current_limit`` column, when the row varies it).
    """
    status = row.get("status", "diverged" if row.get("diverged") else "ok")
    if status == "error":
        return Failure("failed", str(row.get("error") or "failed, with no message"))
    if status == "diverged" or row.get("diverged"):
        at = _number(row.get("duration_s"))
        when = f" at {at:.3g} s" if math.isfinite(at) else ""
        reason = row.get("divergence_reason") or "no reason recorded"
        spin = start_up_slip(row)
        if spin >= SPIN_S and not at > SPIN_HORIZON_S:
            return Failure(
                "start-up wheel spin",
                f"start-up wheel spin (a wheel slipped {spin:.3g} s in the first "
                f"{START_UP_S:g} s), diverged{when}: {reason}",
            )
        also = f" (the start spun a wheel {spin:.3g} s too)" if spin >= SPIN_S else ""
        return Failure("diverged", f"diverged{when}: {reason}{also}")
    if max_error is None:
        return None
    errors = [(metric(row, m), m) for m in error_metrics]
    held = [e for e in errors if math.isfinite(e[0])]
    err, name = max(held) if held else (math.nan, error_metrics[0])
    if err <= max_error:
        return None
    limit = current_limit if current_limit is not None else _number(row.get("motor.current_limit"))
    peak = metric(row, "motor_current_peak_A")
    bound = f"{name} {err:.3g} m > {max_error:g} m"
    if math.isfinite(limit) and peak >= AT_LIMIT * limit > 0:
        return Failure(
            "motor limit", f"motor limit ({peak:.3g} A at the {limit:g} A limit), {bound}"
        )
    return Failure("error bound", f"error bound: {bound}")


__all__ = [
    "SPIN_HORIZON_S",
    "SPIN_S",
    "START_UP_S",
    "Failure",
    "FailureKind",
    "metric",
    "start_up_slip",
    "why_failed",
]
