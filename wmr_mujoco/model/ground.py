"""The ground the robot drives on: friction regions, a slope, relief, rough terrain, obstacles.

Everything here is built into the MJCF (:func:`add_ground`), so an exported model carries it
and MuJoCo alone resolves every contact; the default :class:`Ground` is the flat,
uniform floor of the paper (the plane ``floor``, friction 1). Coordinates are the world
frame of the robot's start (x forward along the paper's path, z up), in metres.

- **Friction regions** (:class:`FrictionRegion`, e.g. an ice patch across the path): the
  floor is then no longer one plane but a set of coplanar boxes (``floor_<i>``, top face at
  z = 0), tiled from the regions' edges so that each tile has one friction coefficient (the
  last region covering it wins; elsewhere :attr:`Ground.friction`). A wheel touches the
  tile under its centre, so its friction changes exactly where the region begins.
- **Slope** (:attr:`Ground.slope`, :attr:`Ground.slope_heading`): a constant incline is a
  tilted gravity (``option/gravity``): the model's frame is the plane of the slope, so the
  robot's pose, the reference path and the controller live in that plane, as on a real
  incline. Gravity keeps its magnitude.
- **Relief** on the floor: :class:`Step` (a raised slab, sharp edges), :class:`Bump` (a
  cylinder across the path, buried to the given height), :class:`Ramp` (up, plateau, down:
  one convex mesh). They have the ground's friction.
- **Rough terrain** (:class:`Terrain`): a seeded height field (``hfield``) over a
  rectangle, heights from 0 to the stated amplitude, a random field whose wavelengths lie
  within 25 % of the stated one, faded to zero over one wavelength at its border so that
  it meets the floor without a cliff.
- **Obstacles** (:class:`Obstacle`): boxes and cylinders standing on the floor. The
  chassis collides with them (and with the relief) through a collision box of its drawn
  size, added whenever the ground holds anything raised.

Every ground geom has ``priority = 1``: its friction and condim decide the contact with a
wheel (MuJoCo would otherwise take the larger friction of the pair, the wheel's, and an
ice patch would grip); the frictionless ball casters have priority 2 and stay frictionless.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.keys import (
    SEED,
    ScenarioError,
    choice,
    items,
    number,
    param,
    section,
    show,
    sized,
    span,
    vector,
)

Array = NDArray[np.float64]
Span = tuple[float, float]

GRAVITY = 9.81
"""Magnitude of gravity (m/s^2), MuJoCo's default."""

HALF_WIDTH = 20.0
"""Default half-width (m) across the path of regions, steps, bumps and ramps."""

OUTER = 500.0
"""Half-extent (m) of the tiled floor when it is tiled; features must lie within 400 m."""

TILE_DEPTH = 0.1
"""Thickness (m) of a floor tile (its top face is the ground, z = 0)."""

GROUND_PRIORITY = 1
"""MuJoCo contact priority of every ground geom (module docstring)."""

TERRAIN_BAND = 0.25
"""Relative half-width of the terrain's band of wavelengths around the stated one."""

TERRAIN_WAVES = 64
"""Number of plane waves summed into the rough terrain."""

TERRAIN_POINTS_PER_WAVELENGTH = 8
"""Grid points of the height field per wavelength (a wheel sees a smooth surface)."""

MAX_TERRAIN_CELLS = 500_000
"""Most grid points of the height field: its heights are written into the model's XML
(about 10 MB at this size, compiled in about a second)."""

EXTENT = 400.0
"""Every ground feature lies within ``[-EXTENT, EXTENT]`` (m) in x and y."""

RGBA = {
    "relief": (0.6, 0.5, 0.35, 1.0),
    "terrain": (0.5, 0.45, 0.35, 1.0),
    "obstacle": (0.8, 0.3, 0.2, 1.0),
}


_SPAN = span(-EXTENT, EXTENT)
_HEIGHT = number(0.0, lo_open=True, hi=1.0)
_FRICTION = number(1e-3, hi=10.0)
_ANGLE = number(-10.0, hi=10.0)


# The extents of a region, step or ramp along the path and across it (default: wide).
_ALONG: dict[str, Any] = {"check": _SPAN, "doc": "extent along x", "unit": "m"}
_ACROSS: dict[str, Any] = {
    "default": (-HALF_WIDTH, HALF_WIDTH),
    "check": _SPAN,
    "doc": "extent across the path",
    "unit": "m",
}


