"""The 3D scene of the log: the robot's frames and shapes from the compiled ``MjModel``,
``/tf`` and ``/scene`` messages.

Frames (``/tf``, ``foxglove.FrameTransforms``):

- ``world -> base_link``: the chassis body frame, origin at the axle midpoint P0, placed
  from the logged pose of Pc;
- ``base_link -> <body>`` for every body below the chassis (wheels, caster forks and caster
  wheels), ``<body> -> <child body>`` below those; a body hinged on a joint named
  ``wheel_<side>`` turns with the logged ``wheel_angle.<side>``; the others keep their
  model pose (their joints are not logged);
- ``base_link -> Pc``: the centre of mass, the tracked point;
- ``world -> reference``: the reference pose of Pc, drawn :data:`MARKER_GAP_M` above the
  highest point of the chassis (read from the compiled geoms' boxes), so the chassis never
  hides it and it never floats far above the robot.

Shapes (``/scene``, ``foxglove.SceneUpdate``): every visible geom (groups 0-2, alpha > 0) of
those bodies, read from the compiled model (type, size, pose in its body, colour of the geom
or its material), so every caster and wheel variant takes the same path; the chassis deck
(the geoms of material ``chassis``) drawn semi-transparent, everything else on it (ball
casters) opaque; the reference marker; the reference path (thick, scale-invariant, in
:data:`REFERENCE_RGBA`) and the travelled path of Pc (:data:`TRAVELLED_RGBA`) in ``world``;
the floor: a grid of :data:`FLOOR_RGBA` lines in ``world`` that covers both paths with a
margin (:class:`Floor`), grown when the robot leaves it, so a top view at any time shows the
whole path on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from foxglove.messages import FrameTransforms, SceneUpdate
from numpy.typing import ArrayLike, NDArray

from wmr_mujoco.recording.ground import PAYLOAD_FRAME, Piece, payload_shapes, world_shapes
from wmr_mujoco.signals import COLUMNS, SPECS

__all__ = [
    "REFERENCE_RGBA",
    "TRAVELLED_RGBA",
    "Frame",
    "RobotGeometry",
    "Scene",
    "Shape",
    "compile_model",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # (w, x, y, z), MuJoCo's order
Rgba = tuple[float, float, float, float]

REFERENCE_RGBA: Rgba = (1.0, 0.498, 0.055, 1.0)  # matplotlib C1: the same colour in the plots
TRAVELLED_RGBA: Rgba = (0.839, 0.153, 0.157, 1.0)  # matplotlib C3
CHASSIS_ALPHA = 0.45
"""Opacity of the chassis deck: the reference marker and the paths show through."""
CHASSIS_MATERIAL = "chassis"
"""The material of the deck geoms that :data:`CHASSIS_ALPHA` applies to."""
MARKER_GAP_M = 0.05
"""Height of the reference marker above the highest point of the chassis (m)."""
REFERENCE_LINE_PX = 5.0
"""Thickness of the drawn reference path in screen pixels (scale-invariant)."""
TRAVELLED_LINE_PX = 3.0
FLOOR_RGBA: Rgba = (0.62, 0.62, 0.62, 0.5)
"""The floor grid's colour: a neutral grey, unlike the paths' orange and red."""
FLOOR_MARGIN_M = 2.0
"""The floor extends this far beyond every point of both paths (m)."""
FLOOR_MAX_LINES = 60
"""Most grid lines along each side of the floor: a longer floor takes a coarser step
(1, 10, 100 m...), so the ``/scene`` message stays small."""
_IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)
_NS = 1_000_000_000


@dataclass(frozen=True)
class Frame:
    """A frame below ``base_link``: a body of the robot.

    Attributes:
        name: the body's name (the frame id).
        parent: parent frame id (``base_link`` for bodies on the chassis).
        pos: ``(3,)`` position in the parent frame (m).
        quat: ``(w, x, y, z)`` orientation in the parent frame at joint angle 0.
        wheel: the ``wheel_angle`` component that turns it (``"right"``), or None.
        axis: ``(3,)`` hinge axis in the body frame.
    """

    name: str
    parent: str
    pos: Vec3
    quat: Quat
    wheel: str | None = None
    axis: Vec3 = (0.0, 1.0, 0.0)


@dataclass(frozen=True)
class Shape:
    """A visible geom as a Foxglove primitive.

    Attributes:
        frame: frame id it is drawn in.
        kind: ``"cube"``, ``"sphere"`` or ``"cylinder"`` (a capsule is a cylinder and two
            spheres; an ellipsoid a scaled sphere).
        pos: ``(3,)`` centre in the frame (m).
        quat: ``(w, x, y, z)`` orientation in the frame.
        size: full extents (m), Foxglove's convention.
        rgba: colour.
    """

    frame: str
    kind: str
    pos: Vec3
    quat: Quat
    size: Vec3
    rgba: Rgba


def _vec(a: Any) -> Vec3:
    return (float(a[0]), float(a[1]), float(a[2]))


def _quat(a: Any) -> Quat:
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


def _qmul(a: Quat, b: Quat) -> Quat:
    """Quaternion product ``a b`` (w, x, y, z); plain floats, since /tf needs one per wheel
    and message (a MuJoCo call with its array conversions costs ten times more)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _qaxis(axis: Vec3, angle: float) -> Quat:
    """Rotation by ``angle`` (rad) about the unit vector ``axis``."""
    s = math.sin(0.5 * angle)
    return (math.cos(0.5 * angle), axis[0] * s, axis[1] * s, axis[2] * s)


