"""Scenario files (TOML): loading, ``--set`` overrides, the :class:`Scenario` object,
bundled scenarios.

Validation happens before anything runs: unknown keys (with the closest valid key
suggested), wrong types, non-finite or out-of-range values all raise
:class:`~wmr_mujoco.config.schema.ScenarioError`, whose message names the key. The keys,
defaults and checkers are in :mod:`wmr_mujoco.config.schema`.
"""

from __future__ import annotations

import difflib
import functools
import inspect
import threading
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from numpy.typing import NDArray

from wmr_mujoco import disturbances as dist_mod
from wmr_mujoco import reference as ref_mod
from wmr_mujoco.config import limits as limits_mod
from wmr_mujoco.config import plausibility
from wmr_mujoco.config.limits import Limits
from wmr_mujoco.config.physics import Physics, physics_of
from wmr_mujoco.config.plausibility import NotColumnwise
from wmr_mujoco.config.schema import (
    SCHEMA,
    DisturbanceSection,
    Interval,
    OutputOptions,
    ReferenceSpec,
    RobotSection,
    ScenarioError,
    SimSection,
    build,
    check_depth,
    defaults,
    flat_keys,
    plain,
    show,
    validate,
)
from wmr_mujoco.control import (
    BUILTIN_CONTROLLERS,
    ControllerSpec,
    PluginError,
    available_controllers,
    plugin_factory,
)
from wmr_mujoco.keys import FINITE, choice, integer, is_number, unknown_key, vector
from wmr_mujoco.outputs import special_kind
from wmr_mujoco.params import FIELDS, RobotParams
from wmr_mujoco.plant.motor import MotorParams
from wmr_mujoco.sim import SensorOptions, SimOptions, whole_multiple