@dataclass(frozen=True)
class FrictionRegion:
    """A rectangle of the floor with its own sliding friction (e.g. ice: 0.05)."""

    x: Span = param(**_ALONG)
    y: Span = param(**_ACROSS)
    friction: float = param(0.05, _FRICTION, "sliding friction, 0.001 to 10", required=True)


@dataclass(frozen=True)
class Step:
    """A raised slab from ``x[0]`` to ``x[1]``: a step up, then down."""

    x: Span = param(**_ALONG)
    height: float = param(check=_HEIGHT, doc="height ({unit}), up to 1", unit="m")
    y: Span = param(**_ACROSS)


@dataclass(frozen=True)
class Bump:
    """A cylinder lying across the path (axis along y) at ``x``, sticking out ``height``
    above the floor; a ``radius`` of at least ``height`` (0: equal to it, a half-cylinder)
    makes it flatter."""

    x: float = param(check=number(-EXTENT, hi=EXTENT), doc="position along x", unit="m")
    height: float = param(check=_HEIGHT, doc="height above the floor ({unit}), up to 1", unit="m")
    radius: float = param(
        0.0, number(0.0, hi=10.0), "cylinder radius ({unit}), 0 (= height) or >= height", "m"
    )
    y: Span = param(**_ACROSS)

    @property
    def cylinder_radius(self) -> float:
        return self.radius if self.radius > 0.0 else self.height


@dataclass(frozen=True)
class Ramp:
    """Up an incline of horizontal run ``length`` to ``height``, flat, then down, between
    ``x[0]`` and ``x[1]``; ``x[1] - x[0] >= 2 length``."""

    x: Span = param(**_ALONG)
    height: float = param(check=_HEIGHT, doc="height of the plateau ({unit}), up to 1", unit="m")
    length: float = param(
        check=number(1e-3, hi=100.0), doc="horizontal run of each incline", unit="m"
    )
    y: Span = param(**_ACROSS)

    @property
    def angle(self) -> float:
        """Inclination of the ramp's faces (rad)."""
        return math.atan2(self.height, self.length)


