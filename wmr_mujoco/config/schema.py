"""The scenario schema, read from the declarations of the dataclasses each key ends up in.

A scenario has the sections ``robot``, ``controller`` (with ``nominal``, ``kinematic``,
``torque``), ``reference``, ``disturbance``, ``sim`` and ``output``, and the physics beyond
the paper: ``ground``, ``contact``, ``payload`` and ``motor`` (every effect off by default).
:class:`ScenarioFile` lays them out; each key is declared once
(:func:`~wmr_mujoco.keys.param`: default, check, meaning, unit) on the dataclass its value
ends up in: :class:`~wmr_mujoco.params.RobotParams`,
:class:`~wmr_mujoco.control.ControllerSpec`, :class:`~wmr_mujoco.sim.SimOptions`,
:class:`~wmr_mujoco.model.ground.Ground`, :class:`~wmr_mujoco.model.ContactSettings`,
:class:`~wmr_mujoco.model.payload.Payload`, :class:`~wmr_mujoco.plant.motor.MotorParams`,
and here the few that have no other home. :data:`SCHEMA` (key -> :class:`Field`, section ->
its schema) is read from them, so every key has a default and a file only states what
differs. Loading and the :class:`~wmr_mujoco.config.Scenario` object are in
:mod:`wmr_mujoco.config.scenario`.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from wmr_mujoco import reference as ref_mod
from wmr_mujoco.config.limits import MAX_NESTING
from wmr_mujoco.control import ControllerSpec
from wmr_mujoco.keys import (
    FINITE,
    NON_NEGATIVE,
    Field,
    Interval,
    ScenarioError,
    Schema,
    as_given,
    boolean,
    build,
    choice,
    flat_keys,
    integer,
    number,
    param,
    plain,
    schema_of,
    section,
    show,
    string,
    unknown_key,
)
from wmr_mujoco.model import ContactSettings
from wmr_mujoco.model.ground import Ground
from wmr_mujoco.model.payload import Payload
from wmr_mujoco.model.support import SUSPENSIONS, Suspension
from wmr_mujoco.names import (
    CASTERS,
    DYNAMIC_MODELS,
    PLANTS,
    WHEELS,
    Caster,
    DynamicModel,
    PlantName,
    Wheel,
)
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant.motor import MotorParams
from wmr_mujoco.sim import SimOptions


def check_depth(value: Any, key: str, limit: int = MAX_NESTING) -> None:
    """Refuse tables and lists nested deeper than ``limit`` (walked without recursion)."""
    stack: list[tuple[Any, str, int]] = [(value, key, 0)]
    while stack:
        v, where, depth = stack.pop()
        if isinstance(v, dict):
            items = [(f"{where}.{k}" if where else str(k), c) for k, c in v.items()]
        elif isinstance(v, list):
            items = [(f"{where}[{i}]", c) for i, c in enumerate(v)]
        else:
            continue
        if depth >= limit:
            raise ScenarioError(
                f"{where or 'scenario'}: tables and lists nested more than {limit} deep"
            )
        stack.extend((c, w, depth + 1) for w, c in items)


def heading(key: str, v: Any) -> float | str:
    if isinstance(v, str):
        return choice(("auto", "periodic", "tangent"))(key, v)
    return FINITE(key, v)


def even(lo: int, hi: int) -> Any:
    """An even integer in ``[lo, hi]`` (a video frame's side: H.264 halves it)."""
    within = integer(lo, hi=hi)

    def check(key: str, v: Any) -> int:
        value = within(key, v)
        if value % 2:
            raise ScenarioError(f"{key}: expected an even number of pixels, got {value}")
        return value

    return check


# A message period must fit a log's nanosecond clock and a step must not flood it.
_RATE = number(0.01, hi=1.0e4)


# --------------------------------------------------------------------------- the sections
@dataclass(frozen=True)
class RobotSection:
    """``[robot]``: the plant's parameters and how the MJCF builder builds it."""

    params: RobotParams = section(RobotParams, "plant", flat=True)
    caster: Caster = param(
        "ball", choice(CASTERS), "caster variant: ball (low-friction sphere) or swivel"
    )
    wheel: Wheel = param(
        "ideal",
        choice(WHEELS),
        "wheel contact: ideal (one point) or wide (4 cm cylinder, unmodelled dynamics)",
    )
    casters: int = param(
        2,
        integer(1, hi=2),
        "casters on the centre line: 2 (front and rear) or 1 (front only: on uneven "
        "ground the drive wheels keep their contact)",
    )
    suspension: Suspension = param(
        "sprung",
        choice(SUSPENSIONS),
        "how the casters carry the chassis: sprung (each on a preloaded spring, so the "
        "wheels' loads follow the statics) or rigid (fixed to the chassis)",
    )


@dataclass(frozen=True)
class ReferenceSpec:
    """``[reference]``: the path's kind and initial heading; the kind's own keys (its
    constructor's arguments, ``wmr_mujoco.reference``) are its ``options``."""

    kind: str = param(
        "sinusoid",
        choice(ref_mod.REFERENCE_KINDS),
        "reference path: " + ", ".join(ref_mod.REFERENCE_KINDS),
    )
    phi0: float | str = param(
        "auto", heading, "initial reference heading: auto, periodic, tangent or a number (rad)"
    )
    soft_start: float = param(
        0.0,
        number(0.0, hi=600.0),
        "soft start (s): the reference robot starts from rest and reaches its speed over "
        "this time, on the same path (eq. 4 kept exact); 0 = none, up to 600",
    )
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DisturbanceSection:
    """``[disturbance]``: the terms of ``tau_d`` (each checked against its kind's
    constructor, ``wmr_mujoco.disturbances``) and a factor on all of them."""

    scale: float = param(1.0, NON_NEGATIVE, "factor multiplying every disturbance term")
    terms: tuple[dict[str, Any], ...] = param(
        (),
        as_given,
        "list of disturbance terms {kind = ..., ...}: sinusoid, constant, step, impulse, noise",
    )


@dataclass(frozen=True)
class SimSection:
    """``[sim]``: which plant steps, and the options of the run."""

    plant: PlantName = param("mujoco", choice(PLANTS), "plant: " + " or ".join(PLANTS))
    analytic_model: DynamicModel = param(
        "physical_wheels", choice(DYNAMIC_MODELS), "dynamic model of the analytic plant"
    )
    options: SimOptions = section(SimOptions, flat=True)


@dataclass(frozen=True)
class MotorSection:
    """``[motor]``: DC motors, off unless enabled."""

    enabled: bool = param(False, boolean, "DC motors between the torque command and the wheels")
    motor: MotorParams = section(MotorParams, flat=True)


@dataclass(frozen=True)
class OutputOptions:
    """``[output]``: what a run writes and streams."""

    log: bool = param(True, boolean, "write run.mcap")
    plots: bool = param(True, boolean, "write the paper's figures as PNG")
    display_rate_hz: float = param(
        50.0, _RATE, "rate of /tf in the log ({unit}), 0.01 to 10000", "Hz"
    )
    scene_rate_hz: float = param(
        5.0,
        _RATE,
        "rate of /scene ({unit}); each message repeats the robot and both paths, so seeking "
        "works, hence a lower rate than /tf; 0.01 to 10000",
        "Hz",
    )
    live_host: str = param("127.0.0.1", string, "host of the live Foxglove WebSocket server")
    live_port: int = param(
        8765,
        integer(0, hi=65535),
        "port of the live Foxglove WebSocket server, 0 (any free port) to 65535",
    )
    live_rate_hz: float = param(
        50.0,
        _RATE,
        "rate of the per-step channels and time broadcasts of the live view ({unit} of "
        "simulated time; the log keeps every step), 0.01 to 10000",
        "Hz",
    )
    video: bool = param(
        False, boolean, "render the robot's world into the log (/camera) and video.mp4"
    )
    video_rate_hz: float = param(
        10.0, number(0.1, hi=60.0), "frames per second of simulated time, 0.1 to 60"
    )
    video_width: int = param(640, even(16, 1280), "frame width ({unit}), even, 16 to 1280", "px")
    video_height: int = param(360, even(16, 720), "frame height ({unit}), even, 16 to 720", "px")


@dataclass(frozen=True)
class ScenarioFile:
    """A scenario file's layout: its sections, in the order a resolved scenario is written."""

    description: str = param("", string, "one-line description of the scenario")
    robot: RobotSection = section(RobotSection)
    controller: ControllerSpec = section(ControllerSpec)
    reference: ReferenceSpec = section(ReferenceSpec)
    disturbance: DisturbanceSection = section(DisturbanceSection)
    sim: SimSection = section(SimSection)
    ground: Ground = section(Ground)
    contact: ContactSettings = section(ContactSettings)
    payload: Payload = section(Payload)
    motor: MotorSection = section(MotorSection)
    output: OutputOptions = section(OutputOptions)


SCHEMA: Schema = schema_of(ScenarioFile)
"""Every fixed key: key -> :class:`Field`, section -> its schema (the kind-specific keys of
``reference`` and the disturbance terms are checked against their constructors)."""


def defaults(schema: Schema) -> dict[str, object]:
    return {
        k: copy.deepcopy(v.default) if isinstance(v, Field) else defaults(v)
        for k, v in schema.items()
    }


def all_keys() -> list[str]:
    """Every fixed scenario key, dotted (kind-specific reference/disturbance keys excluded)."""
    return sorted(flat_keys(SCHEMA))


def key_docs() -> dict[str, tuple[Any, str]]:
    """Dotted key -> (default, description), for documentation."""
    return {k: (f.default, f.doc) for k, f in sorted(flat_keys(SCHEMA).items())}


def validate(table: Mapping[str, Any], schema: Schema, prefix: str, out: dict[str, Any]) -> None:
    for key, value in table.items():
        full = f"{prefix}{key}"
        spec = schema.get(key)
        if spec is None:
            raise unknown_key(full, [f"{prefix}{k}" for k in schema])
        if isinstance(spec, Field):
            out[key] = spec.check(full, value)
        else:
            if not isinstance(value, dict):
                raise ScenarioError(f"{full}: expected a table (section), got {show(value)}")
            validate(value, spec, full + ".", out.setdefault(key, {}))


__all__ = [
    "SCHEMA",
    "DisturbanceSection",
    "Field",
    "Interval",
    "MotorSection",
    "OutputOptions",
    "ReferenceSpec",
    "RobotSection",
    "ScenarioError",
    "ScenarioFile",
    "SimSection",
    "all_keys",
    "build",
    "check_depth",
    "defaults",
    "flat_keys",
    "key_docs",
    "plain",
    "show",
    "validate",
]