# --------------------------------------------------------------------------- the scenario
@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the project's dataclasses plus the resolved table.

    Attributes:
        name: bundled name or file stem.
        description: one line.
        robot: the plant's parameters.
        caster, wheel: MJCF variants of the plant.
        controller: everything the controller is built from.
        reference: reference path kind and options.
        disturbance_terms: validated disturbance terms (``kind`` plus options), unscaled.
        disturbance_scale: factor on every term.
        sim: runner options.
        plant: ``mujoco`` or ``analytic``.
        analytic_model: dynamic model of the analytic plant.
        output: what the run writes and streams.
        physics: ground, contact settings, payload and motors (``docs/physics.md``); the
            motors and encoders are also in ``sim`` (what the step loop takes).
        table: the full resolved table (every key), as TOML would hold it.
    """

    name: str
    description: str
    robot: RobotParams
    caster: str
    wheel: str
    controller: ControllerSpec
    reference: ReferenceSpec
    disturbance_terms: tuple[dict[str, Any], ...]
    disturbance_scale: float
    sim: SimOptions
    plant: str
    analytic_model: str
    output: OutputOptions
    physics: Physics
    table: dict[str, Any]
    limits: Limits = field(default_factory=Limits, compare=False, repr=False)

    def to_toml(self) -> str:
        """The resolved scenario as TOML (every key, defaults filled in)."""
        return tomli_w.dumps(self.table)

    def with_overrides(self, sets: Mapping[str, Any]) -> Scenario:
        """A new scenario with dotted keys replaced by (already typed) values."""
        table = plain(self.table)  # a copy: the table holds only dicts, lists and scalars
        for key, value in sets.items():
            set_dotted(table, key, value)
        return from_table(table, name=self.name, limits=self.limits)


def set_dotted(table: dict[str, Any], key: str, value: Any) -> None:
    """Set ``a.b.c`` (list items by index: ``disturbance.terms.0.amplitude``) in ``table``."""
    parts = key.split(".")
    if not all(parts):
        raise ScenarioError(f"--set {key}: empty part in dotted key")
    node: Any = table
    for i, part in enumerate(parts[:-1]):
        where = ".".join(parts[: i + 1])
        if isinstance(node, list):
            node = _list_item(node, part, where)
        else:
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, (dict, list)):
                raise ScenarioError(f"{where}: is a value, not a table; cannot set {key}")
            node = nxt
    last = parts[-1]
    if isinstance(node, list):
        idx = _index(node, last, key)
        node[idx] = value
    else:
        node[last] = value


def _index(node: list[Any], part: str, where: str) -> int:
    if not part.isdigit() or int(part) >= len(node):
        raise ScenarioError(f"{where}: expected a list index 0..{len(node) - 1}, got {part!r}")
    return int(part)


def _list_item(node: list[Any], part: str, where: str) -> Any:
    return node[_index(node, part, where)]


def parse_set(item: str) -> tuple[str, Any]:
    """``KEY=VALUE`` with VALUE parsed as a TOML value (bare words are strings)."""
    if "=" not in item:
        raise ScenarioError(f"--set {show(item)}: expected KEY=VALUE")
    key, raw = item.split("=", 1)
    key, raw = key.strip(), raw.strip()
    if not key:
        raise ScenarioError(f"--set {show(item)}: empty key")
    if key.count(".") >= limits_mod.MAX_NESTING:
        raise ScenarioError(
            f"--set {show(key)}: more than {limits_mod.MAX_NESTING} parts in a dotted key"
        )
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except RecursionError:
        raise ScenarioError(
            f"--set {key}: value nested more than {limits_mod.MAX_NESTING} deep"
        ) from None
    except tomllib.TOMLDecodeError:
        if any(c in raw for c in "[]{}\"'=,#") or not raw.isprintable():
            raise ScenarioError(
                f"--set {key}: cannot parse value {show(raw)} (use TOML syntax)"
            ) from None
        value = raw  # a bare word: a string, e.g. controller.type=smc
    check_depth(value, key)
    return key, value


def _signature_keys(fn: Callable[..., Any]) -> dict[str, inspect.Parameter]:
    return {
        n: p
        for n, p in inspect.signature(fn).parameters.items()
        if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
    }


def _pair(key: str, v: Any) -> Any:
    """A number or two numbers (right, left or x, y), kept as given."""
    if is_number(v):
        return FINITE(key, v)
    return list(vector(2, broadcast=False)(key, v))


def _point_list(key: str, v: Any) -> list[list[float]]:
    """A list of at most :data:`~wmr_mujoco.config.limits.MAX_WAYPOINTS` points ``[x, y]``."""
    if not isinstance(v, list):
        raise ScenarioError(f"{key}: expected a list of [x, y] points, got {show(v)}")
    if len(v) > limits_mod.MAX_WAYPOINTS:
        raise ScenarioError(
            f"{key}: {len(v)} points; at most {limits_mod.MAX_WAYPOINTS} (the spline through them "
            "solves a dense system whose memory grows as the square of the count)"
        )
    check = vector(2, broadcast=False)
    return [list(check(f"{key}[{i}]", p)) for i, p in enumerate(v)]


# How each annotation of a path or disturbance constructor is checked (its signature is
# the schema of the kind's own keys); anything else falls back to _check_loose.
_BY_ANNOTATION: dict[str, Callable[[str, Any], Any]] = {
    "float": FINITE,
    "int": integer(1, hi=4096),
    "Pair": _pair,
    "Sequence[float]": lambda k, v: list(vector(2, broadcast=False)(k, v)),
    "ArrayLike": _point_list,
}


def _check_options(
    prefix: str, options: dict[str, Any], fn: Callable[..., Any], skip: set[str]
) -> dict[str, Any]:
    allowed = {k: p for k, p in _signature_keys(fn).items() if k not in skip}
    clean: dict[str, Any] = {}
    for key, value in options.items():
        if key not in allowed:
            raise unknown_key(f"{prefix}.{key}", [f"{prefix}.{k}" for k in allowed])
        annotation = allowed[key].annotation  # a NamedTuple's is a ForwardRef
        name = getattr(annotation, "__forward_arg__", str(annotation))
        check = _BY_ANNOTATION.get(name, _check_loose)
        clean[key] = check(f"{prefix}.{key}", value)
    return clean


def _check_loose(key: str, value: Any) -> Any:
    """Numbers finite, lists of finite numbers, strings and booleans as they are."""
    if is_number(value):
        return FINITE(key, value)
    if isinstance(value, list):
        return [_check_loose(f"{key}[{i}]", v) for i, v in enumerate(value)]
    if isinstance(value, (str, bool)):
        return value
    raise ScenarioError(f"{key}: expected a number, a list or a string, got {show(value)}")


_DISTURBANCE_FNS: dict[str, Callable[..., Any]] = dist_mod.KINDS


def _section(raw: dict[str, Any], key: str) -> dict[str, object]:
    """``raw[key]`` as a table (absent: empty); anything else is refused, naming the key."""
    value = raw.pop(key, {})
    if not isinstance(value, dict):
        raise ScenarioError(f"{key}: expected a table (section), got {show(value)}")
    return dict(value)


def from_table(
    raw: Mapping[str, Any], *, name: str = "scenario", limits: Limits | None = None
) -> Scenario:
    """Validate a raw scenario table (as parsed from TOML, overrides applied) into a Scenario.

    Every section and value is type-checked, the robot checked for physical plausibility
    (:mod:`~wmr_mujoco.config.plausibility`) and the run's memory estimated against
    ``limits`` (default: :class:`~wmr_mujoco.config.limits.Limits`) before anything is built.
    """
    if not isinstance(raw, Mapping):
        raise ScenarioError(f"scenario: expected a table, got {show(raw)}")
    check_depth(raw, "")
    table = plain(_DEFAULTS)
    raw = dict(raw)
    ref_raw = _section(raw, "reference")
    dist_raw = _section(raw, "disturbance")
    validate(raw, SCHEMA, "", table)

    # reference: kind first, then the kind's own keys
    fixed = ("kind", "phi0", "soft_start")
    ref_fixed: dict[str, Any] = {k: ref_raw.pop(k) for k in fixed if k in ref_raw}
    validate(ref_fixed, SCHEMA["reference"], "reference.", table["reference"])
    kind = table["reference"]["kind"]
    path_fn = ref_mod._PATHS[kind]
    ref_opts = _check_options("reference", ref_raw, path_fn, set())
    table["reference"].update(ref_opts)

    # disturbance: scale and a list of terms
    terms_raw = dist_raw.get("terms", [])
    validate(
        {k: v for k, v in dist_raw.items() if k != "terms"},
        SCHEMA["disturbance"],
        "disturbance.",
        table["disturbance"],
    )
    if not isinstance(terms_raw, list):
        raise ScenarioError(f"disturbance.terms: expected a list of tables, got {show(terms_raw)}")
    if len(terms_raw) > limits_mod.MAX_TERMS:
        raise ScenarioError(
            f"disturbance.terms: {len(terms_raw)} terms; at most {limits_mod.MAX_TERMS} "
            "(each is evaluated at every physics step)"
        )
    terms: list[dict[str, Any]] = []
    for i, term in enumerate(terms_raw):
        where = f"disturbance.terms.{i}"
        if not isinstance(term, dict):
            raise ScenarioError(f"{where}: expected a table {{kind = ...}}, got {show(term)}")
        term = dict(term)
        kind_t = choice(_DISTURBANCE_FNS)(f"{where}.kind", term.pop("kind", None))
        opts = _check_options(where, term, _DISTURBANCE_FNS[kind_t], {"seed"})
        try:
            dist_mod.make_disturbance(kind_t, **opts)
        except (ValueError, TypeError, ArithmeticError) as exc:
            raise ScenarioError(f"{where}: {exc}") from None
        _check_can_act(where, kind_t, opts, table["sim"])
        terms.append({"kind": kind_t, **opts})
    table["disturbance"]["terms"] = terms

    return _build(table, name, limits if limits is not None else Limits())


def _check_can_act(where: str, kind: str, opts: Mapping[str, Any], sim: Mapping[str, Any]) -> None:
    """A disturbance term whose values cannot act as given is refused: noise of frequencies
    above the Nyquist rate of the physics step that applies it (they would alias to others)."""
    if kind == "noise" and "bandwidth" in opts:
        nyquist = 0.5 / float(sim["dt"])
        if opts["bandwidth"] > nyquist:
            raise ScenarioError(
                f"{where}.bandwidth: {opts['bandwidth']!r} Hz is above the Nyquist rate "
                f"1 / (2 sim.dt) = {nyquist:g} Hz of the physics step that applies tau_d "
                "(its higher frequencies would alias to lower ones)"
            )


def _params(section: dict[str, Any], key: str) -> RobotParams:
    """The robot of a table's section; a plan's robots when some of its values are arrays
    (a joint check over the combinations of a batch, :attr:`JointCheck.columns`)."""
    if any(isinstance(section[name], np.ndarray) for name in FIELDS):
        return RobotParams.columns(section)
    try:
        return RobotParams(**{name: section[name] for name in FIELDS})
    except ValueError as exc:
        raise ScenarioError(f"{key}: {exc}") from None


# The checks of values together, each a function of the table whose every value has passed
# its own key's check. ``_build`` calls them all; a batch calls each on the combinations
# of the varied keys it reads (JOINT_CHECKS), so that a plan is checked without building
# every run's scenario.
def _checked_robot(table: dict[str, Any]) -> RobotParams:
    """The plant, a physical robot whose dynamic model in use is well-posed."""
    robot = _params(table["robot"], "robot")
    section = table["robot"]
    plausibility.check_robot(robot, caster=section["caster"], casters=section["casters"])
    plausibility.check_model(robot, table["sim"]["analytic_model"], "sim.analytic_model")
    return robot


def _checked_nominal(table: dict[str, Any]) -> RobotParams:
    """The controller's nominal model, plausible and well-posed under ``controller.model``."""
    c = table["controller"]
    nominal = _params(c["nominal"], "controller.nominal")
    plausibility.check_ranges(nominal, "controller.nominal")
    plausibility.check_model(nominal, c["model"], "controller.nominal")
    return nominal