ObstacleShape = Literal["box", "cylinder"]
OBSTACLE_SHAPES: tuple[ObstacleShape, ...] = ("box", "cylinder")


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle standing on the floor; its sizes are full sizes."""

    shape: ObstacleShape = param(check=choice(OBSTACLE_SHAPES), doc="box or cylinder")
    pos: Span = param(check=vector(2, broadcast=False), doc="centre (x, y)", unit="m")
    size: tuple[float, ...] = param(
        check=sized((2, 3), 0.0, 50.0), doc="box [l, w, h], cylinder [diameter, h]", unit="m"
    )
    yaw: float = param(0.0, _ANGLE, "rotation about the vertical", "rad")
    friction: float = param(
        0.0, number(0.0, hi=10.0), "its sliding friction, 0 (the ground's) to 10"
    )


def area(key: str, v: Any) -> list[float]:
    """``[x0, x1, y0, y1]`` within ``+-EXTENT`` with ``x0 < x1`` and ``y0 < y1`` (m)."""
    if not isinstance(v, (list, tuple)) or len(v) != 4:
        raise ScenarioError(f"{key}: expected [x0, x1, y0, y1] (m), got {show(v)}")
    item = number(-EXTENT, hi=EXTENT)
    x0, x1, y0, y1 = (item(f"{key}[{i}]", x) for i, x in enumerate(v))
    if not (x0 < x1 and y0 < y1):
        raise ScenarioError(f"{key}: expected x0 < x1 and y0 < y1, got {show(v)}")
    return [x0, x1, y0, y1]


@dataclass(frozen=True)
class Terrain:
    """Seeded rough terrain: a height field over ``area``, none while its amplitude is 0;
    its seed is its own (a batch varying ``sim.seed`` keeps the same terrain)."""

    amplitude: float = param(
        0.0, number(0.0, hi=0.5), "peak-to-peak height ({unit}), 0 (none) to 0.5", "m"
    )
    wavelength: float = param(
        1.0, number(0.05, hi=100.0), "dominant wavelength ({unit}), 0.05 to 100", "m"
    )
    area: tuple[float, float, float, float] = param(
        (1.0, 15.0, -3.0, 4.0), area, "[x0, x1, y0, y1] it covers", "m"
    )
    seed: int = param(0, SEED, "seed of its random field, 0 to 2^63 - 1")

    @property
    def spacing(self) -> float:
        """Grid step of the height field (m)."""
        return self.wavelength / TERRAIN_POINTS_PER_WAVELENGTH

    @property
    def shape(self) -> tuple[int, int]:
        """``(nrow, ncol)``: grid points along y and along x."""
        x0, x1, y0, y1 = self.area
        return (
            max(2, math.ceil((y1 - y0) / self.spacing) + 1),
            max(2, math.ceil((x1 - x0) / self.spacing) + 1),
        )


@dataclass(frozen=True)
class Ground:
    """The ground of a scenario (module docstring); the default is the paper's flat floor.
    The relief has the ground's friction; later friction regions lie over earlier ones."""

    friction: float = param(
        1.0, _FRICTION, "sliding friction of the floor and the relief, 0.001 to 10"
    )
    slope: float = param(
        0.0, number(0.0, hi=0.6), "inclination of the whole ground ({unit}), 0 to 0.6", "rad"
    )
    slope_heading: float = param(
        0.0, _ANGLE, "direction in which the ground rises ({unit}, world frame)", "rad"
    )
    regions: tuple[FrictionRegion, ...] = items(
        FrictionRegion,
        "friction regions {x = [x0, x1], y = [y0, y1], friction = ...}, later over earlier",
        "friction regions",
    )
    steps: tuple[Step, ...] = items(
        Step,
        "raised slabs across the path {x = [x0, x1], height = ..., y = [y0, y1]} (m)",
        "steps",
    )
    bumps: tuple[Bump, ...] = items(
        Bump,
        "cylinders across the path {x = ..., height = ..., radius = 0 (= height), y} (m)",
        "bumps",
    )
    ramps: tuple[Ramp, ...] = items(
        Ramp,
        "ramps {x = [x0, x1], height = ..., length = run of each incline, y} (m)",
        "ramps",
    )
    obstacles: tuple[Obstacle, ...] = items(
        Obstacle,
        "static obstacles {shape = box|cylinder, pos = [x, y], size = [l, w, h] | [diameter, "
        "h], yaw = 0, friction = 0 (the ground's)} (m, rad)",
        "obstacles",
    )
    terrain: Terrain = section(Terrain, "rough terrain")

    @property
    def raised(self) -> bool:
        """Whether anything stands above the floor (the chassis then needs a collision box)."""
        return bool(
            self.steps or self.bumps or self.ramps or self.obstacles or self.terrain.amplitude > 0.0
        )

    def gravity(self) -> tuple[float, float, float]:
        """Gravity (m/s^2) in the frame of the slope: its in-plane part points downhill."""
        s, c = math.sin(self.slope), math.cos(self.slope)
        return (
            -GRAVITY * s * math.cos(self.slope_heading),
            -GRAVITY * s * math.sin(self.slope_heading),
            -GRAVITY * c,
        )


FLAT = Ground()
"""The paper's ground: a flat floor of friction 1."""


# --------------------------------------------------------------------------- the floor
def floor_tiles(ground: Ground) -> list[tuple[float, float, float, float, float]]:
    """The tiles of a floor with friction regions: ``(x0, x1, y0, y1, friction)`` boxes that
    cover ``[-OUTER, OUTER]^2`` without overlap, each of one friction (later regions over
    earlier ones); neighbours along x of equal friction merged."""
    xs = sorted({-OUTER, OUTER, *(v for r in ground.regions for v in r.x)})
    ys = sorted({-OUTER, OUTER, *(v for r in ground.regions for v in r.y)})
    tiles: list[tuple[float, float, float, float, float]] = []
    for ya, yb in itertools.pairwise(ys):
        row: list[list[float]] = []
        for xa, xb in itertools.pairwise(xs):
            xm, ym = 0.5 * (xa + xb), 0.5 * (ya + yb)
            mu = ground.friction
            for reg in ground.regions:
                if reg.x[0] <= xm <= reg.x[1] and reg.y[0] <= ym <= reg.y[1]:
                    mu = reg.friction
            if row and row[-1][4] == mu:
                row[-1][1] = xb
            else:
                row.append([xa, xb, ya, yb, mu])
        tiles.extend((a, b, c, d, e) for a, b, c, d, e in row)
    return tiles


def _region_rgba(friction: float, ground_friction: float) -> tuple[float, float, float, float]:
    """Floor colour: grey at the ground's friction, paler blue the more slippery a tile is."""
    if friction == ground_friction:
        return (0.78, 0.78, 0.78, 1.0)
    ice = min(1.0, max(0.0, 1.0 - friction / max(ground_friction, 1e-9)))
    return (0.78 - 0.3 * ice, 0.8 + 0.1 * ice, 0.82 + 0.16 * ice, 1.0)


