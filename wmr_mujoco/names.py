"""The names a user types for the plant, the robot's variants and the dynamic model: one place.

Scenario keys, the CLI, the MJCF builder and the result objects all take these names;
each ``Literal`` has its tuple of values for validation and help texts. The laws' own
choices (the ``d_hat`` law, the realisation of eq. 22, the feedback term) are ``IntEnum``
codes in :mod:`wmr_mujoco.laws`, whose lower-case member names are what a scenario writes.
"""

from __future__ import annotations

from typing import Literal, get_args

PlantName = Literal["mujoco", "analytic"]
"""``mujoco``: the MJCF robot stepped by MuJoCo; ``analytic``: eqs. 1-2 integrated by RK4."""
PLANTS: tuple[PlantName, ...] = get_args(PlantName)

Caster = Literal["ball", "swivel"]
"""Caster variant of the MJCF robot: a low-friction sphere, or a swivel fork with a wheel."""
CASTERS: tuple[Caster, ...] = get_args(Caster)

Wheel = Literal["ideal", "wide"]
"""Driven-wheel contact: one point (a sphere of radius r), or a 4 cm wide cylinder."""
WHEELS: tuple[Wheel, ...] = get_args(Wheel)

DynamicModel = Literal["printed", "physical", "physical_wheels"]
"""The three dynamic models of eq. 2 (see ``docs/errata.md``).

- ``printed``: the paper's ``M = diag(m, I - m d^2)``, ``C = 0`` (only consistent for d = 0).
- ``physical``: Newton-Euler for kinematics (1): ``M = diag(m, I)``,
  ``C(v) v = [-m_c d w^2, m_c d u w]``.
- ``physical_wheels``: ``physical`` plus the wheel spin inertia ``I_w``
  (``+2 I_w / r^2`` on M11, ``+2 I_w b^2 / r^2`` on M22).
"""
DYNAMIC_MODELS: tuple[DynamicModel, ...] = get_args(DynamicModel)

__all__ = [
    "CASTERS",
    "DYNAMIC_MODELS",
    "PLANTS",
    "WHEELS",
    "Caster",
    "DynamicModel",
    "PlantName",
    "Wheel",
]


STRESS_DURATION_S = 60.0
"""Simulated time (s) of each run of ``wmr stress`` (``--duration``), the paper's: the tracking
error has settled by the last 10 s, which is when the ice patch is crossed (x = 10-11.5 m,
t = 49-57 s) and the payload released (t = 50 s). Here, not in the stress module, so that the
command line's help reads it without importing MuJoCo."""

STRESS_MAX_ERROR_M = 0.1
"""Tracking error (m, RMS over a window) beyond which ``wmr stress`` counts a controller as
broken (``--max-error``; case i on the flat floor: 0.037 m with the paper's controller)."""

STRESS_REFINE_STEPS = 3
"""Bisection steps of ``wmr stress`` between the last grade that holds and the first that
fails, one run each: the break is then located within 1/8 of the grid step (for
whole-number severities, to the nearest whole number on a geometric scale)."""