def _checked_controller_type(table: dict[str, Any]) -> str:
    """A controller this process can build: built in, or a plugin whose entry point loads
    (its factory is called when the run is built)."""
    name = str(table["controller"]["type"])
    known = _controller_names()
    if name not in known:
        raise ScenarioError(
            f"controller.type: unknown controller {show(name)}; expected one of "
            f"{sorted(known)} (plugins register under the entry-point group "
            f"'wmr_mujoco.controllers')"
        )
    if name not in BUILTIN_CONTROLLERS:
        try:
            plugin_factory(name)
        except PluginError as exc:
            raise ScenarioError(str(exc)) from None
    return name


def _checked_physics(table: dict[str, Any]) -> Physics:
    """Ground, contact, payload, motors and caster parts, for the robot they carry."""
    robot = _params(table["robot"], "robot")
    return physics_of(table, robot, table["robot"]["caster"], table["sim"]["dt"])


def _checked_sim(
    table: dict[str, Any],
    *,
    nominal: RobotParams | None = None,
    motor: MotorParams | None = None,
) -> tuple[SimOptions, int, int]:
    """``(sim, n_steps, delay_steps)``: periods that are whole multiples of one another.

    ``nominal`` (the encoders' odometry) and ``motor`` are carried into ``sim``, not
    checked here; without them (the periods' joint check) the options' defaults stand in.
    """
    s = table["sim"]
    odometry = {} if nominal is None else {"odometry_r": nominal.r, "odometry_b": nominal.b}
    sensor = build(SensorOptions, s["sensor"], **odometry)
    sim = build(SimOptions, s, sensor=sensor, motor=motor)
    try:
        sim.substeps()
        n_steps = sim.n_steps()
        delay_steps = 0
        if sensor.delay > 0:
            delay_steps = whole_multiple(
                sensor.delay, sim.control_dt, "sim.sensor.delay", "sim.control_dt"
            )
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    if sensor.delay >= sim.duration:
        raise ScenarioError(
            f"sim.sensor.delay: {sensor.delay!r} s must be shorter than sim.duration = "
            f"{sim.duration!r} s (the controller would never see a measurement)"
        )
    return sim, n_steps, delay_steps