# --------------------------------------------------------------------------- terrain
def terrain_heights(terrain: Terrain) -> Array:
    """The height field of ``terrain``: ``(nrow, ncol)`` heights (m) in ``[0, amplitude]``,
    row ``i`` at ``y0 + i spacing``, column ``j`` at ``x0 + j spacing`` (clipped to the area).

    A sum of :data:`TERRAIN_WAVES` plane waves of random direction and phase, wavenumbers
    uniform within :data:`TERRAIN_BAND` of ``2 pi / wavelength``, drawn from
    ``numpy.random.default_rng(seed)``; scaled to ``[0, amplitude]`` and faded to 0 over one
    wavelength at the border (a smooth step), so the terrain meets the floor level.
    """
    nrow, ncol = terrain.shape
    x0, x1, y0, y1 = terrain.area
    x = np.minimum(x0 + terrain.spacing * np.arange(ncol), x1)
    y = np.minimum(y0 + terrain.spacing * np.arange(nrow), y1)
    rng = np.random.default_rng(terrain.seed)
    k = (
        2.0
        * math.pi
        / terrain.wavelength
        * rng.uniform(1 - TERRAIN_BAND, 1 + TERRAIN_BAND, TERRAIN_WAVES)
    )
    theta = rng.uniform(0.0, 2.0 * math.pi, TERRAIN_WAVES)
    phase = rng.uniform(0.0, 2.0 * math.pi, TERRAIN_WAVES)
    kx, ky = k * np.cos(theta), k * np.sin(theta)
    h = np.zeros((nrow, ncol))
    for i in range(TERRAIN_WAVES):  # row by row of waves: memory stays one grid
        h += np.cos(np.add.outer(ky[i] * y, kx[i] * x) + phase[i])
    h -= h.min()
    h *= terrain.amplitude / h.max() if h.max() > 0 else 0.0

    def fade(v: Array, lo: float, hi: float) -> Array:
        s = np.clip(np.minimum(v - lo, hi - v) / terrain.wavelength, 0.0, 1.0)
        return s * s * (3.0 - 2.0 * s)

    return np.asarray(h * np.outer(fade(y, y0, y1), fade(x, x0, x1)), dtype=np.float64)


# --------------------------------------------------------------------------- the MJCF
def _ramp_vertices(ramp: Ramp) -> list[float]:
    """The 8 corners of a ramp's trapezoidal prism, ``x y z`` flattened (its convex hull)."""
    (xa, xb), (ya, yb), h, run = ramp.x, ramp.y, ramp.height, ramp.length
    profile = [(xa, 0.0), (xa + run, h), (xb - run, h), (xb, 0.0)]
    return [v for y in (ya, yb) for x, z in profile for v in (x, y, z)]