def _qrotate(q: Quat, v: Vec3) -> Vec3:
    import mujoco

    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, float), np.asarray(q, float))
    return _vec(out)


def compile_model(model_xml: str) -> Any:
    """The compiled ``mujoco.MjModel`` of an MJCF string (for a plant that has none)."""
    import mujoco

    return mujoco.MjModel.from_xml_string(model_xml)


def _geom_top(model: Any, g: int) -> float:
    """Height of geom ``g``'s highest point above its body's origin (m): the top of its
    bounding box (``geom_aabb``, in the geom's frame) turned by the geom's pose."""
    import mujoco

    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(model.geom_quat[g], float))
    rz = mat.reshape(3, 3)[2]  # the body-frame z of each geom axis
    centre, half = model.geom_aabb[g][:3], model.geom_aabb[g][3:]
    return float(model.geom_pos[g][2] + rz @ centre + np.abs(rz) @ half)


@dataclass(frozen=True)
class RobotGeometry:
    """What the scene needs of the robot, read from its compiled model.

    Attributes:
        frames: the bodies below the chassis, parents before children.
        shapes: visible geoms, each in its body's frame.
        pc_local: ``(3,)`` position of Pc in ``base_link`` (m).
        base_height: height of the ``base_link`` origin above the ground (m).
        top_height: height of the highest point of the chassis shapes above ``base_link``
            (m): the reference marker is drawn above it.
        ground: the ground's drawable pieces in ``world`` (:mod:`.ground`): friction
            regions, relief, terrain, obstacles.
        payload: the payload's pieces in the frame ``payload``, placed by ``payload_pose``.
    """

    frames: tuple[Frame, ...]
    shapes: tuple[Shape, ...]
    pc_local: Vec3
    base_height: float
    top_height: float
    ground: tuple[Piece, ...] = ()
    payload: tuple[Piece, ...] = ()

    @property
    def d(self) -> float:
        """Distance from P0 forward to Pc (m)."""
        return self.pc_local[0]

    @classmethod
    def from_model(cls, model: Any, *, d: float | None = None) -> RobotGeometry:
        """Read the robot from a compiled ``mujoco.MjModel``.

        Expects a body ``chassis`` (origin at P0) and a site ``Pc`` on it (unless ``d`` is
        given: Pc is then ``(d, 0, z of the site or 0)``). Driven wheels are the bodies with a
        hinge named ``wheel_<component>`` for a component of the ``wheel_angle`` signal.

        Raises:
            ValueError: no ``chassis`` body, or no ``Pc`` site and no ``d``.
        """
        import mujoco

        chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
        if chassis < 0:
            raise ValueError("robot model: no body named 'chassis'")
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "Pc")
        if site >= 0 and model.site_bodyid[site] == chassis:
            pc: Vec3 | None = _vec(model.site_pos[site])
        else:
            pc = None
        if d is not None:
            pc = (float(d), 0.0, 0.0 if pc is None else pc[2])
        if pc is None:
            raise ValueError("robot model: no site 'Pc' on the chassis; pass d= explicitly")

        wheel_joints = {f"wheel_{c}": c for c in SPECS["wheel_angle"].components}
        names = {b: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
                 for b in range(model.nbody)}  # fmt: skip
        frame_of = {chassis: "base_link"}
        frames: list[Frame] = []
        for b in range(chassis + 1, model.nbody):  # MuJoCo numbers parents before children
            parent = int(model.body_parentid[b])
            if parent not in frame_of:
                continue
            frame_of[b] = names[b]
            wheel, axis = None, (0.0, 1.0, 0.0)
            for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
                jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
                if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and jname in wheel_joints:
                    wheel, axis = wheel_joints[jname], _vec(model.jnt_axis[j])
            frames.append(
                Frame(
                    names[b],
                    frame_of[parent],
                    _vec(model.body_pos[b]),
                    _quat(model.body_quat[b]),
                    wheel,
                    axis,
                )
            )

        shapes: list[Shape] = []
        top = 0.0
        default_rgba = (0.5, 0.5, 0.5, 1.0)
        deck = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, CHASSIS_MATERIAL)
        for g in range(model.ngeom):
            body = int(model.geom_bodyid[g])
            if body not in frame_of or model.geom_group[g] > 2:
                continue
            rgba = _quat(model.geom_rgba[g])
            mat = int(model.geom_matid[g])
            # MuJoCo: a geom rgba other than the default takes precedence over the material.
            if mat >= 0 and rgba == default_rgba:
                rgba = _quat(model.mat_rgba[mat])
            if rgba[3] <= 0.0:
                continue
            if body == chassis and deck >= 0 and mat == deck:
                rgba = (rgba[0], rgba[1], rgba[2], rgba[3] * CHASSIS_ALPHA)
            frame = frame_of[body]
            pos, quat, size = _vec(model.geom_pos[g]), _quat(model.geom_quat[g]), model.geom_size[g]
            kind = int(model.geom_type[g])
            T = mujoco.mjtGeom
            if kind == T.mjGEOM_BOX:
                shapes.append(Shape(frame, "cube", pos, quat, _vec(2 * size), rgba))
            elif kind == T.mjGEOM_SPHERE:
                dia = 2 * float(size[0])
                shapes.append(Shape(frame, "sphere", pos, quat, (dia, dia, dia), rgba))
            elif kind == T.mjGEOM_ELLIPSOID:
                shapes.append(Shape(frame, "sphere", pos, quat, _vec(2 * size), rgba))
            elif kind in (T.mjGEOM_CYLINDER, T.mjGEOM_CAPSULE):
                dia, half = 2 * float(size[0]), float(size[1])
                shapes.append(Shape(frame, "cylinder", pos, quat, (dia, dia, 2 * half), rgba))
                if kind == T.mjGEOM_CAPSULE:
                    for sign in (1.0, -1.0):
                        end = _qrotate(quat, (0.0, 0.0, sign * half))
                        centre = (pos[0] + end[0], pos[1] + end[1], pos[2] + end[2])
                        shapes.append(Shape(frame, "sphere", centre, quat, (dia, dia, dia), rgba))
            else:
                continue  # planes, meshes, height fields: not part of this robot's drawing
            if body == chassis:
                top = max(top, _geom_top(model, g))
        base_height = float(model.body_pos[chassis][2])
        return cls(tuple(frames), tuple(shapes), pc, base_height, top, world_shapes(model),
                   payload_shapes(model))  # fmt: skip