def _checked_reference(table: dict[str, Any], limits: Limits) -> ReferenceSpec:
    """The reference, built for ``robot.d``, and the run's memory within ``limits``."""
    _, n_steps, delay_steps = _checked_sim(table)
    d = float(table["robot"]["d"])
    r = table["reference"]
    ref = build(
        ReferenceSpec, r, options={k: v for k, v in r.items() if k not in SCHEMA["reference"]}
    )
    frozen = _frozen(ref.options)
    _check_memory(table, ref, d, frozen, n_steps, delay_steps, limits)
    problem = _reference_problem(ref.kind, d, ref.phi0, frozen)
    if problem is not None:
        raise ScenarioError(f"reference: {problem}")
    return ref


@dataclass(frozen=True)
class JointCheck:
    """A check of several keys' values together, beyond each key's own check.

    Attributes:
        name: what it checks, for messages and tests.
        keys: the dotted keys (or sections) it reads.
        check: ``check(table, limits)`` on a table whose every value passed its own key's
            check; raises :class:`ScenarioError`. ``None``: only the whole validation
            (:func:`from_table`) covers it.
        columns: the keys ``check`` also takes as arrays, one element per combination of
            a batch's varied keys (the robot's numbers: the plausibility checks are written
            for floats and arrays alike, ``wmr_mujoco.config.plausibility``).
    """

    name: str
    keys: tuple[str, ...]
    check: Callable[[dict[str, Any], Limits], object] | None
    columns: frozenset[str] = frozenset()

    def reads(self, key: str) -> bool:
        """Whether ``key`` (a dotted key or a section) is, holds or lies in one it reads."""
        return any(
            key == k or key.startswith(k + ".") or k.startswith(key + ".") for k in self.keys
        )


