"""The events of a scenario after which the summary measures settling and overshoot.

A run's events (:class:`~wmr_mujoco.sim.metrics.Event`) are known before it starts, from
what the scenario declares:

- ``release``: a ``fixed`` payload's ``payload.release`` time
  (:attr:`wmr_mujoco.model.payload.Payload.release_time`);
- ``collision``: the ``start`` of each ``impulse`` term of ``disturbance.terms``
  (:class:`wmr_mujoco.disturbances.Impulse`), inside a sum or a scale;
- ``patch``: each entry of the reference point into a friction region of
  ``ground.regions`` (:class:`wmr_mujoco.model.ground.FrictionRegion`): the first control
  step at which ``(x_r, y_r)`` lies in the rectangle after one at which it did not. The
  robot follows the reference point within its tracking error, so its own Pc enters within
  a fraction of a second of it.

Events at or after the run's planned end are left out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from wmr_mujoco.disturbances import Disturbance, Impulse, Scaled, Sum
from wmr_mujoco.model.ground import FrictionRegion
from wmr_mujoco.model.payload import Payload
from wmr_mujoco.reference import Reference
from wmr_mujoco.sim.metrics import Event

__all__ = ["Event", "scenario_events"]


def _impulses(disturbance: Disturbance) -> list[Impulse]:
    if isinstance(disturbance, Scaled):
        return _impulses(disturbance.inner)
    if isinstance(disturbance, Sum):
        return [i for term in disturbance.terms for i in _impulses(term)]
    return [disturbance] if isinstance(disturbance, Impulse) else []


def patch_entries(
    reference: Reference, regions: Sequence[FrictionRegion], n_steps: int, control_dt: float
) -> list[float]:
    """The times (s) at which the reference point enters one of ``regions``, over the
    ``n_steps`` control steps of a run (module docstring)."""
    if not regions or n_steps < 2:
        return []
    xy = reference.path((n_steps - 1) * control_dt, n_steps)
    times: list[float] = []
    for region in regions:
        (x0, x1), (y0, y1) = region.x, region.y
        inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        entries = np.flatnonzero(inside[1:] & ~inside[:-1]) + 1
        times.extend(float(k) * control_dt for k in entries)
    return sorted(times)


def scenario_events(
    *,
    duration: float,
    control_dt: float,
    disturbance: Disturbance,
    payload: Payload | None = None,
    regions: Sequence[FrictionRegion] = (),
    reference: Reference | None = None,
) -> tuple[Event, ...]:
    """The events of a run of ``duration`` (s) at the control period ``control_dt`` (s) after
    its start, in time order (module docstring); ``reference`` is needed with ``regions``."""
    events: list[Event] = []
    if payload is not None and math.isfinite(payload.release_time):
        events.append(Event(payload.release_time, "release"))
    events += [Event(float(i.start), "collision") for i in _impulses(disturbance)]
    if regions:
        if reference is None:
            raise ValueError("the patch entries need the reference")
        n_steps = round(duration / control_dt)
        events += [Event(t, "patch") for t in patch_entries(reference, regions, n_steps,
                                                            control_dt)]  # fmt: skip
    return tuple(sorted((e for e in events if 0.0 < e.t < duration), key=lambda e: e.t))