class _Path:
    """A polyline that stays bounded: past ``max_points`` it keeps every other point.

    Its points live in a protobuf repeated field (``points``, ``foxglove.Point3``), grown
    one point at a time, so a ``/scene`` message does not rebuild a thousand points.
    """

    def __init__(self, max_points: int, points: Any, z: float) -> None:
        self.max_points = max(2, max_points)
        self.points = points
        self.z = z
        self._stride = 1
        self._count = 0

    def append(self, x: float, y: float) -> None:
        if self._count % self._stride == 0:
            p = self.points.add()
            p.x, p.y, p.z = x, y, self.z
            if len(self.points) > self.max_points:
                del self.points[1::2]
                self._stride *= 2
        self._count += 1


_POSE = COLUMNS["pose"]
_Q_R = COLUMNS["q_r"]
_PAYLOAD = COLUMNS["payload_pose"]
_ATTITUDE = COLUMNS["attitude"]
_WHEEL_ANGLE = {c: COLUMNS["wheel_angle"].start + i
                for i, c in enumerate(SPECS["wheel_angle"].components)}  # fmt: skip


def _message_class(foxglove_class: Any) -> Any:
    """The protobuf class of a Foxglove schema (``foxglove.FrameTransforms``), from the
    descriptor set that foxglove-sdk ships with it."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    schema = foxglove_class.get_schema()
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(bytes(schema.data)).file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def _set(msg: Any, **values: float) -> None:
    for key, value in values.items():
        setattr(msg, key, value)


def _set_pose(pose: Any, pos: Sequence[float], q: Quat) -> None:
    _set(pose.position, x=pos[0], y=pos[1], z=pos[2])
    _set(pose.orientation, x=q[1], y=q[2], z=q[3], w=q[0])


def _set_color(color: Any, rgba: Sequence[float]) -> None:
    _set(color, r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _add_pieces(e: Any, pieces: tuple[Piece, ...]) -> None:
    """The ground's or payload's pieces as primitives of the scene entity ``e``."""
    for piece in pieces:
        if piece.kind == "triangles":
            prim = e.triangles.add()
            _set_pose(prim.pose, piece.pos, piece.quat)
            assert piece.points is not None and piece.indices is not None
            for x, y, z in piece.points.tolist():
                p = prim.points.add()
                p.x, p.y, p.z = x, y, z
            prim.indices.extend(piece.indices.tolist())
        else:
            prim = {"cube": e.cubes, "cylinder": e.cylinders}[piece.kind].add()
            _set_pose(prim.pose, piece.pos, piece.quat)
            _set(prim.size, x=piece.size[0], y=piece.size[1], z=piece.size[2])
            if piece.kind == "cylinder":
                prim.bottom_scale = prim.top_scale = 1.0
        _set_color(prim.color, piece.rgba)


def base_pose(row: NDArray[np.float64], geometry: RobotGeometry) -> tuple[Vec3, Quat] | None:
    """Where a row puts ``base_link`` (the chassis frame, origin P0) in ``world``:
    ``((x0, y0, z), (w, x, y, z))``, or None if the row's pose is not finite.

    P0 is found from the logged Pc, ``P0 = Pc - R(phi) pc_local``; the height, roll and
    pitch come from ``attitude`` where the row has them (uneven ground), else the model's
    height on level ground.
    """
    x, y, phi = (float(v) for v in row[_POSE])
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(phi)):
        return None
    c, s = math.cos(phi), math.sin(phi)
    px, py, _ = geometry.pc_local
    x0, y0 = x - (c * px - s * py), y - (s * px + c * py)
    z, roll, pitch = (float(v) for v in row[_ATTITUDE])
    if not (math.isfinite(z + roll + pitch) and z > 0.0):
        z, roll, pitch = geometry.base_height, 0.0, 0.0
    if roll == 0.0 and pitch == 0.0:
        q: Quat = (math.cos(0.5 * phi), 0.0, 0.0, math.sin(0.5 * phi))
    else:
        tilt = _qmul(_qaxis((0.0, 1.0, 0.0), pitch), _qaxis((1.0, 0.0, 0.0), roll))
        q = _qmul(_qaxis((0.0, 0.0, 1.0), phi), tilt)
    return (x0, y0, z), q


def payload_pose(row: NDArray[np.float64]) -> tuple[Vec3, Quat] | None:
    """The payload's centre and orientation (its logged yaw) in ``world``, or None if not
    finite."""
    px, py, pz, pyaw = (float(v) for v in row[_PAYLOAD])
    if not all(map(math.isfinite, (px, py, pz, pyaw))):
        return None
    return (px, py, pz), (math.cos(0.5 * pyaw), 0.0, 0.0, math.sin(0.5 * pyaw))


class Floor:
    """The floor grid: whole-step lines over a box that holds every point it was shown
    (:meth:`cover`) with at least :data:`FLOOR_MARGIN_M` to spare."""

    def __init__(self) -> None:
        self._extent: tuple[float, float, float, float] | None = None  # of the points (m)
        self.box: tuple[float, float, float, float] | None = None  # x0, y0, x1, y1 (m)

    def cover(self, x: float, y: float) -> bool:
        """Grow the box to hold ``(x, y)``; True if the box changed (NaN is ignored)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        e = self._extent
        e = (x, y, x, y) if e is None else (min(e[0], x), min(e[1], y), max(e[2], x), max(e[3], y))
        self._extent = e
        m = FLOOR_MARGIN_M
        box = (math.floor(e[0] - m), math.floor(e[1] - m), math.ceil(e[2] + m),
               math.ceil(e[3] + m))  # fmt: skip
        grew = box != self.box
        self.box = box
        return grew

    @property
    def step(self) -> float:
        """Spacing of the lines (m): 1 m, or the power of ten that keeps them few."""
        if self.box is None:
            return 1.0
        span = max(self.box[2] - self.box[0], self.box[3] - self.box[1])
        return 10.0 ** max(0, math.ceil(math.log10(span / FLOOR_MAX_LINES)))

    def draw(self, line: Any) -> None:
        """Write the grid into a ``LINE_LIST`` primitive's points (pairs of ends)."""
        del line.points[:]
        if self.box is None:
            return
        step = self.step
        x0, y0 = math.floor(self.box[0] / step) * step, math.floor(self.box[1] / step) * step
        x1, y1 = math.ceil(self.box[2] / step) * step, math.ceil(self.box[3] / step) * step
        for i in range(round((x1 - x0) / step) + 1):
            x = x0 + i * step
            for yy in (y0, y1):
                p = line.points.add()
                p.x, p.y, p.z = x, yy, 0.0
        for j in range(round((y1 - y0) / step) + 1):
            y = y0 + j * step
            for xx in (x0, x1):
                p = line.points.add()
                p.x, p.y, p.z = xx, y, 0.0