# What the periods (and so the step count and the memory) are made of.
_SIM_KEYS = ("sim.duration", "sim.dt", "sim.control_dt", "sim.sensor.delay")

# The robots' numbers, which the robot checks take as arrays.
_ROBOT = frozenset(f"robot.{name}" for name in FIELDS)
_NOMINAL = frozenset(f"controller.nominal.{name}" for name in FIELDS)

JOINT_CHECKS: tuple[JointCheck, ...] = (
    JointCheck("robot", ("robot", "sim.analytic_model"), lambda t, _: _checked_robot(t), _ROBOT),
    JointCheck(
        "nominal model",
        ("controller.nominal", "controller.model"),
        lambda t, _: _checked_nominal(t),
        _NOMINAL,
    ),
    JointCheck("controller", ("controller.type",), lambda t, _: _checked_controller_type(t)),
    JointCheck(
        "physics",
        (
            "robot",
            "ground",
            "contact",
            "payload",
            "motor",
            "sim.pose0",
            "sim.dt",
            "sim.plant",
        ),
        lambda t, _: _checked_physics(t),
        _ROBOT,
    ),
    JointCheck("periods", _SIM_KEYS, lambda t, _: _checked_sim(t)),
    JointCheck(
        "reference and memory",
        ("reference", "robot.d", *_SIM_KEYS, "output.plots", "output.log"),
        _checked_reference,
    ),
    # Checked while the table is read (from_table), not on a validated table:
    JointCheck("reference options", ("reference",), None),
    JointCheck("disturbance terms", ("disturbance.terms", "sim.dt"), None),
)
"""Every check of values together that :func:`from_table` makes (besides each key's own).
A batch checks these on the combinations of its varied keys instead of validating every
run's scenario (``wmr_mujoco.sweep.plan``); ``tests/unit/test_batch_units.py`` holds the two
ways to the same verdict."""


