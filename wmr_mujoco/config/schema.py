"""The scenario schema: every key, its default, its documentation and its checker.

A scenario has the sections ``robot``, ``controller`` (with ``nominal``, ``kinematic``,
``torque``), ``reference``, ``disturbance``, ``sim`` and ``output``, and the physics beyond
the paper: ``ground``, ``contact``, ``payload`` and ``motor`` (every effect off by default).
Every key has a default (:data:`SCHEMA`), so a file only states what differs. Plant
parameters (``robot.*``) and the controller's nominal model (``controller.nominal.*``) are
separate keys: uncertainty means they differ.

A checker takes ``(key, value)`` and returns the clean value or raises
:class:`ScenarioError` naming the key. Loading and the :class:`~wmr_mujoco.config.Scenario`
object are in :mod:`wmr_mujoco.config.scenario`.
"""

from __future__ import annotations

import copy
import difflib
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, fields
from typing import Any

from wmr_mujoco import reference as ref_mod
from wmr_mujoco.config.limits import MAX_NESTING
from wmr_mujoco.control import D_HAT_LAWS, REALISATIONS, KinematicGains, TorqueGains
from wmr_mujoco.model import CONTACT
from wmr_mujoco.model.ground import EXTENT, HALF_WIDTH, OBSTACLE_SHAPES, Terrain
from wmr_mujoco.model.payload import PAYLOAD_MODES, Payload
from wmr_mujoco.model.support import SUSPENSIONS
from wmr_mujoco.names import CASTERS, DYNAMIC_MODELS, PLANTS, WHEELS
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant.motor import MotorParams
from wmr_mujoco.sim import SensorOptions, SimOptions


class ScenarioError(ValueError):
    """A bad scenario: the message names the key (or file) and what was expected.

    The message is one line whatever the user's text held: a line break or another control
    character in a key, a value or a file name is shown escaped (``\\n``).
    """

    def __init__(self, message: object = "", *args: object) -> None:
        text = str(message)
        if not text.isprintable():
            text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
        super().__init__(text, *args)


# --------------------------------------------------------------------------- field specs
@dataclass(frozen=True)
class Field:
    """One scenario key: its default, a one-line doc, and a checker returning the clean value."""

    default: Any
    doc: str
    check: Callable[[str, Any], Any]


def show(v: Any, limit: int = 60) -> str:
    """``repr(v)``, cut to ``limit`` characters: a message stays one readable line."""
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 5] + " ...)"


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


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


@dataclass(frozen=True)
class Interval:
    """The check of a number: finite, at least ``lo`` (above it when ``lo_open``), at most
    ``hi``. What lies between two numbers it passes, it passes: a batch checks only the
    smallest and the largest of a Monte-Carlo spec's samples."""

    lo: float | None = None
    lo_open: bool = False
    hi: float | None = None

    def __call__(self, key: str, v: Any) -> float:
        lo, hi = self.lo, self.hi
        if not is_number(v):
            raise ScenarioError(f"{key}: expected a number, got {show(v)}")
        try:
            v = float(v)
        except OverflowError:  # an integer beyond float range
            raise ScenarioError(f"{key}: expected a finite number, got {show(v)}") from None
        if not math.isfinite(v):
            raise ScenarioError(f"{key}: expected a finite number, got {v!r}")
        if lo is not None and (v <= lo if self.lo_open else v < lo):
            raise ScenarioError(f"{key}: must be {'>' if self.lo_open else '>='} {lo:g}, got {v!r}")
        if hi is not None and v > hi:
            raise ScenarioError(f"{key}: must be <= {hi:g}, got {v!r}")
        return v


def number(lo: float | None = None, *, lo_open: bool = False, hi: float | None = None) -> Interval:
    """The check of a number in a range (:class:`Interval`)."""
    return Interval(lo, lo_open, hi)