class Scene:
    """Builds the ``/tf`` and ``/scene`` messages of a run from its rows, encoded.

    The messages are protobuf (the schemas foxglove-sdk ships), built once as templates
    and only updated per message: a ``/tf`` message then costs about 20 us, a tenth of
    building it from foxglove-sdk's message objects, which matters at 50 Hz in the writer.

    Args:
        geometry: the robot.
        reference_path: ``(N, 2)`` points of the whole reference path of Pc (m), drawn from
            the start; None draws the path as the reference advances.
        max_path_points: bound on the points of each drawn path (older points are thinned).
    """

    def __init__(
        self,
        geometry: RobotGeometry,
        *,
        reference_path: ArrayLike | None = None,
        max_path_points: int = 1000,
    ) -> None:
        self.geometry = geometry
        self._reference_fixed = reference_path is not None
        self._last_point: tuple[float, float] | None = None
        self._floor = Floor()
        self._tf_msg = self._tf_template()
        self._scene_msg = self._scene_template()
        self._reference = _Path(max_path_points, self._reference_line.points, 0.004)
        self._travelled = _Path(max_path_points, self._travelled_line.points, 0.006)
        if reference_path is not None:
            pts = np.asarray(reference_path, dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] < 2:
                raise ValueError(f"reference_path must have shape (N, 2), got {pts.shape}")
            pts = pts[np.all(np.isfinite(pts[:, :2]), axis=1)]
            step = max(1, math.ceil(len(pts) / self._reference.max_points))
            for x, y in pts[::step, :2]:
                self._reference.append(float(x), float(y))
            for x, y in pts[:, :2].min(axis=0), pts[:, :2].max(axis=0):  # before any row
                self._floor.cover(float(x), float(y))
            self._floor.draw(self._floor_line)

    # -- /tf ---------------------------------------------------------------------------
    def _tf_template(self) -> Any:
        g = self.geometry
        msg = _message_class(FrameTransforms)()
        links = [("world", "base_link"), ("base_link", "Pc"), ("world", "reference"),
                 *((f.parent, f.name) for f in g.frames)]  # fmt: skip
        for parent, child in links:
            t = msg.transforms.add()
            t.parent_frame_id, t.child_frame_id = parent, child
            t.timestamp.SetInParent()
            _set(t.rotation, w=1.0)
            t.translation.SetInParent()
        _set(msg.transforms[1].translation, x=g.pc_local[0], y=g.pc_local[1], z=g.pc_local[2])
        for f, t in zip(g.frames, msg.transforms[3:], strict=True):
            _set(t.translation, x=f.pos[0], y=f.pos[1], z=f.pos[2])
            _set(t.rotation, x=f.quat[1], y=f.quat[2], z=f.quat[3], w=f.quat[0])
        self._tf_payload = None
        if g.payload:
            t = msg.transforms.add()
            t.parent_frame_id, t.child_frame_id = "world", PAYLOAD_FRAME
            t.timestamp.SetInParent()
            t.translation.SetInParent()
            _set(t.rotation, w=1.0)
            self._tf_payload = (t.translation, t.rotation)
        # References to the parts that change, taken once: a message costs a few setattrs.
        tfs = msg.transforms
        self._tf_stamps = [t.timestamp for t in tfs]
        self._tf_parts = (tfs[0].translation, tfs[0].rotation, tfs[2].translation,
                          tfs[2].rotation)  # fmt: skip
        self._tf_wheels = [(f, f.wheel, t.rotation)
                           for f, t in zip(g.frames, tfs[3 : 3 + len(g.frames)], strict=True)
                           if f.wheel is not None]  # fmt: skip
        return msg

    def tf(self, row: NDArray[np.float64], t_ns: int) -> bytes | None:
        """The encoded ``FrameTransforms`` of one row, or None if its pose is not finite (a
        frame with NaN breaks Foxglove's transform tree); also extends the travelled path."""
        pose = base_pose(row, self.geometry)
        x_r, y_r, phi_r = (float(v) for v in row[_Q_R])
        angles = {c: float(row[i]) for c, i in _WHEEL_ANGLE.items()}
        if pose is None or not all(map(math.isfinite, (x_r, y_r, phi_r, *angles.values()))):
            return None
        (x0, y0, z), q = pose
        g = self.geometry
        sec, nsec = divmod(t_ns, _NS)
        for stamp in self._tf_stamps:
            stamp.seconds, stamp.nanos = sec, nsec
        base_t, base_r, ref_t, ref_r = self._tf_parts
        base_t.x, base_t.y, base_t.z = x0, y0, z
        base_r.w, base_r.x, base_r.y, base_r.z = q
        ref_t.x, ref_t.y, ref_t.z = x_r, y_r, z + g.top_height + MARKER_GAP_M
        ref_r.z, ref_r.w = math.sin(0.5 * phi_r), math.cos(0.5 * phi_r)
        for f, wheel, rotation in self._tf_wheels:
            q = _qmul(f.quat, _qaxis(f.axis, angles[wheel]))
            rotation.x, rotation.y, rotation.z, rotation.w = q[1], q[2], q[3], q[0]
        if self._tf_payload is not None:
            payload = payload_pose(row)
            if payload is not None:
                p_t, p_r = self._tf_payload
                (p_t.x, p_t.y, p_t.z), (p_r.w, p_r.x, p_r.y, p_r.z) = payload
        x, y = float(row[_POSE][0]), float(row[_POSE][1])
        self._travelled.append(x, y)
        if not self._reference_fixed:
            self._reference.append(x_r, y_r)
        self._last_point = (x, y)
        if self._floor.cover(x, y) | self._floor.cover(x_r, y_r):
            self._floor.draw(self._floor_line)
        return bytes(self._tf_msg.SerializeToString())

    # -- /scene ------------------------------------------------------------------------
    def _scene_template(self) -> Any:
        msg = _message_class(SceneUpdate)()
        by_frame: dict[str, list[Shape]] = {}
        for shape in self.geometry.shapes:
            by_frame.setdefault(shape.frame, []).append(shape)

        def entity(frame: str, eid: str, *, locked: bool) -> Any:
            e = msg.entities.add()
            e.frame_id, e.id, e.frame_locked = frame, eid, locked  # locked: follows /tf
            e.timestamp.SetInParent()
            e.lifetime.SetInParent()  # 0: forever
            return e

        for frame, shapes in by_frame.items():
            e = entity(frame, f"robot/{frame}", locked=True)
            for sh in shapes:
                prim = {"cube": e.cubes, "sphere": e.spheres, "cylinder": e.cylinders}[
                    sh.kind
                ].add()
                _set_pose(prim.pose, sh.pos, sh.quat)
                _set(prim.size, x=sh.size[0], y=sh.size[1], z=sh.size[2])
                _set_color(prim.color, sh.rgba)
                if sh.kind == "cylinder":
                    prim.bottom_scale = prim.top_scale = 1.0
        for eid, frame, pieces, locked in (
            ("world/ground", "world", self.geometry.ground, False),
            ("payload", PAYLOAD_FRAME, self.geometry.payload, True),
        ):
            if pieces:
                _add_pieces(entity(frame, eid, locked=locked), pieces)
        e = entity("reference", "reference/marker", locked=True)
        arrow = e.arrows.add()
        _set_pose(arrow.pose, (0.0, 0.0, 0.0), _IDENTITY)
        _set(arrow, shaft_length=0.35, shaft_diameter=0.04, head_length=0.12, head_diameter=0.1)
        _set_color(arrow.color, REFERENCE_RGBA)
        ball = e.spheres.add()
        _set_pose(ball.pose, (0.0, 0.0, 0.0), _IDENTITY)
        _set(ball.size, x=0.1, y=0.1, z=0.1)
        _set_color(ball.color, REFERENCE_RGBA)
        floor = entity("world", "world/floor", locked=False).lines.add()
        floor.type = 2  # LINE_LIST: each pair of points is one grid line
        _set_pose(floor.pose, (0.0, 0.0, 0.0), _IDENTITY)
        floor.thickness, floor.scale_invariant = 1.0, True
        _set_color(floor.color, FLOOR_RGBA)
        self._floor_line = floor
        for eid, rgba, px in (("reference/path", REFERENCE_RGBA, REFERENCE_LINE_PX),
                              ("travelled/path", TRAVELLED_RGBA, TRAVELLED_LINE_PX)):  # fmt: skip
            line = entity("world", eid, locked=False).lines.add()
            _set_pose(line.pose, (0.0, 0.0, 0.0), _IDENTITY)
            line.thickness, line.scale_invariant = px, True  # pixels, at every zoom
            _set_color(line.color, rgba)
        self._reference_line = msg.entities[-2].lines[0]
        self._travelled_line = msg.entities[-1].lines[0]
        self._scene_stamps = [e.timestamp for e in msg.entities]
        return msg

    def scene(self, t_ns: int) -> bytes:
        """The encoded ``SceneUpdate`` at ``t_ns``: every entity, so seeking shows them all."""
        sec, nsec = divmod(t_ns, _NS)
        for stamp in self._scene_stamps:
            stamp.seconds, stamp.nanos = sec, nsec
        # The travelled path ends where the robot is, also between its kept points.
        points = self._travelled.points
        last = self._last_point
        extra = last is not None and (not points or (points[-1].x, points[-1].y) != last)
        if extra and last is not None:
            p = points.add()
            p.x, p.y, p.z = last[0], last[1], self._travelled.z
        data = bytes(self._scene_msg.SerializeToString())
        if extra:
            del points[-1]
        return data