class OverrideChecker:
    """Whether ``base.with_overrides(values)`` would refuse ``values``, at a fraction of its
    cost: each value through its own key's checker, then the :data:`JOINT_CHECKS` that read
    those keys, on ``base``'s validated table with the values put in. A key without a
    checker of its own (a section, a list item, a reference kind's option, a disturbance
    term) and a joint check that only the whole validation covers take the whole
    validation instead. The messages are the whole validation's.
    """

    def __init__(self, base: Scenario) -> None:
        self.base = base
        self._fields = {k: f for k, f in flat_keys(SCHEMA).items() if k != "disturbance.terms"}

    def has_own_check(self, key: str) -> bool:
        """Whether ``key`` has a checker of its own (``check({key: v}, ())`` makes only it)."""
        return key in self._fields

    def checks_an_interval(self, key: str) -> bool:
        """Whether ``key``'s own check is a number's range (:class:`~.schema.Interval`):
        values between two it passes pass too."""
        spec = self._fields.get(key)
        return spec is not None and isinstance(spec.check, Interval)

    def needs_whole(self, key: str) -> bool:
        """Whether :meth:`check` takes the whole validation for ``key``: it has no checker
        of its own, or a joint check that only the whole validation covers reads it."""
        return not self.has_own_check(key) or any(
            c.check is None and c.reads(key) for c in JOINT_CHECKS
        )

    def check(self, values: Mapping[str, Any], checks: Iterable[JointCheck] | None = None) -> None:
        """Raise :class:`ScenarioError` if ``values`` (dotted key -> value) are refused as
        overrides of the base scenario, by their keys' checks and by ``checks`` (default:
        every joint check that reads one of the keys)."""
        if checks is None:
            checks = [c for c in JOINT_CHECKS if any(c.reads(k) for k in values)]
        checks = tuple(checks)
        clean: dict[str, Any] = {}
        for key, value in values.items():
            spec = self._fields.get(key)
            if spec is None:
                break
            if isinstance(value, (dict, list)):  # nesting counts from the table's root
                parts = key.split(".")
                wrapped: Any = value
                for part in reversed(parts):
                    wrapped = {part: wrapped}
                check_depth(wrapped, "")
            clean[key] = plain(spec.check(key, value))
        else:
            if all(c.check is not None for c in checks):
                table = _with_values(self.base.table, clean)
                for c in checks:
                    assert c.check is not None
                    c.check(table, self.base.limits)
                return
        self.base.with_overrides(values)

    def check_columns(self, columns: Mapping[str, NDArray[np.float64]], check: JointCheck) -> None:
        """``check`` on many combinations at once: ``columns`` maps each key to an array of
        its values, one element per combination, every one of which has passed its key's
        own check (the keys among ``check.columns``).

        Raises:
            FailedAt: the index of the first combination that fails (:meth:`check` on it
                alone gives the message).
            NotColumnwise: ``check`` takes these values one combination at a time.
        """
        if check.check is None or not set(columns) <= check.columns:
            raise NotColumnwise(check.name)
        check.check(_with_values(self.base.table, columns), self.base.limits)


def _with_values(table: dict[str, Any], values: Mapping[str, Any]) -> dict[str, object]:
    """``table`` with the dotted keys set to ``values``, copying only the tables on the way."""
    out = dict(table)
    for key, value in values.items():
        node = out
        *path, last = key.split(".")
        for part in path:
            child = dict(node[part])
            node[part] = child
            node = child
        node[last] = value
    return out


def _build(table: dict[str, Any], name: str, limits: Limits) -> Scenario:
    robot = _checked_robot(table)
    nominal = _checked_nominal(table)
    spec = build(
        ControllerSpec,
        table["controller"],
        type=_checked_controller_type(table),
        nominal=nominal,
    )
    physics = _checked_physics(table)
    sim, _, _ = _checked_sim(table, nominal=nominal, motor=physics.motor)
    ref = _checked_reference(table, limits)
    variant = build(RobotSection, table["robot"], params=robot)
    plants = build(SimSection, table["sim"], options=sim)
    disturbance = build(DisturbanceSection, table["disturbance"])
    return Scenario(
        name=name,
        description=table["description"],
        robot=robot,
        caster=variant.caster,
        wheel=variant.wheel,
        controller=spec,
        reference=ref,
        disturbance_terms=disturbance.terms,
        disturbance_scale=disturbance.scale,
        sim=sim,
        plant=plants.plant,
        analytic_model=plants.analytic_model,
        output=build(OutputOptions, table["output"]),
        physics=physics,
        table=plain(table),  # plain TOML types (tuples -> lists)
        limits=limits,
    )


