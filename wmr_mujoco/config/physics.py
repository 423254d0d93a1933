"""The physics beyond the paper, from a validated scenario table: ground, contact settings,
payload, motors and encoders, with the checks that need more than one key.

Each key's own type and range are the schema's (:mod:`~wmr_mujoco.config.schema`); what is
checked here relates keys to each other or to the robot: a ramp long enough for its two
inclines, a terrain grid the model can hold, a contact time constant of at least two
physics steps (MuJoCo silently stiffens anything faster), a payload that sits on the deck
and keeps the robot's centre of mass inside its support polygon, a release time only for
a welded payload that is there, within the run; and no ground the plant cannot show (the
analytic plant has a flat floor that grips).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from wmr_mujoco import model as model_mod
from wmr_mujoco.config.plausibility import SUPPORT_MARGIN, one_robot, violated
from wmr_mujoco.config.plausibility import _inside_margin as inside_margin
from wmr_mujoco.config.plausibility import _support_polygon as support_polygon
from wmr_mujoco.config.schema import MotorSection, RobotSection, ScenarioError, build
from wmr_mujoco.model import CONTACT, ContactSettings
from wmr_mujoco.model.ground import (
    FLAT,
    MAX_TERRAIN_CELLS,
    Ground,
    ground_height,
)
from wmr_mujoco.model.payload import DECK_WIDTH_FRACTION, Payload, combined
from wmr_mujoco.model.support import Suspension
from wmr_mujoco.names import Caster
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant.motor import MotorParams


@dataclass(frozen=True)
class Physics:
    """The physics of a scenario beyond the paper (defaults: none of it).

    Attributes:
        casters: casters on the centre line (``robot.casters``): 2, or 1 (front only).
        suspension: how they carry the chassis (``robot.suspension``): sprung or rigid.
        ground: the ground (:class:`~wmr_mujoco.model.ground.Ground`).
        contact: contact and solver settings.
        payload: a payload on the deck, or None.
        motor: DC motors, or None (ideal torque sources).
    """

    casters: int
    suspension: Suspension
    ground: Ground = FLAT
    contact: ContactSettings = CONTACT
    payload: Payload | None = None
    motor: MotorParams | None = None


def check_start(
    ground: Ground, robot: RobotParams, casters: int, pose0: tuple[float, float, float]
) -> None:
    """The robot must start on the bare floor: no relief or terrain under a wheel or caster,
    no obstacle within reach of the chassis (it would start inside it)."""
    one_robot(robot, "the start on the ground")
    x, y, phi = pose0
    c, s = math.cos(phi), math.sin(phi)
    x0, y0 = x - robot.d * c, y - robot.d * s  # P0
    front, rear = model_mod.caster_mounts(robot)
    points = {
        "left wheel": (x0 - s * robot.b, y0 + c * robot.b),
        "right wheel": (x0 + s * robot.b, y0 - c * robot.b),
        "front caster": (x0 + c * front, y0 + s * front),
    }
    if casters == 2:
        points["rear caster"] = (x0 + c * rear, y0 + s * rear)
    for what, (px, py) in points.items():
        h = ground_height(ground, px, py)
        if h > 0.0:
            raise ScenarioError(
                f"ground: the robot's {what} would start {h * 100:.3g} cm up on the relief or "
                f"terrain at ({px:.3g}, {py:.3g}) m; move it (sim.pose0) or the ground feature "
                "(the robot is placed with every contact on the floor, z = 0)"
            )
    reach = math.hypot(max(front, -rear), robot.b) + robot.r
    for i, ob in enumerate(ground.obstacles):
        size = math.hypot(ob.size[0], ob.size[1]) / 2 if ob.shape == "box" else ob.size[0] / 2
        if math.hypot(ob.pos[0] - x0, ob.pos[1] - y0) < reach + size:
            raise ScenarioError(
                f"ground.obstacles.{i}: within {reach + size:.3g} m of the robot's start; the "
                "robot would start inside it"
            )


def ground_of(table: dict[str, Any]) -> Ground:
    """The :class:`Ground` of the validated ``ground`` section."""
    ground: Ground = build(Ground, table)
    for i, ramp in enumerate(ground.ramps):
        if ramp.x[1] - ramp.x[0] < 2.0 * ramp.length:
            raise ScenarioError(
                f"ground.ramps.{i}: x spans {ramp.x[1] - ramp.x[0]:g} m, less than its two "
                f"inclines of length {ramp.length:g} m"
            )
    for i, bump in enumerate(ground.bumps):
        if 0.0 < bump.radius < bump.height:
            raise ScenarioError(
                f"ground.bumps.{i}.radius: {bump.radius:g} m is below the height "
                f"{bump.height:g} m (0 makes a half-cylinder)"
            )
    for i, o in enumerate(ground.obstacles):
        n = 3 if o.shape == "box" else 2
        if len(o.size) != n:
            what = "[length, width, height]" if n == 3 else "[diameter, height]"
            raise ScenarioError(f"ground.obstacles.{i}.size: a {o.shape} takes {what}")
    terrain = ground.terrain
    if terrain.amplitude > 0.0:
        nrow, ncol = terrain.shape
        if nrow * ncol > MAX_TERRAIN_CELLS:
            raise ScenarioError(
                f"ground.terrain: {nrow} x {ncol} grid points (a step of wavelength / 8 over "
                f"the area); at most {MAX_TERRAIN_CELLS} (raise wavelength or shrink area)"
            )
    return ground


def contact_of(table: dict[str, Any], dt: float) -> ContactSettings:
    """The contact settings of the validated ``contact`` section for the physics step ``dt``."""
    contact: ContactSettings = build(ContactSettings, table)
    if not isinstance(contact.solref, str):  # not "auto"
        time_constant = contact.solref[0]
        if time_constant < 2.0 * dt * (1 - 1e-9):
            raise ScenarioError(
                f"contact.solref: time constant {time_constant:g} s is below 2 sim.dt = "
                f"{2.0 * dt:g} s, the stiffest MuJoCo allows (it would silently use that)"
            )
    return contact


def payload_of(
    table: dict[str, Any], robot: RobotParams, caster: Caster, casters: int = 2
) -> Payload | None:
    """The payload of the validated ``payload`` section (None for mass 0), checked against
    the deck of ``robot`` and the support polygon of its wheels and casters."""
    if table["mass"] == 0.0:
        return None
    payload: Payload = build(Payload, table)
    one_robot(robot, "the payload on the deck")
    if payload.mode == "slide" and payload.release > 0.0:
        raise ScenarioError(
            "payload.release: only a fixed payload is released; a sliding one "
            "leaves the deck by itself"
        )
    front, rear = model_mod.caster_mounts(robot)
    (x, y), (a, b, _) = payload.position, payload.size
    half_width = DECK_WIDTH_FRACTION * robot.b
    if not (rear <= x - a and x + a <= front and abs(y) + b <= half_width):
        raise ScenarioError(
            f"payload.position: the payload [{x - a:.3g}, {x + a:.3g}] x [{y - b:.3g}, "
            f"{y + b:.3g}] m does not fit on the deck [{rear:.3g}, {front:.3g}] x "
            f"[{-half_width:.3g}, {half_width:.3g}] m (chassis frame, from P0)"
        )
    mp = combined(robot, payload)
    point = ((robot.m_c * robot.d + payload.mass * x) / mp.m, payload.mass * y / mp.m)
    polygon = support_polygon(robot, caster)
    if casters == 1:
        polygon = [polygon[0], (0.0, robot.b), (0.0, -robot.b)]
    margin = inside_margin(point, polygon)
    if margin < SUPPORT_MARGIN * robot.b:
        raise ScenarioError(
            f"payload: with it the centre of mass ({point[0]:.3g}, {point[1]:.3g}) m is "
            f"{'only ' + format(margin, '.3g') + ' m inside' if margin > 0 else 'outside'} "
            f"the support polygon (needs {SUPPORT_MARGIN:g} b = {SUPPORT_MARGIN * robot.b:.3g} "
            "m); move it or make it lighter"
        )
    return payload


def motor_of(table: dict[str, Any]) -> MotorParams | None:
    """The motors of the validated ``motor`` section (None unless enabled)."""
    section: MotorSection = build(MotorSection, table)
    return section.motor if section.enabled else None


def check_casters(robot: RobotParams, caster: Caster, casters: int) -> None:
    """With one caster the support polygon is the triangle of the front caster and the
    wheels: the centre of mass must be ahead of the axle by the plausibility margin."""
    if casters == 2:
        return
    front = support_polygon(robot, caster)[0]
    triangle = [front, (0.0, robot.b), (0.0, -robot.b)]
    x_com = robot.m_c * robot.d / robot.m
    margin = inside_margin((x_com, 0.0), triangle)
    if violated(margin >= SUPPORT_MARGIN * robot.b):
        raise ScenarioError(
            f"robot.casters: with 1 caster the centre of mass (x = {x_com:.4g} m ahead of the "
            f"axle) must be at least {SUPPORT_MARGIN:g} b = {SUPPORT_MARGIN * robot.b:.3g} m "
            "inside the triangle of the front caster and the wheels; use 2 casters or a larger "
            "robot.d"
        )


def physics_of(table: dict[str, Any], robot: RobotParams, caster: Caster, dt: float) -> Physics:
    """Everything of :class:`Physics` from a validated scenario table."""
    variant: RobotSection = build(RobotSection, table["robot"], params=robot)
    casters = variant.casters
    check_casters(robot, caster, casters)
    ground = ground_of(table["ground"])
    if ground != FLAT:
        check_start(ground, robot, casters, tuple(table["sim"]["pose0"]))
        check_plant_shows(table["sim"]["plant"], ground)
    check_release(table["payload"])
    return Physics(
        ground=ground,
        contact=contact_of(table["contact"], dt),
        payload=payload_of(table["payload"], robot, caster, casters),
        motor=motor_of(table["motor"]),
        casters=casters,
        suspension=variant.suspension,
    )


def check_plant_shows(plant: str, ground: Ground) -> None:
    """The analytic plant's ground is flat and grips (eq. 2 has no slope, relief, slip or
    contact): a scenario that asks it for one is refused, naming the key, rather than run
    on a flat floor as if it showed the effect."""
    if plant != "analytic":
        return
    shown = {
        "ground.slope": ground.slope > 0.0,
        "ground.regions": bool(ground.regions),
        "ground.steps": bool(ground.steps),
        "ground.bumps": bool(ground.bumps),
        "ground.ramps": bool(ground.ramps),
        "ground.obstacles": bool(ground.obstacles),
        "ground.terrain.amplitude": ground.terrain.amplitude > 0.0,
    }
    asked = [key for key, on in shown.items() if on]
    if asked:
        raise ScenarioError(
            f"{asked[0]}: the analytic plant cannot show it (its ground is flat and grips: "
            "no slope, relief, terrain, obstacles or friction regions); use sim.plant = "
            "mujoco, or leave the ground plain"
        )


def check_release(payload: dict[str, Any]) -> None:
    """A release of no payload (``payload.mass`` 0) cannot act: refused."""
    release = payload["release"]
    if release > 0.0 and payload["mass"] == 0.0:
        raise ScenarioError(
            f"payload.release: {release!r} s, but payload.mass = 0: there is no payload to "
            "release (set payload.mass, or leave payload.release at 0)"
        )


def after_the_end(payload: Payload | None, duration: float) -> str | None:
    """Why a payload's release cannot act in a run of ``duration`` (s): it falls at or
    after the end; ``None`` if it can (or there is none).

    Not refused by the validation itself, which a scenario shortened for a look (its
    first seconds, as the tests and the fingerprints take them) must pass: the commands
    that run a scenario as given refuse it (``wmr run``)."""
    if payload is None or payload.release <= 0.0 or payload.release < duration:
        return None
    return (
        f"payload.release: {payload.release!r} s is not before the end of the run "
        f"(sim.duration = {duration!r} s): the release would never happen; shorten "
        "payload.release or lengthen sim.duration"
    )


__all__ = [
    "Physics",
    "after_the_end",
    "contact_of",
    "ground_of",
    "motor_of",
    "payload_of",
    "physics_of",
]
