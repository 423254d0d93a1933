"""MJCF model of the differential-drive robot, built with ``dm_control.mjcf`` from ``RobotParams``.

Frames and names (heading +x, left +y, up +z; P0 = axle midpoint, Pc = centre of mass):

- ``chassis``: free joint ``root``; body origin at P0, at height ``r`` (the wheel centres).
  Sites ``P0`` at the origin and ``Pc`` at ``(d, 0, 0)``.
- ``wheel_right`` at ``y = -b`` and ``wheel_left`` at ``y = +b``: mass ``m_w``, inertia
  ``I_w`` about the spin axis (body y) and ``I_m`` about the diameters; hinge joints of the
  same names, axis ``(0, 1, 0)``, so a positive joint velocity rolls the robot forward.
  No damping, armature or friction loss: the analytic model has none.
- Torque motors ``motor_right``, ``motor_left`` (in that order), gear 1, unlimited ctrl.
- Two casters on the centre line, one ahead of the axle at ``x = max(b, 1.5 d)`` and one
  behind at ``x = -b``. Two, not one: with ``d = 0`` (a valid robot) the centre of mass
  sits on the axle, and a single caster would let every forward wheel torque (whose
  reaction pitches the chassis nose-up) tip the robot about the axle.
- Suspension (:mod:`.support`): ``sprung`` (default), each caster on a vertical slide joint
  ``caster_<front|rear>_suspension`` with a spring preloaded to the loads of the paper's
  tricycle, so that the wheels' loads are determinate; ``rigid``, the casters fixed to the
  chassis (four supports: statically indeterminate).

Caster variants (:data:`CASTERS`):

- ``ball``: a frictionless sphere geom ``caster_<front|rear>`` (``condim = 1``), on its own
  body ``caster_<front|rear>_ball`` (:data:`CASTER_PART_MASS`) when sprung, part of the
  chassis body when rigid. It has a higher ``priority`` than the ground
  (:data:`CASTER_PRIORITY`): otherwise MuJoCo gives the contact the larger friction and
  condim of the pair, i.e. the floor's, and the caster drags.
- ``swivel``: a real swivel caster: body ``caster_<front|rear>`` on a vertical hinge
  ``caster_<front|rear>_swivel`` (after the slide joint when sprung) carrying a trailing
  wheel body ``caster_<front|rear>_wheel`` on a horizontal hinge of the same name. Its
  contact has friction, so it steers itself (the "unmodelled dynamics" the analytic model
  lacks).

The caster parts have mass (:data:`CASTER_PART_MASS` each: a sprung ball, a swivel's fork
and wheel); the chassis inertial is computed (:func:`chassis_inertial`) so that chassis +
caster parts together have exactly mass ``m_c``, centre of mass at Pc and yaw inertia
``I_c`` about Pc at qpos0 (roll and pitch inertias ``I_c`` too: they do not enter the
planar model, and this choice satisfies the triangle inequality). The whole robot then
has, exactly, ``m`` and the ``I`` of eq. 2 about the vertical through P0 (checked by
:func:`wmr_mujoco.model.mass.mass_properties`).

Wheel variants (:data:`WHEELS`): ``ideal`` collides as a sphere of radius ``r`` (one
contact point: the rolling-without-slipping wheel of eq. 1) with a separate, non-colliding
visual cylinder; ``wide`` collides as the 4 cm wide cylinder itself, which touches the
ground along a line (MuJoCo: two points) that scrub when the robot turns.

All contacts are at ``z = 0`` with the chassis level at qpos0. Contact and solver settings
(:data:`CONTACT`) were chosen by measurement against the analytic ``physical_wheels``
model (:mod:`wmr_mujoco.analysis.fidelity`, ``scripts/model_fidelity.py``) and checked
against Coulomb friction (``scripts/contact_settings.py``, ``docs/physics.md#contact``).

The ground (:mod:`.ground`: friction regions, slope, relief, terrain, obstacles) and a
payload (:mod:`.payload`) are optional parts of the same model; the ground geoms have
priority 1, so their friction and condim decide the wheels' contacts.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import mujoco
import numpy as np
from dm_control import mjcf
from numpy.typing import NDArray

from wmr_mujoco.keys import ScenarioError, choice, integer, number, param, show
from wmr_mujoco.model.actuators import DcMotor, with_native_motors, with_sensors
from wmr_mujoco.model.ground import FLAT, GROUND_PRIORITY, Ground, add_ground
from wmr_mujoco.model.payload import Payload, add_payload
from wmr_mujoco.model.support import (
    SPRING_SAG,
    SUSPENSIONS,
    CasterSupport,
    Suspension,
    spring_damping,
    spring_stiffness,
    static_loads,
)
from wmr_mujoco.names import CASTERS, WHEELS, Caster, Wheel
from wmr_mujoco.params import RobotParams

WIDE_WHEEL_WIDTH = 0.04
"""Width (m) of the ``wide`` wheel's collision cylinder and of every wheel's visual cylinder."""

CASTER_RADIUS_FRACTION = 1.0 / 3.0
"""Radius of a caster ball or caster wheel as a fraction of the drive-wheel radius ``r``."""

CASTER_PART_MASS = 0.1
"""Mass (kg) of each swivel fork and each caster wheel of the ``swivel`` variant."""

CASTER_TRAIL_FRACTION = 1.0
"""Trail of the swivel caster wheel behind its pivot, as a fraction of its radius."""

CASTER_PRIORITY = GROUND_PRIORITY + 1
"""Contact priority of the ball casters: above the ground's, so they stay frictionless."""