@functools.cache
def _controller_names() -> tuple[str, ...]:
    """The controllers this process can build: scanning the installed distributions' entry
    points costs about 30 ms, once per process instead of once per validated run."""
    return tuple(available_controllers())


@functools.lru_cache(maxsize=256)
def _path_shape(kind: str, options: Any) -> tuple[float | None, float, float] | str:
    """``(period, end_time, max |p'|)`` of a reference path, or the message of a bad one."""
    try:
        path = ref_mod._PATHS[kind](**dict(options))
        return path.period, path.end_time, limits_mod.path_max_speed(path)
    except (ValueError, TypeError, ArithmeticError) as exc:
        return str(exc)


def _check_memory(
    table: dict[str, Any],
    ref: ReferenceSpec,
    d: float,
    frozen: Any,
    n_steps: int,
    delay_steps: int,
    limits: Limits,
) -> None:
    """Refuse a run whose estimated memory exceeds ``limits``, naming what drives it."""
    shape = _path_shape(ref.kind, frozen)
    if isinstance(shape, str):
        raise ScenarioError(f"reference: {shape}")
    period, end_time, speed = shape
    duration = table["sim"]["duration"]
    nodes = limits_mod.heading_table_nodes(
        period=period, end_time=end_time, max_speed=speed, d=d, phi0=ref.phi0, duration=duration
    )
    out = table["output"]
    figures = bool(out["plots"] and out["log"])
    need = limits_mod.estimate_run_bytes(
        n_steps=n_steps, figures=figures, heading_nodes=nodes, delay_steps=delay_steps
    )
    if need <= limits.max_memory_bytes:
        return
    fmt = limits_mod.format_bytes
    hint = (
        f"raise it with {limits.flag} GIB" if limits.flag else "the physical memory of this machine"
    )
    if nodes * limits_mod.HEADING_NODE_BYTES > n_steps * limits_mod.ROW_BYTES:
        what = (
            f"reference: the reference robot's heading table needs {nodes:.3g} nodes for "
            f"robot.d = {d!r} m at path speeds up to {speed:.3g} m/s"
        )
    else:
        what = f"sim.duration: {duration!r} s is {n_steps:.3g} control steps" + (
            " (figures on: the log is read back whole)" if figures else ""
        )
    raise ScenarioError(
        f"{what}; the run would need about {fmt(need)} of memory, more than the limit "
        f"{fmt(limits.max_memory_bytes)} ({hint})"
    )


def _frozen(x: Any) -> Any:
    """A hashable copy of a TOML value (lists become tuples, tables sorted item tuples)."""
    if isinstance(x, dict):
        return tuple(sorted((k, _frozen(v)) for k, v in x.items()))
    if isinstance(x, (list, tuple)):
        return tuple(_frozen(v) for v in x)
    return x


def _reference_problem(kind: str, d: float, phi0: float | str, options: Any) -> str | None:
    """Build the reference (:func:`reference_for`'s cache) so that bad path options fail
    during validation; the message, or ``None``."""
    try:
        _cached_reference(kind, d, phi0, options, 0.0, threading.get_ident())
    except (ValueError, TypeError, ArithmeticError) as exc:
        return str(exc)
    return None


@functools.lru_cache(maxsize=256)
def _cached_reference(
    kind: str, d: float, phi0: float | str, options: Any, soft_start: float, thread: int
) -> ref_mod.PathReference:
    # Per thread: a PathReference extends its heading table lazily, which two threads must
    # not do at once. Within a thread sharing is exact: its samples do not depend on what
    # was asked before (PathReference's docstring).
    del thread
    return ref_mod.make_reference(kind, d=d, phi0=phi0, soft_start=soft_start, **dict(options))