def integer(lo: int | None = None, *, hi: int | None = None) -> Callable[[str, Any], int]:
    def check(key: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(f"{key}: expected an integer, got {show(v)}")
        if lo is not None and v < lo:
            raise ScenarioError(f"{key}: must be >= {lo}, got {show(v)}")
        if hi is not None and v > hi:
            raise ScenarioError(f"{key}: must be <= {hi}, got {show(v)}")
        return int(v)

    return check


def vector(
    n: int, lo: float | None = None, *, lo_open: bool = False, broadcast: bool = True
) -> Callable[[str, Any], tuple[float, ...]]:
    item = number(lo, lo_open=lo_open)

    def check(key: str, v: Any) -> tuple[float, ...]:
        if is_number(v) and broadcast:
            v = [v] * n
        if not isinstance(v, (list, tuple)) or len(v) != n:
            what = f"a number or a list of {n} numbers" if broadcast else f"a list of {n} numbers"
            raise ScenarioError(f"{key}: expected {what}, got {show(v)}")
        return tuple(item(f"{key}[{i}]", x) for i, x in enumerate(v))

    return check


def choice(options: Iterable[str]) -> Callable[[str, Any], str]:
    opts = tuple(options)

    def check(key: str, v: Any) -> str:
        if not isinstance(v, str) or v not in opts:
            hint = difflib.get_close_matches(str(v)[:100], opts, n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ScenarioError(f"{key}: expected one of {list(opts)}, got {show(v)}{extra}")
        return v

    return check


def string(key: str, v: Any) -> str:
    if not isinstance(v, str):
        raise ScenarioError(f"{key}: expected a string, got {show(v)}")
    return v


def boolean(key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ScenarioError(f"{key}: expected true or false, got {show(v)}")
    return v


def any_table(key: str, v: Any) -> dict[str, Any]:
    """A free-form table of numbers, strings, booleans, lists and tables: what JSON can hold
    too (a run's options go into its log's metadata and a batch's run ids), so no dates."""
    if not isinstance(v, dict):
        raise ScenarioError(f"{key}: expected a table, got {show(v)}")
    stack: list[tuple[str, Any]] = [(key, v)]
    while stack:
        where, x = stack.pop()
        if isinstance(x, dict):
            stack.extend((f"{where}.{k}", c) for k, c in x.items())
        elif isinstance(x, list):
            stack.extend((f"{where}[{i}]", c) for i, c in enumerate(x))
        elif isinstance(x, float) and not math.isfinite(x):
            raise ScenarioError(f"{where}: expected a finite number, got {x!r}")
        elif not isinstance(x, (str, int, float, bool)):
            raise ScenarioError(
                f"{where}: expected a number, string, boolean, list or table, got {show(x)}"
            )
    return dict(v)


def heading(key: str, v: Any) -> float | str:
    if isinstance(v, str):
        return choice(("auto", "periodic", "tangent"))(key, v)
    return number()(key, v)


def span(lo: float, hi: float) -> Callable[[str, Any], list[float]]:
    """A list ``[a, b]`` of numbers with ``lo <= a < b <= hi``."""
    item = number(lo, hi=hi)

    def check(key: str, v: Any) -> list[float]:
        if not isinstance(v, (list, tuple)) or len(v) != 2:
            raise ScenarioError(f"{key}: expected a list [from, to] of 2 numbers, got {show(v)}")
        a, b = (item(f"{key}[{i}]", x) for i, x in enumerate(v))
        if not a < b:
            raise ScenarioError(f"{key}: expected from < to, got {show(v)}")
        return [a, b]

    return check


def sized(lengths: Iterable[int], lo: float, hi: float) -> Callable[[str, Any], list[float]]:
    """A list of ``lengths`` numbers, each in ``(lo, hi]``."""
    ns = tuple(lengths)
    item = number(lo, lo_open=True, hi=hi)

    def check(key: str, v: Any) -> list[float]:
        if not isinstance(v, (list, tuple)) or len(v) not in ns:
            what = " or ".join(str(n) for n in ns)
            raise ScenarioError(f"{key}: expected a list of {what} numbers, got {show(v)}")
        return [item(f"{key}[{i}]", x) for i, x in enumerate(v)]

    return check


MAX_ITEMS = 100
"""Most entries of each list of ground features (each is a geom of the model)."""


def table_list(
    items: Mapping[str, Field], required: Iterable[str], what: str, max_items: int = MAX_ITEMS
) -> Callable[[str, Any], list[dict[str, Any]]]:
    """A list of at most ``max_items`` tables with the keys ``items`` (``required`` ones
    must be given, the others take their defaults); entries are named ``KEY.I.SUBKEY``, as
    ``--set`` writes them."""
    needed = tuple(required)

    def check(key: str, v: Any) -> list[dict[str, Any]]:
        if not isinstance(v, list):
            raise ScenarioError(f"{key}: expected a list of tables ({what}), got {show(v)}")
        if len(v) > max_items:
            raise ScenarioError(f"{key}: {len(v)} entries; at most {max_items}")
        out = []
        for i, entry in enumerate(v):
            where = f"{key}.{i}"
            if not isinstance(entry, dict):
                raise ScenarioError(f"{where}: expected a table ({what}), got {show(entry)}")
            clean: dict[str, Any] = {}
            for k, x in entry.items():
                if k not in items:
                    raise unknown_key(f"{where}.{k}", [f"{where}.{n}" for n in items])
                clean[k] = items[k].check(f"{where}.{k}", x)
            for k in needed:
                if k not in clean:
                    raise ScenarioError(f"{where}: missing key {k!r} ({items[k].doc})")
            for k, spec in items.items():
                clean.setdefault(k, copy.deepcopy(spec.default))
            out.append(clean)
        return out

    return check


def condim(key: str, v: Any) -> int:
    value = integer(1, hi=6)(key, v)
    if value not in (1, 3, 4, 6):
        raise ScenarioError(f"{key}: expected one of 1, 3, 4, 6 (MuJoCo's condim), got {value}")
    return value


def area(key: str, v: Any) -> list[float]:
    """``[x0, x1, y0, y1]`` within ``+-EXTENT`` with ``x0 < x1`` and ``y0 < y1`` (m)."""
    if not isinstance(v, (list, tuple)) or len(v) != 4:
        raise ScenarioError(f"{key}: expected [x0, x1, y0, y1] (m), got {show(v)}")
    item = number(-EXTENT, hi=EXTENT)
    x0, x1, y0, y1 = (item(f"{key}[{i}]", x) for i, x in enumerate(v))
    if not (x0 < x1 and y0 < y1):
        raise ScenarioError(f"{key}: expected x0 < x1 and y0 < y1, got {show(v)}")
    return [x0, x1, y0, y1]


def caster_count(key: str, v: Any) -> int:
    value = integer(1, hi=2)(key, v)
    return value


def solref(key: str, v: Any) -> str | list[float]:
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


def solimp(key: str, v: Any) -> list[float]:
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


def _even(lo: int, hi: int) -> Callable[[str, Any], int]:
    """An even integer in ``[lo, hi]`` (a video frame's side: H.264 halves it)."""
    within = integer(lo, hi=hi)

    def check(key: str, v: Any) -> int:
        value = within(key, v)
        if value % 2:
            raise ScenarioError(f"{key}: expected an even number of pixels, got {value}")
        return value

    return check


_POS = number(0.0, lo_open=True)
_NONNEG = number(0.0)
# A message period must fit a log's nanosecond clock and a step must not flood it.
_RATE = number(0.01, hi=1.0e4)

_PARAM_DOCS = {
    "b": "half the distance between the driven wheels (m)",
    "r": "wheel radius (m)",
    "d": "distance from the axle midpoint P0 forward to the centre of mass Pc (m)",
    "m_c": "chassis mass (kg)",
    "m_w": "mass of one driven wheel (kg)",
    "I_c": "chassis yaw inertia about Pc (kg m^2)",
    "I_w": "wheel spin inertia (kg m^2)",
    "I_m": "wheel inertia about a diameter (kg m^2)",
}


def _param_fields(prefix: str) -> dict[str, Field]:
    default = RobotParams()
    return {
        f.name: Field(
            getattr(default, f.name),
            f"{prefix}: {_PARAM_DOCS[f.name]}",
            _NONNEG if f.name == "d" else _POS,
        )
        for f in fields(RobotParams)
    }


_K, _T = KinematicGains(), TorqueGains()
_S, _SENS = SimOptions(), SensorOptions()
_TERRAIN, _PAYLOAD, _MOTOR = Terrain(), Payload(mass=1.0), MotorParams()
_COORD = number(-EXTENT, hi=EXTENT)
_SPAN = span(-EXTENT, EXTENT)
_Y = Field([-HALF_WIDTH, HALF_WIDTH], "extent across the path (m)", _SPAN)
_HEIGHT = number(0.0, lo_open=True, hi=1.0)

GROUND: Schema = {
    "friction": Field(
        CONTACT.friction,
        "sliding friction of the floor and the relief, 0.001 to 10",
        number(1e-3, hi=10.0),
    ),
    "slope": Field(0.0, "inclination of the whole ground (rad), 0 to 0.6", number(0.0, hi=0.6)),
    "slope_heading": Field(
        0.0, "direction in which the ground rises (rad, world frame)", number(-10.0, hi=10.0)
    ),
    "regions": Field(
        [],
        "friction regions {x = [x0, x1], y = [y0, y1], friction = ...}, later over earlier",
        table_list(
            {
                "x": Field(None, "extent along x (m)", _SPAN),
                "y": _Y,
                "friction": Field(None, "sliding friction, 0.001 to 10", number(1e-3, hi=10.0)),
            },
            ("x", "friction"),
            "friction regions",
        ),
    ),
    "steps": Field(
        [],
        "raised slabs across the path {x = [x0, x1], height = ..., y = [y0, y1]} (m)",
        table_list(
            {
                "x": Field(None, "extent along x (m)", _SPAN),
                "height": Field(None, "height (m), up to 1", _HEIGHT),
                "y": _Y,
            },
            ("x", "height"),
            "steps",
        ),
    ),
    "bumps": Field(
        [],
        "cylinders across the path {x = ..., height = ..., radius = 0 (= height), y} (m)",
        table_list(
            {
                "x": Field(None, "position along x (m)", _COORD),
                "height": Field(None, "height above the floor (m), up to 1", _HEIGHT),
                "radius": Field(
                    0.0, "cylinder radius (m), 0 (= height) or >= height", number(0.0, hi=10.0)
                ),
                "y": _Y,
            },
            ("x", "height"),
            "bumps",
        ),
    ),
    "ramps": Field(
        [],
        "ramps {x = [x0, x1], height = ..., length = run of each incline, y} (m)",
        table_list(
            {
                "x": Field(None, "extent along x (m)", _SPAN),
                "height": Field(None, "height of the plateau (m), up to 1", _HEIGHT),
                "length": Field(None, "horizontal run of each incline (m)", number(1e-3, hi=100.0)),
                "y": _Y,
            },
            ("x", "height", "length"),
            "ramps",
        ),
    ),
    "obstacles": Field(
        [],
        "static obstacles {shape = box|cylinder, pos = [x, y], size = [l, w, h] | [diameter, "
        "h], yaw = 0, friction = 0 (the ground's)} (m, rad)",
        table_list(
            {
                "shape": Field(None, "box or cylinder", choice(OBSTACLE_SHAPES)),
                "pos": Field(None, "centre (x, y) (m)", vector(2, broadcast=False)),
                "size": Field(
                    None, "box [l, w, h], cylinder [diameter, h] (m)", sized((2, 3), 0.0, 50.0)
                ),
                "yaw": Field(0.0, "rotation about the vertical (rad)", number(-10.0, hi=10.0)),
                "friction": Field(
                    0.0, "its sliding friction, 0 (the ground's) to 10", number(0.0, hi=10.0)
                ),
            },
            ("shape", "pos", "size"),
            "obstacles",
        ),
    ),
    "terrain": {
        "amplitude": Field(
            _TERRAIN.amplitude,
            "rough terrain: peak-to-peak height (m), 0 (none) to 0.5",
            number(0.0, hi=0.5),
        ),
        "wavelength": Field(
            _TERRAIN.wavelength,
            "rough terrain: dominant wavelength (m), 0.05 to 100",
            number(0.05, hi=100.0),
        ),
        "area": Field(list(_TERRAIN.area), "rough terrain: [x0, x1, y0, y1] it covers (m)", area),
        "seed": Field(
            _TERRAIN.seed,
            "rough terrain: seed of its random field, 0 to 2^63 - 1",
            integer(0, hi=2**63 - 1),
        ),
    },
}

CONTACT_KEYS: Schema = {
    "condim": Field(
        CONTACT.condim,
        "contact dimension of the ground: 1 frictionless, 3 sliding, "
        "4 + torsional, 6 + rolling friction",
        condim,
    ),
    "solref": Field(
        "auto",
        "contact [time constant (s), damping ratio]; auto = [2 sim.dt, "
        f"{CONTACT.damping_ratio:g}], the stiffest MuJoCo allows",
        solref,
    ),
    "solimp": Field(
        list(CONTACT.solimp),
        "contact impedance [dmin, dmax, width (m)] or with [..., midpoint, power]",
        solimp,
    ),
    "impratio": Field(
        CONTACT.impratio,
        "frictional to normal impedance ratio (elliptic cone), 0.1 to 1000",
        number(0.1, hi=1000.0),
    ),
    "noslip_iterations": Field(
        CONTACT.noslip_iterations,
        "noslip solver iterations after the main solver, 0 to 1000",
        integer(0, hi=1000),
    ),
    "torsional_friction": Field(
        CONTACT.torsional,
        "torsional friction of the ground (m), used with condim 4 and 6",
        number(0.0, hi=1.0),
    ),
    "rolling_friction": Field(
        CONTACT.rolling,
        "rolling friction of the ground (m), used with condim 6",
        number(0.0, hi=1.0),
    ),
}

PAYLOAD: Schema = {
    "mass": Field(0.0, "payload mass (kg); 0 = no payload", number(0.0, hi=1.0e4)),
    "position": Field(
        list(_PAYLOAD.position),
        "payload centre (x, y) on the deck, chassis frame from P0 (m)",
        vector(2, broadcast=False),
    ),
    "size": Field(
        list(_PAYLOAD.size), "payload half sizes (length, width, height) (m)", sized((3,), 0.0, 5.0)
    ),
    "mode": Field(
        _PAYLOAD.mode,
        "fixed (welded until payload.release) or slide (rests on the deck under friction)",
        choice(PAYLOAD_MODES),
    ),
    "release": Field(
        _PAYLOAD.release, "time the weld of a fixed payload is switched off (s); 0 = never", _NONNEG
    ),
    "friction": Field(
        _PAYLOAD.friction,
        "payload-deck sliding friction (slide), 0.001 to 10",
        number(1e-3, hi=10.0),
    ),
}

MOTOR: Schema = {
    "enabled": Field(False, "DC motors between the torque command and the wheels", boolean),
    "resistance": Field(
        _MOTOR.resistance, "motor armature resistance (ohm)", number(0.0, lo_open=True, hi=100.0)
    ),
    "inductance": Field(
        _MOTOR.inductance,
        "motor armature inductance (H); 0 = current follows the voltage at once",
        number(0.0, hi=1.0),
    ),
    "torque_constant": Field(
        _MOTOR.torque_constant,
        "motor torque constant k_t (N m/A)",
        number(0.0, lo_open=True, hi=10.0),
    ),
    "back_emf_constant": Field(
        _MOTOR.back_emf_constant,
        "motor back-EMF constant k_e (V s/rad)",
        number(0.0, lo_open=True, hi=10.0),
    ),
    "gear_ratio": Field(
        _MOTOR.gear_ratio, "motor turns per wheel turn, 1 to 1000", number(1.0, hi=1000.0)
    ),
    "voltage_limit": Field(
        _MOTOR.voltage_limit, "driver supply voltage (V)", number(0.0, lo_open=True, hi=1000.0)
    ),
    "current_limit": Field(
        _MOTOR.current_limit, "driver current limit (A)", number(0.0, lo_open=True, hi=1000.0)
    ),
}

Schema = dict[str, Any]  # key -> Field or nested Schema

SCHEMA: Schema = {
    "description": Field("", "one-line description of the scenario", string),
    "robot": {
        **_param_fields("plant"),
        "caster": Field(
            "ball", "caster variant: ball (low-friction sphere) or swivel", choice(CASTERS)
        ),
        "wheel": Field(
            "ideal",
            "wheel contact: ideal (one point) or wide (4 cm cylinder, unmodelled dynamics)",
            choice(WHEELS),
        ),
        "casters": Field(
            2,
            "casters on the centre line: 2 (front and rear) or 1 (front only: on uneven "
            "ground the drive wheels keep their contact)",
            caster_count,
        ),
        "suspension": Field(
            "sprung",
            "how the casters carry the chassis: sprung (each on a preloaded spring, so the "
            "wheels' loads follow the statics) or rigid (fixed to the chassis)",
            choice(SUSPENSIONS),
        ),
    },
    "controller": {
        "type": Field(
            "asmc", "controller name: asmc, smc, smc_boundary, computed_torque or a plugin", string
        ),
        "model": Field(
            "physical_wheels",
            "controller's dynamic model: printed, physical, physical_wheels",
            choice(DYNAMIC_MODELS),
        ),
        "nominal": _param_fields("controller's nominal model"),
        "kinematic": {
            "k1": Field(_K.k1, "gain k1 of eq. 9 (1/s)", _POS),
            "k2": Field(_K.k2, "gain k2 of eq. 9 (1/m)", _POS),
            "d_hat_law": Field(
                _K.d_hat_law,
                "d_hat law of eq. 10: corrected (default), printed, fixed",
                choice(D_HAT_LAWS),
            ),
            "d_hat0": Field(_K.d_hat0, "initial estimate of d (m)", number()),
        },
        "torque": {
            "lam": Field(
                list(_T.lam),
                "Lambda of eq. 12, per channel u, w (1/s)",
                vector(2, 0.0, lo_open=True),
            ),
            "K": Field(list(_T.K), "K of eq. 21, per channel", vector(2, 0.0)),
            "K_d": Field(list(_T.K_d), "K_d of eq. 23, per channel", vector(2, 0.0, lo_open=True)),
            "k_s": Field(
                list(_T.k_s), "switching gain of eq. 18 (smc, smc_boundary)", vector(2, 0.0)
            ),
            "boundary_layer": Field(
                list(_T.boundary_layer),
                "boundary layer width (smc_boundary)",
                vector(2, 0.0, lo_open=True),
            ),
            "realisation": Field(
                _T.realisation,
                "discrete realisation of the e_v'' term: implicit, drop, naive, filtered",
                choice(REALISATIONS),
            ),
            "filter_bandwidth": Field(
                _T.filter_bandwidth, "bandwidth of the filtered realisation (rad/s)", _POS
            ),
            "kp": Field(list(_T.kp), "proportional gain of computed_torque (1/s)", vector(2, 0.0)),
            "ki": Field(list(_T.ki), "integral gain of computed_torque (1/s^2)", vector(2, 0.0)),
            "tau_max": Field(_T.tau_max, "torque saturation (N m); 0 = none", _NONNEG),
            "tau_d_hat0": Field(
                list(_T.tau_d_hat0), "initial disturbance estimate (N m)", vector(2)
            ),
        },
        "options": Field({}, "free-form options passed to plugin controllers", any_table),
    },
    "reference": {
        "kind": Field(
            "sinusoid",
            "reference path: " + ", ".join(ref_mod.REFERENCE_KINDS),
            choice(ref_mod.REFERENCE_KINDS),
        ),
        "phi0": Field(
            "auto", "initial reference heading: auto, periodic, tangent or a number (rad)", heading
        ),
        "soft_start": Field(
            0.0,
            "soft start (s): the reference robot starts from rest and reaches its speed over "
            "this time, on the same path (eq. 4 kept exact); 0 = none, up to 600",
            number(0.0, hi=600.0),
        ),
        # Kind-specific keys are checked against the path's own signature (see _check_reference).
    },
    "disturbance": {
        "scale": Field(1.0, "factor multiplying every disturbance term", _NONNEG),
        "terms": Field(
            [],
            "list of disturbance terms {kind = ..., ...}: sinusoid, constant, step, impulse, noise",
            lambda k, v: v,
        ),
    },
    "sim": {
        "plant": Field("mujoco", "plant: mujoco or analytic", choice(PLANTS)),
        "analytic_model": Field(
            "physical_wheels", "dynamic model of the analytic plant", choice(DYNAMIC_MODELS)
        ),
        "duration": Field(_S.duration, "simulated time (s)", _POS),
        "dt": Field(_S.dt, "physics step (s), 1 us to 0.1 s", number(1e-6, hi=0.1)),
        "control_dt": Field(_S.control_dt, "control period (s), a whole multiple of sim.dt", _POS),
        "pose0": Field(
            list(_S.pose0), "initial pose of Pc (x, y, phi) (m, m, rad)", vector(3, broadcast=False)
        ),
        "v0": Field(
            list(_S.v0), "initial velocity (u, w) of P0 (m/s, rad/s)", vector(2, broadcast=False)
        ),
        "max_position_error": Field(
            _S.max_position_error, "divergence bound on the position error (m)", _POS
        ),
        "max_torque": Field(_S.max_torque, "divergence bound on |tau| (N m)", _POS),
        "seed": Field(
            _S.seed, "seed of everything random in the run, 0 to 2^63 - 1", integer(0, hi=2**63 - 1)
        ),
        "sensor": {
            "pose_noise": Field(
                list(_SENS.pose_noise), "std of measured (x, y, phi)", vector(3, 0.0)
            ),
            "velocity_noise": Field(
                list(_SENS.velocity_noise), "std of measured (u, w)", vector(2, 0.0)
            ),
            "delay": Field(
                _SENS.delay, "measurement delay (s), whole multiple of sim.control_dt", _NONNEG
            ),
            "encoder_cpr": Field(
                _SENS.encoder_cpr,
                "wheel encoder counts per revolution; 0 = velocity measured directly; "
                "odometry uses controller.nominal.r and .b",
                integer(0, hi=2**24),
            ),
        },
    },
    "ground": GROUND,
    "contact": CONTACT_KEYS,
    "payload": PAYLOAD,
    "motor": MOTOR,
    "output": {
        "log": Field(True, "write run.mcap", boolean),
        "plots": Field(True, "write the paper's figures as PNG", boolean),
        "display_rate_hz": Field(50.0, "rate of /tf in the log (Hz), 0.01 to 10000", _RATE),
        "scene_rate_hz": Field(
            5.0,
            "rate of /scene (Hz); each message repeats the robot and both paths, so seeking "
            "works, hence a lower rate than /tf; 0.01 to 10000",
            _RATE,
        ),
        "live_host": Field("127.0.0.1", "host of the live Foxglove WebSocket server", string),
        "live_port": Field(
            8765,
            "port of the live Foxglove WebSocket server, 0 (any free port) to 65535",
            integer(0, hi=65535),
        ),
        "live_rate_hz": Field(
            50.0,
            "rate of the per-step channels and time broadcasts of the live view (Hz of "
            "simulated time; the log keeps every step), 0.01 to 10000",
            _RATE,
        ),
        "video": Field(
            False, "render the robot's world into the log (/camera) and video.mp4", boolean
        ),
        "video_rate_hz": Field(
            10.0, "frames per second of simulated time, 0.1 to 60", number(0.1, hi=60.0)
        ),
        "video_width": Field(640, "frame width (px), even, 16 to 1280", _even(16, 1280)),
        "video_height": Field(360, "frame height (px), even, 16 to 720", _even(16, 720)),
    },
}


def flat_keys(schema: Schema, prefix: str = "") -> dict[str, Field]:
    out: dict[str, Field] = {}
    for key, spec in schema.items():
        full = f"{prefix}{key}"
        if isinstance(spec, Field):
            out[full] = spec
        else:
            out.update(flat_keys(spec, full + "."))
    return out


def defaults(schema: Schema) -> dict[str, Any]:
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


def unknown_key(key: str, valid: Iterable[str]) -> ScenarioError:
    valid = list(valid)
    leaf = key.rsplit(".", 1)[-1]
    prefix = key.rsplit(".", 1)[0] + "." if "." in key else ""
    hint = difflib.get_close_matches(leaf, [v.rsplit(".", 1)[-1] for v in valid], n=1, cutoff=0.6)
    full = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    suggestion = full[0] if full else (prefix + hint[0] if hint else None)
    extra = f"; did you mean {suggestion!r}?" if suggestion else ""
    return ScenarioError(f"{key}: unknown key{extra}")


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
