"""The MJCF robot: the builder (:mod:`.mjcf`), its support (:mod:`.support`) and its mass
properties (:mod:`.mass`)."""

from __future__ import annotations

from wmr_mujoco.model.mass import mass_properties
from wmr_mujoco.model.mjcf import (
    CASTER_PART_MASS,
    CASTER_RADIUS_FRACTION,
    CASTER_TRAIL_FRACTION,
    CONTACT,
    WIDE_WHEEL_WIDTH,
    ChassisBody,
    ContactSettings,
    build_mjcf,
    build_model,
    caster_mounts,
    caster_supports,
    chassis_body,
    chassis_inertial,
    to_xml,
    write_model,
)

__all__ = [
    "CASTER_PART_MASS",
    "CASTER_RADIUS_FRACTION",
    "CASTER_TRAIL_FRACTION",
    "CONTACT",
    "WIDE_WHEEL_WIDTH",
    "ChassisBody",
    "ContactSettings",
    "build_mjcf",
    "build_model",
    "caster_mounts",
    "caster_supports",
    "chassis_body",
    "chassis_inertial",
    "mass_properties",
    "to_xml",
    "write_model",
]