def add_ground(
    root: Any, ground: Ground, *, condim: int, friction: tuple[float, float, float], material: str
) -> None:
    """Add the floor (a plane, or tiles with friction regions), relief, terrain and
    obstacles of ``ground`` to the worldbody of the ``dm_control.mjcf`` model ``root``.

    ``friction`` is ``(sliding, torsional, rolling)`` of the floor; the sliding part of
    each region replaces the first; ``material`` is the floor's (plane) material.
    """
    if ground.slope != 0.0:
        root.option.gravity = ground.gravity()
    common = {"contype": 1, "conaffinity": 1, "condim": condim, "priority": GROUND_PRIORITY}
    world = root.worldbody
    if not ground.regions:
        world.add(
            "geom",
            name="floor",
            type="plane",
            size=(0, 0, 0.05),
            material=material,
            friction=friction,
            **common,
        )
    else:
        for i, (xa, xb, ya, yb, mu) in enumerate(floor_tiles(ground)):
            world.add(
                "geom",
                name=f"floor_{i}",
                type="box",
                pos=(0.5 * (xa + xb), 0.5 * (ya + yb), -0.5 * TILE_DEPTH),
                size=(0.5 * (xb - xa), 0.5 * (yb - ya), 0.5 * TILE_DEPTH),
                rgba=_region_rgba(mu, ground.friction),
                friction=(mu, *friction[1:]),
                **common,
            )
    relief = {"friction": friction, "rgba": RGBA["relief"], **common}
    for i, st in enumerate(ground.steps):
        world.add(
            "geom",
            name=f"step_{i}",
            type="box",
            pos=(0.5 * (st.x[0] + st.x[1]), 0.5 * (st.y[0] + st.y[1]), 0.5 * st.height),
            size=(0.5 * (st.x[1] - st.x[0]), 0.5 * (st.y[1] - st.y[0]), 0.5 * st.height),
            **relief,
        )
    for i, bump in enumerate(ground.bumps):
        rad = bump.cylinder_radius
        world.add(
            "geom",
            name=f"bump_{i}",
            type="cylinder",
            pos=(bump.x, 0.5 * (bump.y[0] + bump.y[1]), bump.height - rad),
            size=(rad, 0.5 * (bump.y[1] - bump.y[0])),
            zaxis=(0, 1, 0),
            **relief,
        )
    for i, ramp in enumerate(ground.ramps):
        root.asset.add("mesh", name=f"ramp_{i}", vertex=_ramp_vertices(ramp))
        world.add("geom", name=f"ramp_{i}", type="mesh", mesh=f"ramp_{i}", **relief)
    t = ground.terrain
    if t.amplitude > 0.0:
        heights = terrain_heights(t)
        nrow, ncol = heights.shape
        x0, x1, y0, y1 = t.area
        # MuJoCo normalises the elevation to [0, 1] and scales it by size[2]; its XML lists
        # the rows from +y down to -y.
        root.asset.add(
            "hfield",
            name="terrain",
            nrow=nrow,
            ncol=ncol,
            size=(0.5 * (x1 - x0), 0.5 * (y1 - y0), float(heights.max()), 0.05),
            elevation=heights[::-1].ravel() / heights.max(),
        )
        world.add(
            "geom",
            name="terrain",
            type="hfield",
            hfield="terrain",
            pos=(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0),
            friction=friction,
            rgba=RGBA["terrain"],
            **common,
        )
    for i, ob in enumerate(ground.obstacles):
        yaw = (math.cos(0.5 * ob.yaw), 0.0, 0.0, math.sin(0.5 * ob.yaw))
        size: tuple[float, ...]
        if ob.shape == "box":
            size = (0.5 * ob.size[0], 0.5 * ob.size[1], 0.5 * ob.size[2])
            height = ob.size[2]
        else:
            size = (0.5 * ob.size[0], 0.5 * ob.size[1])
            height = ob.size[1]
        world.add(
            "geom",
            name=f"obstacle_{i}",
            type=ob.shape,
            pos=(ob.pos[0], ob.pos[1], 0.5 * height),
            quat=yaw,
            size=size,
            friction=(ob.friction, *friction[1:]) if ob.friction > 0.0 else friction,
            rgba=RGBA["obstacle"],
            **common,
        )


def ground_height(ground: Ground, x: float, y: float) -> float:
    """Height (m) of the ground's top surface at ``(x, y)``, ignoring obstacles and the
    terrain's grid interpolation (the terrain is taken at the nearest grid point)."""
    h = 0.0
    for st in ground.steps:
        if st.x[0] <= x <= st.x[1] and st.y[0] <= y <= st.y[1]:
            h = max(h, st.height)
    for b in ground.bumps:
        rad = b.cylinder_radius
        if abs(x - b.x) < rad and b.y[0] <= y <= b.y[1]:
            h = max(h, b.height - rad + math.sqrt(rad * rad - (x - b.x) ** 2))
    for rp in ground.ramps:
        if rp.x[0] <= x <= rp.x[1] and rp.y[0] <= y <= rp.y[1]:
            rise = min(x - rp.x[0], rp.x[1] - x, rp.length) / rp.length
            h = max(h, rp.height * rise)
    t = ground.terrain
    x0, x1, y0, y1 = t.area
    if t.amplitude > 0.0 and x0 <= x <= x1 and y0 <= y <= y1:
        heights = terrain_heights(t)
        i = min(heights.shape[0] - 1, round((y - y0) / t.spacing))
        j = min(heights.shape[1] - 1, round((x - x0) / t.spacing))
        h = max(h, float(heights[i, j]))
    return h


__all__ = [
    "FLAT",
    "GRAVITY",
    "GROUND_PRIORITY",
    "HALF_WIDTH",
    "MAX_TERRAIN_CELLS",
    "OBSTACLE_SHAPES",
    "OUTER",
    "Bump",
    "FrictionRegion",
    "Ground",
    "Obstacle",
    "ObstacleShape",
    "Ramp",
    "Step",
    "Terrain",
    "add_ground",
    "floor_tiles",
    "ground_height",
    "terrain_heights",
]
