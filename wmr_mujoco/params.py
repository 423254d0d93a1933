"""Physical parameters of the differential-drive robot (the paper's "Simulation Results").

Notation (``docs/index.md#notation``): ``P0`` is the midpoint of the wheel axle, ``Pc`` the
centre of mass of the chassis, a distance ``d`` ahead of ``P0`` along the heading.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from wmr_mujoco.keys import NON_NEGATIVE, POSITIVE, Interval, checks_of, param
from wmr_mujoco.laws.dynamics import (
    Coefficients,
    physical_coefficients,
    printed_coefficients,
    total_mass,
    yaw_inertia,
)
from wmr_mujoco.names import DYNAMIC_MODELS, DynamicModel


@dataclass(frozen=True)
class RobotParams:
    """Robot parameters in SI units; defaults are the paper's values. Each field is declared
    once (:func:`~wmr_mujoco.keys.param`: default, check, meaning, unit) and checked on
    construction by its declared check (``ValueError`` naming the field)."""

    b: float = param(0.75, POSITIVE, "half the distance between the driven wheels", "m")
    r: float = param(0.15, POSITIVE, "wheel radius", "m")
    d: float = param(
        0.3,
        NON_NEGATIVE,
        "distance from the axle midpoint P0 forward to the centre of mass Pc",
        "m",
    )
    m_c: float = param(30.0, POSITIVE, "chassis mass", "kg")
    m_w: float = param(1.0, POSITIVE, "mass of one driven wheel", "kg")
    I_c: float = param(15.625, POSITIVE, "chassis yaw inertia about Pc", "kg m^2")
    I_w: float = param(0.005, POSITIVE, "wheel spin inertia", "kg m^2")
    I_m: float = param(0.0025, POSITIVE, "wheel inertia about a diameter", "kg m^2")

    def __post_init__(self) -> None:
        for name, check in _CHECKS.items():
            value = check.require(f"RobotParams.{name}", getattr(self, name))
            object.__setattr__(self, name, value)

    @property
    def m(self) -> float:
        """Total mass ``m = m_c + 2 m_w`` (kg)."""
        return total_mass(self.m_c, self.m_w)

    @property
    def I(self) -> float:
        """Yaw inertia about P0, ``I = m_c d^2 + I_c + 2 m_w b^2 + 2 I_m`` (kg m^2)."""
        return yaw_inertia(self.m_c, self.m_w, self.I_c, self.I_m, self.b, self.d)

    def coefficients(self, model: DynamicModel = "physical_wheels") -> Coefficients:
        """The matrices of eq. 2 of this robot, in one of the three dynamic models
        (``docs/errata.md#inertia-matrix``)."""
        check_model(model)
        if model == "printed":
            return printed_coefficients(self.m, self.I, self.d, self.b, self.r)
        I_w = self.I_w if model == "physical_wheels" else 0.0
        return physical_coefficients(self.m, self.I, self.m_c, self.d, self.b, self.r, I_w)

    @classmethod
    def columns(cls, values: Mapping[str, Any]) -> RobotParams:
        """Robots of a batch plan at once: each field a float or a 1-D array (one element
        per robot), every field held as an array of their common shape; not validated
        (every element has passed its key's own check).

        Only the plausibility checks take one (``wmr_mujoco.config.plausibility``), which
        are written for floats and arrays alike; the properties and :meth:`coefficients`
        then hold arrays too.
        """
        robot = object.__new__(cls)
        # Every field an array of the one shape, so that a vector of the robots (3, n)
        # broadcasts against any field (n,).
        arrays = np.broadcast_arrays(*(np.asarray(values[n], dtype=np.float64) for n in FIELDS))
        for name, column in zip(FIELDS, arrays, strict=True):
            object.__setattr__(robot, name, column)
        return robot

    def replace(self, **changes: float) -> RobotParams:
        """A copy with some fields changed (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        unknown = set(changes) - set(values)
        if unknown:
            raise ValueError(f"RobotParams has no field(s) {sorted(unknown)}")
        values.update(changes)
        return RobotParams(**values)

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


FIELDS: tuple[str, ...] = tuple(f.name for f in fields(RobotParams))
"""The names of :class:`RobotParams`'s fields, in order."""

_CHECKS: dict[str, Interval] = checks_of(RobotParams)


def check_model(model: str) -> None:
    """Raise ``ValueError`` unless ``model`` names one of :data:`DYNAMIC_MODELS`."""
    if model not in DYNAMIC_MODELS:
        raise ValueError(f"dynamic model must be one of {list(DYNAMIC_MODELS)}, got {model!r}")
