"""How the casters carry the chassis: sprung (the default) or rigid, and the statics of each.

A rigid chassis on two wheels and two casters stands on four points on a line and a pair:
its loads are statically indeterminate (one degree). Two equations (vertical force, pitch
moment about the axle) fix three unknowns (the wheel pair, the front and the rear caster)
only up to a load shuffled from both casters onto the wheels. With rigid casters MuJoCo's
solver resolves it, and when a wheel torque asks for more than the grip it moves load from
the casters onto the wheels until they grip again: the grip grows with the demand.

``sprung``: each caster is a body of its own on a vertical slide joint
``caster_<front|rear>_suspension``, held down by a spring of stiffness
:func:`spring_stiffness` and damping :func:`spring_damping`, preloaded so that at rest
(the chassis level, every contact at z = 0) the loads are those of the paper's robot, two
drive wheels and one free front wheel (:func:`static_loads`): the front caster balances
the chassis's weight about the axle, and the rear caster is an anti-tip caster that
touches the ground with no load (its spring holds its own weight) and takes load only when
the chassis pitches onto it. A caster's load is then its spring's force (plus its own
weight), set by how far the chassis sits from it: the support is determinate up to the
known stiffness, and the wheels' load changes only as the chassis' balance says
(:func:`load_transfer`).

``rigid``: the casters are part of the chassis body (the model before the suspension),
kept to compare with.

The chassis balance, about the axle (heading x, up z; caster contacts at ``x_i`` on the
ground, spring mounts at ``x_mi``): the motors' reaction ``-2 tau`` (nose up for a forward
wheel torque ``tau`` on each wheel), the weight ``m_c g d`` at Pc, the casters' loads
``N_i``, and the chassis's inertial force ``m_c a`` at the height ``h`` of Pc above the
axle, which is 0 here (Pc is at the axle's height). So a change ``dtau`` of the wheel
torques, slipping or not, changes the casters' moment by ``2 dtau``; the springs share it
in proportion to ``k x_mi`` (the chassis pitches about the axle, the wheel contacts being
far stiffer than the springs), and each wheel's load changes by
``dtau sum(x_mi) / sum(x_mi x_i)`` (0 for casters symmetric about the axle). Whatever the
support, the casters' moment carried by one caster alone gives the widest change the
balance explains, ``-dtau / |x_rear| <= dN_wheel <= dtau / x_front``
(:func:`transfer_bound`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from wmr_mujoco.model.ground import GRAVITY
from wmr_mujoco.params import RobotParams

Suspension = Literal["sprung", "rigid"]
"""How the casters hold the chassis up (module docstring)."""
SUSPENSIONS: tuple[Suspension, ...] = get_args(Suspension)

SPRING_SAG = 0.02
"""How far (m) a caster spring would compress under the whole robot's weight ``m g``: the
stiffness of each caster's spring is ``m g / SPRING_SAG`` (``scripts/support_loads.py``
measured the alternatives)."""

SPRING_DAMPING_RATIO = 1.0
"""Damping ratio of the chassis pitching about the axle on the caster springs."""


@dataclass(frozen=True)
class CasterSupport:
    """One caster of the support: where it touches and how it is sprung.

    Attributes:
        name: ``front`` or ``rear``.
        mount: x (m, chassis frame) of its spring (the caster body's origin).
        contact: x (m) where it touches the ground at rest (behind the mount for a swivel).
        mass: its sprung mass (kg): the parts below the spring.
        load: its ground load at rest (N) on flat ground, :func:`static_loads`.
    """

    name: str
    mount: float
    contact: float
    mass: float
    load: float

    @property
    def preload(self) -> float:
        """The spring's force at rest (N): the load less the caster's own weight."""
        return self.load - self.mass * GRAVITY


def static_loads(
    params: RobotParams, places: list[tuple[str, float, float, float]]
) -> tuple[float, list[CasterSupport]]:
    """Each wheel's load (N) and the casters at rest on flat ground (the paper's tricycle).

    ``places``: ``(name, mount x, contact x, sprung mass)`` of each caster, the front first.
    The front caster balances the weight's moment about the axle, ``m_c g d`` (the chassis
    with every caster part has its centre of mass at Pc); the rear caster just touches the
    ground with no load (its spring holds its own weight).
    """
    g = GRAVITY
    (name, mount, contact, mass), *rest = places
    front_load = params.m_c * g * params.d / contact
    casters = [CasterSupport(name, mount, contact, mass, front_load)]
    casters += [CasterSupport(n, x_m, x_c, m, 0.0) for n, x_m, x_c, m in rest]
    wheel = (params.m * g - front_load) / 2.0
    return wheel, casters


def spring_stiffness(params: RobotParams, sag: float = SPRING_SAG) -> float:
    """Stiffness (N/m) of each caster's spring: ``m g / sag`` (m)."""
    return params.m * GRAVITY / sag


def spring_damping(
    params: RobotParams, casters: list[CasterSupport], timestep: float, sag: float = SPRING_SAG
) -> float:
    """Damping (N s/m) of each caster's spring: the chassis's pitch on the springs (inertia
    ``I_c + m_c d^2`` about the axle, stiffness ``k sum(x_mi^2)``) damped at
    :data:`SPRING_DAMPING_RATIO`; at least ``k timestep``, which keeps the explicit spring
    stable at any step (semi-implicit Euler with implicit damping: ``k dt < 2 c``)."""
    k = spring_stiffness(params, sag)
    arm2 = sum(c.mount**2 for c in casters)
    pitch = params.I_c + params.m_c * params.d**2
    critical = 2.0 * SPRING_DAMPING_RATIO * math.sqrt(k * arm2 * pitch) / arm2
    return max(critical, k * timestep)


def load_transfer(casters: list[CasterSupport]) -> float:
    """``dN_wheel / dtau`` (1/m) of the sprung support: how each wheel's load changes with
    the wheel torques, ``sum(x_mi) / sum(x_mi x_i)`` over the casters in contact (module
    docstring)."""
    return sum(c.mount for c in casters) / sum(c.mount * c.contact for c in casters)


def transfer_bound(casters: list[CasterSupport]) -> tuple[float, float]:
    """``(low, high)`` of ``dN_wheel / dtau`` (1/m) that the chassis's balance explains:
    the casters' moment change carried by the rear caster alone, or the front alone."""
    front = casters[0].contact
    low = 1.0 / casters[1].contact if len(casters) > 1 else 1.0 / front
    return (min(low, 1.0 / front), 1.0 / front)


__all__ = [
    "SPRING_DAMPING_RATIO",
    "SPRING_SAG",
    "SUSPENSIONS",
    "CasterSupport",
    "Suspension",
    "load_transfer",
    "spring_damping",
    "spring_stiffness",
    "static_loads",
    "transfer_bound",
]