_XML_PRECISION = 17  # digits: the XML round-trips float64 exactly (mass properties to 1e-9)


SOLREF_TIMESTEPS = 2.0
"""The contact time constant of ``contact.solref = "auto"``, in physics steps: the smallest
MuJoCo allows (the smaller, the stiffer the contact)."""

DAMPING_RATIO = 1.0
"""The damping ratio of ``contact.solref = "auto"``."""

Solref = str | tuple[float, float]


def check_condim(key: str, v: Any) -> int:
    value = integer(1, hi=6)(key, v)
    if value not in (1, 3, 4, 6):
        raise ScenarioError(f"{key}: expected one of 1, 3, 4, 6 (MuJoCo's condim), got {value}")
    return value


def check_solref(key: str, v: Any) -> str | list[float]:
    """``"auto"`` or ``[time constant (s), damping ratio]``."""
    if isinstance(v, str):
        return choice(("auto",))(key, v)
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ScenarioError(
            f'{key}: expected "auto" or [time constant (s), damping ratio], got {show(v)}'
        )
    return [
        number(0.0, lo_open=True, hi=1.0)(f"{key}[0]", v[0]),
        number(0.0, lo_open=True, hi=100.0)(f"{key}[1]", v[1]),
    ]


def check_solimp(key: str, v: Any) -> list[float]:
    """MuJoCo's ``solimp``: ``[dmin, dmax, width]`` or ``[dmin, dmax, width, midpoint,
    power]``, ``0 < dmin <= dmax < 1``, width in m, midpoint in (0, 1), power >= 1."""
    if not isinstance(v, (list, tuple)) or len(v) not in (3, 5):
        raise ScenarioError(
            f"{key}: expected [dmin, dmax, width] or [dmin, dmax, width, midpoint, power], "
            f"got {show(v)}"
        )
    unit = number(0.0, lo_open=True, hi=0.9999)
    out = [
        unit(f"{key}[0]", v[0]),
        unit(f"{key}[1]", v[1]),
        number(0.0, lo_open=True, hi=1.0)(f"{key}[2]", v[2]),
    ]
    if out[0] > out[1]:
        raise ScenarioError(f"{key}: needs dmin <= dmax, got {show(v)}")
    if len(v) == 5:
        out += [unit(f"{key}[3]", v[3]), number(1.0, hi=100.0)(f"{key}[4]", v[4])]
    return out