def reference_for(scn: Scenario) -> ref_mod.PathReference:
    """The reference robot of ``scn``, built once per process (and thread) for equal specs.

    A batch validates every run up front and its runs mostly share the reference;
    building one integrates its heading ODE (about 0.1 s for the paper's sinusoid).
    """
    ref = scn.reference
    return _cached_reference(
        ref.kind, scn.robot.d, ref.phi0, _frozen(ref.options), ref.soft_start,
        threading.get_ident(),
    )  # fmt: skip


_DEFAULTS = defaults(SCHEMA)


# --------------------------------------------------------------------------- loading
def bundled_names() -> list[str]:
    """Names of the scenarios shipped inside the package."""
    files = resources.files("wmr_mujoco") / "scenarios"
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def bundled_text(name: str) -> str:
    return (resources.files("wmr_mujoco") / "scenarios" / f"{name}.toml").read_text("utf-8")


def _parse_toml(text: str, where: str) -> dict[str, object]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: malformed TOML: {exc}") from None
    except RecursionError:  # the parser recurses once per nested array or inline table
        raise ScenarioError(
            f"{where}: tables and lists nested more than {limits_mod.MAX_NESTING} deep"
        ) from None


def read_table(source: str) -> tuple[dict[str, Any], str, str]:
    """Parse a bundled name or a TOML file: ``(table, name, text)``; errors name the file.

    Files larger than :data:`~wmr_mujoco.config.limits.MAX_SCENARIO_BYTES` or nested deeper
    than :data:`~wmr_mujoco.config.limits.MAX_NESTING` are refused before they are parsed.
    """
    if source in bundled_names():
        text = bundled_text(source)
        where, name = f"bundled scenario {source!r}", source
    else:
        path = Path(source)
        try:
            exists = path.exists()
        except (OSError, ValueError) as exc:  # a name too long, a NUL byte
            raise ScenarioError(f"{show(source)}: cannot read: {exc}") from None
        if not path.suffix and not exists:
            hint = difflib.get_close_matches(source, bundled_names(), n=1)
            extra = f"; did you mean {hint[0]!r}?" if hint else f"; bundled: {bundled_names()}"
            raise ScenarioError(f"{show(source)}: no such bundled scenario or file{extra}")
        if (kind := special_kind(path)) is not None:
            raise ScenarioError(f"{show(source)}: is {kind}, not a scenario file")
        if not path.is_file():
            what = "a folder, not a scenario file" if path.is_dir() else "file not found"
            raise ScenarioError(f"{show(source)}: {what}")
        try:
            size = path.stat().st_size
            if size > limits_mod.MAX_SCENARIO_BYTES:
                raise ScenarioError(
                    f"{source}: {limits_mod.format_bytes(size)}; a scenario file may hold at "
                    f"most {limits_mod.format_bytes(limits_mod.MAX_SCENARIO_BYTES)}"
                )
            with path.open("rb") as f:  # read no more than the limit, whatever stat said
                data = f.read(limits_mod.MAX_SCENARIO_BYTES + 1)
            if len(data) > limits_mod.MAX_SCENARIO_BYTES:
                raise ScenarioError(f"{source}: larger than a scenario file may be")
            text = data.decode("utf-8-sig")  # a byte-order mark is not part of the TOML
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"{source}: cannot read: {exc}") from None
        # A file name of any bytes: the name the scenario goes by is text (it is written
        # in logs, stores and messages), its undecodable bytes shown as \xNN.
        where = str(path)
        name = path.stem.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    table = _parse_toml(text, where)
    check_depth(table, "")
    return table, name, text


def load(source: str, sets: Iterable[str] = (), *, limits: Limits | None = None) -> Scenario:
    """Load a bundled scenario or TOML file, apply ``--set KEY=VALUE`` items, validate."""
    table, name, _ = read_table(source)
    for item in sets:
        key, value = parse_set(item)
        set_dotted(table, key, value)
    return from_table(table, name=name, limits=limits)


def describe_bundled() -> dict[str, str]:
    """Bundled scenario name -> its one-line description."""
    out = {}
    for n in bundled_names():
        table, _, _ = read_table(n)
        out[n] = str(table.get("description", ""))
    return out