@dataclass(frozen=True)
class ContactSettings:
    """Contact and solver settings of the model, chosen by measurement (the scenario
    section ``contact`` sets the first seven; the rest are the model's own).

    ``scripts/model_fidelity.py --sweep`` (nominal robot, 7 open-loop cases, 10 s, dt = 1 ms)
    gives the largest Pc position discrepancy from ``physical_wheels`` relative to the
    distance travelled: chosen 1.05e-3; RK4 2.1e-3 (and twice the cost); solref of 5 or
    20 steps 4.1e-3 / 1.9e-2 (a softer contact lets the wheels creep sideways); pyramidal
    cone 1.3e-2; impratio 1 1.3e-3, 100 1.03e-3; noslip 10 iterations 1.02e-3 (no gain:
    the remaining error is the first-order time discretization, not slip). The contact
    time constant is the smallest MuJoCo allows (2 steps), so it scales with the step.
    Against Coulomb friction (``scripts/contact_settings.py``): see ``docs/physics.md#contact``.

    Attributes:
        integrator: MuJoCo integrator name.
        cone: friction cone type.
        friction: sliding friction of wheels and floor (rolling/torsional are zero: the
            wheel contact has ``condim = 3``).
        solref_timesteps: the contact time constant of ``solref = "auto"`` in physics steps
            (MuJoCo needs at least 2 for stability; the smaller, the stiffer the contact).
        damping_ratio: the damping ratio of ``solref = "auto"``.
    """

    condim: int = param(
        3,
        check_condim,
        "contact dimension of the ground: 1 frictionless, 3 sliding, "
        "4 + torsional, 6 + rolling friction",
    )
    solref: Solref = param(
        "auto",
        check_solref,
        "contact [time constant (s), damping ratio]; auto = [2 sim.dt, "
        f"{DAMPING_RATIO:g}], the stiffest MuJoCo allows",
    )
    solimp: tuple[float, ...] = param(
        (0.9, 0.95, 0.001),
        check_solimp,
        "contact impedance [dmin, dmax, width (m)] or with [..., midpoint, power]",
    )
    impratio: float = param(
        10.0,
        number(0.1, hi=1000.0),
        "frictional to normal impedance ratio (elliptic cone), 0.1 to 1000",
    )
    noslip_iterations: int = param(
        0, integer(0, hi=1000), "noslip solver iterations after the main solver, 0 to 1000"
    )
    torsional_friction: float = param(
        0.0,
        number(0.0, hi=1.0),
        "torsional friction of the ground ({unit}), used with condim 4 and 6",
        "m",
    )
    rolling_friction: float = param(
        0.0, number(0.0, hi=1.0), "rolling friction of the ground ({unit}), used with condim 6", "m"
    )
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    friction: float = 1.0
    solref_timesteps: float = SOLREF_TIMESTEPS
    damping_ratio: float = DAMPING_RATIO

    def solref_at(self, timestep: float) -> tuple[float, float]:
        """``solref = (time constant (s), damping ratio)`` for a physics step ``timestep`` (s)."""
        if isinstance(self.solref, str):  # "auto"
            return (self.solref_timesteps * timestep, self.damping_ratio)
        time_constant, damping = self.solref
        return (float(time_constant), float(damping))


CONTACT = ContactSettings()


def _check_options(caster: str, wheel: str, timestep: float, suspension: str = "sprung") -> None:
    if suspension not in SUSPENSIONS:
        raise ValueError(f"suspension must be one of {list(SUSPENSIONS)}, got {suspension!r}")
    if caster not in CASTERS:
        raise ValueError(f"caster must be one of {list(CASTERS)}, got {caster!r}")
    if wheel not in WHEELS:
        raise ValueError(f"wheel must be one of {list(WHEELS)}, got {wheel!r}")
    if not (np.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep must be a finite number > 0 (s), got {timestep!r}")


def caster_mounts(params: RobotParams) -> tuple[float, float]:
    """x positions (m, chassis frame) of the front and rear casters: ``max(b, 1.5 d)``, ``-b``.

    The front caster stays well ahead of Pc so the centre of mass is always inside the
    support polygon.
    """
    front = 1.5 * params.d
    if isinstance(front, np.ndarray):  # robots of a batch plan (RobotParams.columns)
        return np.maximum(params.b, front), -params.b
    return max(params.b, front), -params.b


@dataclass(frozen=True)
class _Part:
    """A rigid caster part: mass (kg), CoM (m, chassis frame at qpos0), diagonal inertia."""

    mass: float
    pos: NDArray[np.float64]
    diaginertia: NDArray[np.float64]


def _vector(*components: float) -> NDArray[np.float64]:
    """A 3-vector; of shape (3, n) when the components are arrays of n robots."""
    return np.stack(np.broadcast_arrays(*components))


CASTER_COUNTS = (1, 2)
"""Casters on the centre line: 2 (front and rear, the default) or 1 (front only)."""


def _caster_places(params: RobotParams, casters: int) -> list[tuple[str, float]]:
    """``(name, x)`` of the casters: front (and rear, unless there is 1)."""
    if casters not in CASTER_COUNTS:
        raise ValueError(f"casters must be 1 or 2, got {casters!r}")
    front, rear = caster_mounts(params)
    return [("front", front), ("rear", rear)][:casters]


def _swivel_parts(params: RobotParams, casters: int = 2) -> dict[str, tuple[_Part, _Part]]:
    """Fork and wheel of each swivel caster, placed at qpos0 (wheel trailing, swivel 0)."""
    rc = CASTER_RADIUS_FRACTION * params.r
    trail = CASTER_TRAIL_FRACTION * rc
    m = CASTER_PART_MASS
    parts = {}
    for name, x in _caster_places(params, casters):
        # The fork's CoM is half-way to the wheel axle; treat it as a small solid sphere.
        fork = _Part(
            m,
            _vector(x - trail / 2, 0.0, rc - params.r),
            _vector(*[0.4 * m * (rc / 2) ** 2] * 3),
        )
        # Caster wheel: a thin disc of radius rc spinning about y.
        wheel = _Part(
            m,
            _vector(x - trail, 0.0, rc - params.r),
            _vector(m * rc**2 / 4, m * rc**2 / 2, m * rc**2 / 4),
        )
        parts[name] = (fork, wheel)
    return parts


def _ball_parts(params: RobotParams, casters: int = 2) -> dict[str, _Part]:
    """Each sprung ball caster: a solid sphere of radius ``r / 3`` and mass
    :data:`CASTER_PART_MASS` touching the ground under its mount."""
    rc = CASTER_RADIUS_FRACTION * params.r
    m = CASTER_PART_MASS
    return {
        name: _Part(m, _vector(x, 0.0, rc - params.r), _vector(*[0.4 * m * rc**2] * 3))
        for name, x in _caster_places(params, casters)
    }


def _parts(
    params: RobotParams, caster: Caster, casters: int, suspension: Suspension
) -> dict[str, list[_Part]]:
    """The rigid parts that move relative to the chassis body, per caster: the swivel's
    fork and wheel, or the sprung ball (none for rigid ball casters)."""
    if caster == "swivel":
        return {k: list(v) for k, v in _swivel_parts(params, casters).items()}
    if suspension == "sprung":
        return {k: [v] for k, v in _ball_parts(params, casters).items()}
    return {}


def caster_supports(
    params: RobotParams, caster: Caster, casters: int = 2, suspension: Suspension = "sprung"
) -> list[CasterSupport]:
    """The casters as supports (front first): mount, contact point, sprung mass and load at
    rest (:func:`wmr_mujoco.model.support.static_loads`)."""
    parts = _parts(params, caster, casters, suspension)
    trail = CASTER_TRAIL_FRACTION * CASTER_RADIUS_FRACTION * params.r if caster == "swivel" else 0.0
    places = [
        (name, x, x - trail, float(sum(p.mass for p in parts.get(name, []))))
        for name, x in _caster_places(params, casters)
    ]
    return static_loads(params, places)[1]


class ChassisBody(NamedTuple):
    """The chassis body proper, without its caster parts (:func:`chassis_body`)."""

    mass: float
    """Mass (kg): ``m_c`` less the caster parts' (positive for a chassis that exists)."""
    com: NDArray[np.float64]
    """Centre of mass (m, chassis frame)."""
    izz: float
    """Yaw inertia about its own centre of mass (kg m^2; positive for one that exists)."""
    parts_mass: float
    """Mass of the caster parts (kg)."""


def chassis_body(
    params: RobotParams, caster: Caster, casters: int = 2, suspension: Suspension = "sprung"
) -> ChassisBody:
    """The chassis body proper with the ``caster`` variant's parts (``casters`` of them,
    :func:`_parts`: a swivel's fork and wheel, a sprung ball),
    chosen so that chassis + parts have mass ``m_c``, CoM at Pc = (d, 0, 0) and yaw inertia
    ``I_c`` about the vertical through Pc (parallel-axis theorem; parts are axis-aligned at
    qpos0 so their yaw inertia is their zz entry).

    Floats, or arrays for the robots of a batch plan (``RobotParams.columns``); a mass or
    yaw inertia that is not positive means no such chassis (:func:`chassis_inertial`
    refuses it, and so does ``wmr_mujoco.config.plausibility``).
    """
    parts = [p for group in _parts(params, caster, casters, suspension).values() for p in group]
    pc = _vector(params.d, 0.0, 0.0)
    m_parts = sum(p.mass for p in parts)
    mass = params.m_c - m_parts
    first_moment = params.m_c * pc - sum((p.mass * p.pos for p in parts), np.zeros_like(pc))
    with np.errstate(divide="ignore", invalid="ignore"):  # no chassis: refused by the callers
        com = first_moment / mass
    yaw_parts = sum(
        p.diaginertia[2] + p.mass * np.sum((p.pos - pc)[:2] ** 2, axis=0) for p in parts
    )
    izz = params.I_c - yaw_parts - mass * np.sum((com - pc)[:2] ** 2, axis=0)
    return ChassisBody(mass, com, izz, m_parts)


def chassis_inertial(
    params: RobotParams, caster: Caster, casters: int = 2, suspension: Suspension = "sprung"
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """Mass (kg), CoM (m) and diagonal inertia (kg m^2) of the chassis body proper with the
    ``caster`` variant's parts (``casters`` of them): what :func:`build_mjcf` puts in the MJCF
    (:func:`chassis_body`).

    Raises:
        ValueError: ``m_c`` or ``I_c`` too small for the caster parts (no such chassis).
    """
    body = chassis_body(params, caster, casters, suspension)
    if body.mass <= 0:
        raise ValueError(
            f"m_c = {params.m_c} kg is too small for the caster parts ({body.parts_mass} kg)"
        )
    if body.izz <= 0:
        raise ValueError(f"I_c = {params.I_c} kg m^2 is too small for the caster parts")
    return body.mass, body.com, np.array([params.I_c, params.I_c, body.izz])


def _add_casters(
    chassis: mjcf.Element,
    p: RobotParams,
    caster: Caster,
    casters: int,
    suspension: Suspension,
    timestep: float,
    friction: float,
    visual: mjcf.Element,
    sag: float,
) -> None:
    """The casters under ``chassis``: ball or swivel, sprung or rigid (:mod:`.support`)."""
    rc = CASTER_RADIUS_FRACTION * p.r
    supports = {s.name: s for s in caster_supports(p, caster, casters, suspension)}
    k = spring_stiffness(p, sag)
    damping = spring_damping(p, list(supports.values()), timestep, sag)

    def spring(body: mjcf.Element, name: str) -> None:
        # q > 0 lifts the caster into the chassis; the spring's force -k (q - springref)
        # is the preload downwards at q = 0, where the caster touches z = 0.
        body.add(
            "joint", name=f"caster_{name}_suspension", type="slide", axis=(0, 0, 1),
            stiffness=k, springref=-supports[name].preload / k + 0.0, damping=damping,
        )  # fmt: skip

    ball = {
        "type": "sphere",
        "size": (rc,),
        "material": "caster",
        "condim": 1,  # frictionless ...
        "priority": CASTER_PRIORITY,  # ... and it wins over the ground's friction, condim
    }
    if caster == "ball" and suspension == "rigid":
        for name, x in _caster_places(p, casters):
            # touches z = 0 with the chassis level
            chassis.add("geom", name=f"caster_{name}", pos=(x, 0.0, rc - p.r), **ball)
        return
    if caster == "ball":
        parts = _ball_parts(p, casters)
        for name, x in _caster_places(p, casters):
            body = chassis.add("body", name=f"caster_{name}_ball", pos=(x, 0.0, rc - p.r))
            spring(body, name)
            body.add(
                "inertial", mass=parts[name].mass, pos=(0, 0, 0),
                diaginertia=parts[name].diaginertia,
            )  # fmt: skip
            body.add("geom", name=f"caster_{name}", **ball)
        return
    swivel = _swivel_parts(p, casters)
    for name, x in _caster_places(p, casters):
        fork, cwheel = swivel[name]
        body = chassis.add("body", name=f"caster_{name}", pos=(x, 0.0, rc - p.r))
        if suspension == "sprung":
            spring(body, name)
        body.add("joint", name=f"caster_{name}_swivel", type="hinge", axis=(0, 0, 1))
        body.add(
            "inertial",
            mass=fork.mass,
            pos=fork.pos - np.array([x, 0.0, rc - p.r]),
            diaginertia=fork.diaginertia,
        )
        body.add(
            "geom",
            name=f"caster_{name}_fork",
            dclass=visual,
            type="capsule",
            fromto=(0.0, 0.0, 0.0, -CASTER_TRAIL_FRACTION * rc, 0.0, 0.0),
            size=(0.2 * rc,),
            material="caster",
        )
        cw = body.add(
            "body",
            name=f"caster_{name}_wheel",
            pos=(-CASTER_TRAIL_FRACTION * rc, 0.0, 0.0),
        )
        cw.add("joint", name=f"caster_{name}_wheel", type="hinge", axis=(0, 1, 0))
        cw.add("inertial", mass=cwheel.mass, pos=(0, 0, 0), diaginertia=cwheel.diaginertia)
        cw.add(
            "geom",
            name=f"caster_{name}_wheel",
            type="sphere",
            size=(rc,),
            material="caster",
            condim=3,
            friction=(friction, 0.0, 0.0),
        )


def build_mjcf(
    params: RobotParams = RobotParams(),  # noqa: B008 (frozen, immutable)
    *,
    caster: Caster = "ball",
    wheel: Wheel = "ideal",
    timestep: float = 1e-3,
    ground: bool | Ground = True,
    contact: ContactSettings = CONTACT,
    payload: Payload | None = None,
    casters: int = 2,
    suspension: Suspension = "sprung",
    spring_sag: float = SPRING_SAG,
) -> mjcf.RootElement:
    """The robot (and, with ``ground``, a floor and a light) as a dm_control MJCF tree.

    Args:
        params: robot parameters (SI units).
        caster: ``ball`` (frictionless ball casters) or ``swivel`` (swivel casters).
        wheel: ``ideal`` (single-point sphere contact) or ``wide`` (4 cm cylinder contact).
        timestep: physics time step (s).
        ground: ``True``: the flat floor plane ``floor`` and a light; a :class:`Ground`:
            that ground (:mod:`.ground`); ``False``: no ground.
        contact: contact and solver settings (default: the measured choice :data:`CONTACT`).
        payload: a payload on the deck (:mod:`.payload`), or none.
        casters: 2 (front and rear) or 1 (front only: three contacts, so on uneven ground
            the drive wheels keep theirs; ``docs/physics.md#casters``).
        suspension: ``sprung`` (each caster on a preloaded spring: the wheels' loads are
            determinate) or ``rigid`` (the casters fixed to the chassis; :mod:`.support`).
        spring_sag: the caster springs' stiffness as the sag (m) under the robot's weight
            (:data:`~wmr_mujoco.model.support.SPRING_SAG`; ``scripts/support_loads.py``).
    """
    _check_options(caster, wheel, timestep, suspension)
    p = params
    if p.I_w > 2.0 * p.I_m * (1.0 + 1e-12):
        # Triangle inequality of a rigid body's principal inertias (MuJoCo enforces it).
        raise ValueError(
            f"RobotParams.I_w = {p.I_w} must be <= 2 I_m = {2.0 * p.I_m}: a rigid wheel's spin "
            "inertia cannot exceed the sum of its two diametral inertias"
        )
    c = contact
    root = mjcf.RootElement(model=f"wmr_{caster}_{wheel}")
    root.compiler.angle = "radian"
    root.option.timestep = timestep
    root.option.integrator = c.integrator
    root.option.cone = c.cone
    root.option.impratio = c.impratio
    root.option.noslip_iterations = c.noslip_iterations
    getattr(root.visual, "global").offwidth = 1280  # (`global` is a keyword)
    getattr(root.visual, "global").offheight = 720

    # Robot geoms touch the floor (and user geoms) but never each other: contype 0 and
    # conaffinity 1 collides only with geoms whose contype is 1.
    root.default.geom.contype = 0
    root.default.geom.conaffinity = 1
    root.default.geom.solref = c.solref_at(timestep)
    root.default.geom.solimp = c.solimp
    visual = root.default.add("default", dclass="visual")
    visual.geom.contype = 0
    visual.geom.conaffinity = 0
    visual.geom.group = 1
    visual.geom.mass = 0

    root.asset.add("material", name="chassis", rgba=(0.2, 0.4, 0.8, 1.0))
    root.asset.add("material", name="wheel", rgba=(0.15, 0.15, 0.15, 1.0))
    root.asset.add("material", name="caster", rgba=(0.7, 0.7, 0.7, 1.0))

    if ground:
        root.asset.add(
            "texture",
            name="grid",
            type="2d",
            builtin="checker",
            rgb1=(0.85, 0.85, 0.85),
            rgb2=(0.7, 0.7, 0.7),
            width=512,
            height=512,
        )
        root.asset.add("material", name="grid", texture="grid", texrepeat=(1, 1), texuniform=True)
        root.worldbody.add("light", name="sun", pos=(0, 0, 10), dir=(0, 0, -1), directional=True)
        spec = FLAT if ground is True else ground
        assert isinstance(spec, Ground)
        add_ground(
            root,
            spec,
            condim=c.condim,
            friction=(spec.friction, c.torsional_friction, c.rolling_friction),
            material="grid",
        )

    chassis = root.worldbody.add("body", name="chassis", pos=(0.0, 0.0, p.r))
    chassis.add("freejoint", name="root")
    chassis.add("site", name="P0", pos=(0.0, 0.0, 0.0), size=(0.02,), rgba=(1, 0, 0, 1))
    chassis.add("site", name="Pc", pos=(p.d, 0.0, 0.0), size=(0.02,), rgba=(0, 1, 0, 1))
    x_front, x_rear = caster_mounts(p)
    chassis.add(
        "geom",
        name="chassis_visual",
        dclass=visual,
        type="box",
        pos=((x_front + x_rear) / 2, 0.0, 0.0),
        size=((x_front - x_rear) / 2, 0.8 * p.b, 0.25 * p.r),
        material="chassis",
    )

    _add_casters(chassis, p, caster, casters, suspension, timestep, c.friction, visual, spring_sag)
    mass, com, diaginertia = chassis_inertial(p, caster, casters, suspension)
    chassis.add("inertial", mass=mass, pos=com, diaginertia=diaginertia)
    if isinstance(ground, Ground) and ground.raised:
        # Steps, ramps and obstacles can reach the chassis: a collision box of its drawn
        # size (no mass: the inertial above is the chassis's).
        chassis.add(
            "geom", name="chassis_collision", type="box", group=3, rgba=(0, 0, 0, 0),
            pos=((x_front + x_rear) / 2, 0.0, 0.0),
            size=((x_front - x_rear) / 2, 0.8 * p.b, 0.25 * p.r), condim=3,
            friction=(c.friction, 0.0, 0.0), mass=0,
        )  # fmt: skip
    if payload is not None:
        add_payload(root, chassis, p, payload, timestep=timestep, deck_x=(x_rear, x_front))

    for side, y in (("right", -p.b), ("left", p.b)):
        body = chassis.add("body", name=f"wheel_{side}", pos=(0.0, y, 0.0))
        body.add("joint", name=f"wheel_{side}", type="hinge", axis=(0, 1, 0))
        body.add("inertial", mass=p.m_w, pos=(0, 0, 0), diaginertia=(p.I_m, p.I_w, p.I_m))
        cylinder = {"type": "cylinder", "size": (p.r, WIDE_WHEEL_WIDTH / 2), "zaxis": (0, 1, 0)}
        body.add("geom", name=f"wheel_{side}_visual", dclass=visual, material="wheel", **cylinder)
        collision = {"type": "sphere", "size": (p.r,)} if wheel == "ideal" else cylinder
        body.add(
            "geom",
            name=f"wheel_{side}_collision",
            condim=3,  # sliding friction only: no torsional friction against yawing
            friction=(c.friction, 0.0, 0.0),
            rgba=(0.0, 0.0, 0.0, 0.0),
            group=3,
            **collision,
        )

    for side in ("right", "left"):  # actuator order: right, left (the order of tau)
        root.actuator.add(
            "motor", name=f"motor_{side}", joint=f"wheel_{side}", gear=(1.0,), ctrllimited=False
        )
    return root


def to_xml(
    params: RobotParams = RobotParams(),  # noqa: B008 (frozen, immutable)
    *,
    caster: Caster = "ball",
    wheel: Wheel = "ideal",
    timestep: float = 1e-3,
    ground: bool | Ground = True,
    contact: ContactSettings = CONTACT,
    payload: Payload | None = None,
    casters: int = 2,
    suspension: Suspension = "sprung",
    native_motor: DcMotor | None = None,
    sensor_delay: float | None = None,
) -> str:
    """Self-contained MJCF string of :func:`build_mjcf` (floats to 17 significant digits).

    The strings of the last :data:`XML_CACHE_SIZE` distinct argument sets are kept: a
    sweep over the controller, the reference or the disturbance, and a study's trials on
    the same plants, build one robot many times, and dm_control takes about 20 ms for each.
    The key is the arguments' ``repr``, which tells apart every float (``-0.0`` from
    ``0.0`` too, which compare equal).

    ``native_motor``: the wheel actuators as MuJoCo's own DC motors with these parameters
    (:func:`~wmr_mujoco.model.actuators.with_native_motors`; ``ctrl`` stays the commanded
    wheel torque); ``sensor_delay``: MuJoCo sensors of the measured state, read that many
    seconds late (:func:`~wmr_mujoco.model.actuators.with_sensors`). Neither is used by the
    step loop yet (``docs/mujoco.md#native-dc-motor-and-delay``).
    """
    key = repr(
        (params, caster, wheel, timestep, ground, contact, payload, casters, suspension,
         native_motor, sensor_delay)
    )  # fmt: skip
    keep = "..." not in key  # numpy elides long arrays in a repr: no key for those
    with _XML_LOCK:  # a Dask worker may run several runs in threads
        xml = _XML_CACHE.get(key) if keep else None
        if xml is not None:
            _XML_CACHE.move_to_end(key)
            return xml
    root = build_mjcf(
        params,
        caster=caster,
        wheel=wheel,
        timestep=timestep,
        ground=ground,
        contact=contact,
        payload=payload,
        casters=casters,
        suspension=suspension,
    )
    xml = str(root.to_xml_string(precision=_XML_PRECISION))
    if native_motor is not None:
        xml = with_native_motors(xml, native_motor)
    if sensor_delay is not None:
        xml = with_sensors(xml, sensor_delay, timestep)
    if keep:
        with _XML_LOCK:
            _XML_CACHE[key] = xml
            while len(_XML_CACHE) > XML_CACHE_SIZE:
                _XML_CACHE.popitem(last=False)
    return xml


XML_CACHE_SIZE = 16
"""How many distinct robots' MJCF strings :func:`to_xml` keeps (a string is about 10 kB,
more with a height field)."""

_XML_CACHE: OrderedDict[str, str] = OrderedDict()
_XML_LOCK = threading.Lock()


def build_model(
    params: RobotParams = RobotParams(),  # noqa: B008 (frozen, immutable)
    *,
    caster: Caster = "ball",
    wheel: Wheel = "ideal",
    timestep: float = 1e-3,
    ground: bool | Ground = True,
    contact: ContactSettings = CONTACT,
    payload: Payload | None = None,
    casters: int = 2,
    suspension: Suspension = "sprung",
    native_motor: DcMotor | None = None,
    sensor_delay: float | None = None,
) -> mujoco.MjModel:
    """Compiled ``MjModel`` of :func:`build_mjcf`, compiled from the XML of :func:`to_xml`."""
    xml = to_xml(
        params,
        caster=caster,
        wheel=wheel,
        timestep=timestep,
        ground=ground,
        contact=contact,
        payload=payload,
        casters=casters,
        suspension=suspension,
        native_motor=native_motor,
        sensor_delay=sensor_delay,
    )
    return mujoco.MjModel.from_xml_string(xml)


def write_model(
    path: str | Path,
    params: RobotParams = RobotParams(),  # noqa: B008 (frozen, immutable)
    *,
    caster: Caster = "ball",
    wheel: Wheel = "ideal",
    ground: bool = True,
) -> Path:
    """Write :func:`to_xml` to ``path`` (for ``wmr model -o FILE.xml``); returns the path.

    The file is checked to compile before it is written.
    """
    xml = to_xml(params, caster=caster, wheel=wheel, ground=ground)
    mujoco.MjModel.from_xml_string(xml)  # fail before writing a broken file
    path = Path(path)
    path.write_text(xml, encoding="utf-8")
    return path
