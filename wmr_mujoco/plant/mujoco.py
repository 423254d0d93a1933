"""The MuJoCo robot with named accessors: the only code that indexes ``MjModel``/``MjData``.

Like a dm_control ``Physics`` with named accessors: :class:`MujocoPlant` turns ``MjData``
into the measured state of the paper (pose ``q = (x, y, phi)`` of Pc, velocity
``v = (u, w)`` of P0, eq. 1) and writes the wheel torques ``tau`` (``ctrl``) and the
disturbance ``tau_d`` (``qfrc_applied`` on the wheel hinges, so that it enters like
``tau``: ``B (tau + tau_d)``, eq. 2). Everything is read straight from ``qpos``/``qvel``
(never from ``xpos``, which after ``mj_step`` describes the state before the step).

MuJoCo's free joint: ``qpos = (position of the body origin P0 in the world, unit
quaternion w x y z)``; ``qvel = (linear velocity of P0 in the world frame, angular
velocity in the body frame)`` (checked in ``tests/unit/test_robot.py``).

The step loop's calls (:mod:`.drive`) on :class:`~.arrays.MujocoArrays` (views of
``MjData``'s arrays, :attr:`MujocoPlant.arrays`) are registered here: :func:`mujoco_read`,
:func:`mujoco_actuate`, :func:`mujoco_release`, :func:`mujoco_advance` and
:func:`mujoco_problem`.

Besides the paper's state, a reading holds what the analytic model assumes away: the
slip of each wheel (``docs/physics.md#slip``) and the robot's true mass properties with a
payload that may be released or slide (:mod:`wmr_mujoco.model.payload`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import singledispatch
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from wmr_mujoco.laws.scalar import wrap_angle
from wmr_mujoco.model.mass import mass_properties
from wmr_mujoco.model.payload import RIDING_TOLERANCE, Payload
from wmr_mujoco.names import PlantName
from wmr_mujoco.plant.arrays import (
    V_EPS,
    Chassis,
    MujocoAddresses,
    MujocoArrays,
    MujocoPayload,
    NoPayload,
    PlantMemory,
    Reading,
)
from wmr_mujoco.plant.drive import actuate, advance, events, problem, read

Array = NDArray[np.float64]

# mjtWarning names indexed by value (data.warning[i] counts warning i).
_WARNING_NAMES = [
    name
    for name, _ in sorted(mujoco.mjtWarning.__members__.items(), key=lambda kv: int(kv[1]))
    if name != "mjNWARNING"
]


@read.register
def mujoco_read(p: MujocoArrays, memory: PlantMemory) -> tuple[Reading, PlantMemory]:
    """The state from the free joint and the wheel hinges, the yaw unwrapped against the
    last heading read (``memory``); the wheels' slip and the mass properties with the
    payload as it is now."""
    qpos, qvel, at, d, r, b = p.qpos, p.qvel, p.at, p.d, p.r, p.b
    i, j = at.qpos_root, at.qvel_root
    px, py, pz, qw, qx, qy, qz = (
        qpos[i],
        qpos[i + 1],
        qpos[i + 2],
        qpos[i + 3],
        qpos[i + 4],
        qpos[i + 5],
        qpos[i + 6],
    )
    vx, vy, vz = qvel[j], qvel[j + 1], qvel[j + 2]
    wx, wy, wz = qvel[j + 3], qvel[j + 4], qvel[j + 5]
    # Heading axis = first column of the chassis rotation matrix; the axle's = the second.
    hx = 1.0 - 2.0 * (qy * qy + qz * qz)
    hy = 2.0 * (qx * qy + qw * qz)
    hz = 2.0 * (qx * qz - qw * qy)
    lx = 2.0 * (qx * qy - qw * qz)
    ly = 1.0 - 2.0 * (qx * qx + qz * qz)
    lz = 2.0 * (qy * qz + qw * qx)
    yaw = math.atan2(hy, hx)
    # Unwrap against the last reading, so that callers stepping MuJoCo themselves
    # (e.g. MuJoCo's control callback) see a continuous heading too.
    phi = memory.heading + wrap_angle(yaw - memory.heading)
    c, s = math.cos(yaw), math.sin(yaw)
    # World angular velocity z = third row of R times the body-frame angular velocity.
    w = (
        2.0 * (qx * qz - qw * qy) * wx
        + 2.0 * (qy * qz + qw * qx) * wy
        + (1.0 - 2.0 * (qx * qx + qy * qy)) * wz
    )
    ws_r, ws_l = qvel[at.dof_wheel_right], qvel[at.dof_wheel_left]
    # Slip (docs/physics.md#slip): the wheel centres (0, -+b, 0) move with the chassis
    # velocity along its x axis plus -+ b times its body yaw rate; a wheel turns at its hinge
    # speed plus the chassis pitch rate; the contact points (-r along the body z axis) move
    # along the axle with the body-frame lateral velocity plus r times the roll rate.
    vbx = hx * vx + hy * vy + hz * vz
    vby = lx * vx + ly * vy + lz * vz
    v_r, v_l = vbx + b * wz, vbx - b * wz
    roll_r, roll_l = r * (ws_r + wy), r * (ws_l + wy)
    sv_r, sv_l = roll_r - v_r, roll_l - v_l
    ratio_r = sv_r / max(abs(roll_r), abs(v_r), V_EPS)
    ratio_l = sv_l / max(abs(roll_l), abs(v_l), V_EPS)
    lateral = vby + r * wx
    chassis = Chassis(px, py, pz, hx, hy, hz, lx, ly, lz)
    m_true, I_true, d_true, ppx, ppy, ppz, pyaw = payload_state(
        p.payload, qpos, chassis, p.eq_active
    )
    # Z-Y-X angles of the chassis: pitch from the heading axis's height, roll from the axle's.
    pitch = -math.asin(max(-1.0, min(1.0, hz)))
    roll = math.atan2(lz, 1.0 - 2.0 * (qx * qx + qy * qy))
    # hx, hy is not exactly unit when the chassis pitches; Pc sits d along the body x axis.
    reading = Reading(
        px + d * hx, py + d * hy, phi, vx * c + vy * s, w, -vx * s + vy * c,
        qpos[at.qpos_wheel_right], qpos[at.qpos_wheel_left], ws_r, ws_l, ratio_r, ratio_l,
        sv_r, sv_l, lateral, m_true, I_true, d_true, ppx, ppy, ppz, pyaw, pz, roll, pitch,
    )  # fmt: skip
    return reading, PlantMemory(phi, memory.attached)


@singledispatch
def payload_state(
    payload: Any, qpos: Array, c: Chassis, eq_active: NDArray[np.bool_]
) -> tuple[float, float, float, float, float, float, float]:
    """``(m, I, d, x, y, z, yaw)``: the robot's mass properties with the payload where it
    is (if it is on the robot) and the payload's pose (zeros without one).

    ``c`` is the chassis frame at P0. The payload is on the robot while welded (fixed
    mode), or while it rests on the deck (slide mode: its bottom within
    :data:`RIDING_TOLERANCE` of the deck top, its centre over the deck).
    """
    raise TypeError(f"not a payload: {type(payload).__name__}")


@payload_state.register
def _(
    payload: NoPayload, qpos: Array, c: Chassis, eq_active: NDArray[np.bool_]
) -> tuple[float, float, float, float, float, float, float]:
    m_r, inertia_r, _, d_r = payload.robot
    return m_r, inertia_r, d_r, 0.0, 0.0, 0.0, 0.0


@payload_state.register
def _(
    payload: MujocoPayload, qpos: Array, c: Chassis, eq_active: NDArray[np.bool_]
) -> tuple[float, float, float, float, float, float, float]:
    m_r, inertia_r, m_c, d_r = payload.robot
    k = payload.qpos
    ox, oy, oz = qpos[k], qpos[k + 1], qpos[k + 2]
    ow, oqx, oqy, oqz = qpos[k + 3], qpos[k + 4], qpos[k + 5], qpos[k + 6]
    pyaw = math.atan2(2.0 * (ow * oqz + oqx * oqy), 1.0 - 2.0 * (oqy * oqy + oqz * oqz))
    dx, dy, dz = ox - c.px, oy - c.py, oz - c.pz
    hx, hy, hz, lx, ly, lz = c.hx, c.hy, c.hz, c.lx, c.ly, c.lz
    xb = hx * dx + hy * dy + hz * dz
    yb = lx * dx + ly * dy + lz * dz
    # Third column of R: the body z axis (the cross product of the first two).
    zb = (hy * lz - hz * ly) * dx + (hz * lx - hx * lz) * dy + (hx * ly - hy * lx) * dz
    if payload.slide:
        rear, front, half_width, top = payload.deck
        on = (
            abs(zb - payload.half_height - top) < RIDING_TOLERANCE
            and rear <= xb <= front
            and abs(yb) <= half_width
        )
    else:
        on = eq_active[0]
    if not on:
        return m_r, inertia_r, d_r, ox, oy, oz, pyaw
    mp = payload.mass
    inertia = inertia_r + payload.yaw_inertia + mp * (xb * xb + yb * yb)
    return m_r + mp, inertia, (m_c * d_r + mp * xb) / (m_c + mp), ox, oy, oz, pyaw


@actuate.register
def mujoco_actuate(
    p: MujocoArrays, tau_r: float, tau_l: float, tau_d_r: float, tau_d_l: float
) -> None:
    """Motor torques into ``ctrl``, disturbance torques into ``qfrc_applied`` (N m)."""
    at = p.at
    p.ctrl[at.ctrl_right] = tau_r
    p.ctrl[at.ctrl_left] = tau_l
    p.qfrc_applied[at.dof_wheel_right] = tau_d_r
    p.qfrc_applied[at.dof_wheel_left] = tau_d_l


@events.register
def mujoco_release(p: MujocoArrays, memory: PlantMemory, t: float) -> PlantMemory:
    """At ``t`` (s) past the payload's release time, switch its weld off (once)."""
    if memory.attached and t >= p.payload.release_time:
        p.eq_active[0] = False
        return PlantMemory(memory.heading, False)
    return memory


@advance.register
def mujoco_advance(
    p: MujocoArrays, mj_step: Callable[[int, int], None], memory: PlantMemory, dt: float
) -> None:
    """One ``mj_step`` (``dt`` is the model's own timestep)."""
    mj_step(p.model_ptr, p.data_ptr)


@problem.register
def mujoco_problem(p: MujocoArrays) -> bool:
    """Whether any MuJoCo warning was counted since the reset."""
    for count in p.warning:  # noqa: SIM110 (a loop numba compiles; any() of a generator it does not)
        if count != 0:
            return True
    return False


class MujocoPlant:
    """The differential-drive robot in MuJoCo, with named accessors.

    Args:
        model: a model built by :func:`wmr_mujoco.model.build_model` (any caster/wheel).
        data: its data; a fresh ``MjData`` if omitted.
        d: the CoM offset (m) the model was built with, to place Pc relative to P0.
        payload: the payload the model was built with (its mode and release time), if any.

    The heading ``phi`` is unwrapped (continuous) against the last reading, so it stays
    continuous if the robot turns by less than pi between two readings.
    """

    name: PlantName = "mujoco"

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData | None = None,
        *,
        d: float,
        payload: Payload | None = None,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model) if data is None else data
        self.d = float(d)
        root = model.joint("root")
        if root.type[0] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError("the model's joint 'root' must be a free joint")
        self._qpos_root = int(root.qposadr[0])
        self._qvel_root = int(root.dofadr[0])
        wheels = [model.joint(f"wheel_{side}") for side in ("right", "left")]
        self._qpos_wheels = np.array([int(j.qposadr[0]) for j in wheels])
        self._qvel_wheels = np.array([int(j.dofadr[0]) for j in wheels])
        self._ctrl = np.array([model.actuator(f"motor_{s}").id for s in ("right", "left")])
        self.b = float(abs(model.body("wheel_left").pos[1]))
        """Half axle length (m), from the model."""
        self.r = float(model.geom("wheel_left_collision").size[0])
        """Wheel radius (m), from the model."""
        self._casters = [
            (
                int(model.joint(f"caster_{name}_swivel").qposadr[0]),
                int(model.joint(f"caster_{name}_swivel").dofadr[0]),
                int(model.joint(f"caster_{name}_wheel").dofadr[0]),
                float(model.body(f"caster_{name}").pos[0]),
                float(model.geom(f"caster_{name}_wheel").size[0]),
            )
            for name in ("front", "rear")
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"caster_{name}") >= 0
        ]
        at = MujocoAddresses(
            self._qpos_root, self._qvel_root, *(int(i) for i in self._qpos_wheels),
            *(int(i) for i in self._qvel_wheels), *(int(i) for i in self._ctrl),
        )  # fmt: skip
        self.payload = payload
        self._payload = self._payload_arrays(model, payload)
        self.arrays = MujocoArrays(
            model_ptr=int(model._address),
            data_ptr=int(self.data._address),
            qpos=self.data.qpos,
            qvel=self.data.qvel,
            ctrl=self.data.ctrl,
            qfrc_applied=self.data.qfrc_applied,
            warning=self.data.warning.number,  # a view: reading it costs no MuJoCo call
            eq_active=self.data.eq_active,
            at=at,
            d=self.d,
            r=self.r,
            b=self.b,
            payload=self._payload,
        )
        self.memory = PlantMemory(self._yaw(), self._welded())

    def _welded(self) -> bool:
        return self.payload is not None and self.payload.mode == "fixed"

    def _payload_arrays(
        self, model: mujoco.MjModel, payload: Payload | None
    ) -> NoPayload | MujocoPayload:
        """The payload's arrays; the robot's own mass properties from the compiled model."""
        has_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "payload") >= 0
        if has_body != (payload is not None):
            raise ValueError("the model's payload body and the payload given do not match")
        if (
            payload is not None
            and payload.mode == "fixed"
            and (
                model.neq != 1
                or mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, "payload_weld") != 0
            )
        ):
            raise ValueError("a fixed payload needs the model's one equality 'payload_weld'")
        total, inertia = mass_properties(model)
        if payload is not None:  # the payload at qpos0 sits at its start position
            x, y = payload.position
            total -= payload.mass
            inertia -= payload.yaw_inertia + payload.mass * (x * x + y * y)
        wheels = sum(float(model.body(f"wheel_{s}").mass[0]) for s in ("right", "left"))
        robot = (total, inertia, total - wheels, self.d)
        if payload is None:
            return NoPayload(robot)
        chassis = model.body("chassis")
        geom = model.geom("chassis_visual")
        front = float(geom.pos[0] + geom.size[0])
        rear = float(geom.pos[0] - geom.size[0])
        half = float(payload.size[2])
        top = float(model.body("payload").pos[2] - half - chassis.pos[2])
        return MujocoPayload(
            payload.mode == "slide", payload.release_time,
            int(model.joint("payload").qposadr[0]), payload.mass, payload.yaw_inertia, half,
            (rear, front, float(geom.size[1]), top), robot,
        )  # fmt: skip

    # -- time ----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulation time (s)."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Physics time step (s)."""
        return float(self.model.opt.timestep)

    # -- state ---------------------------------------------------------------------------
    def reset(
        self,
        pose: tuple[float, float, float] | ArrayLike = (0.0, 0.0, 0.0),
        v: tuple[float, float] | ArrayLike = (0.0, 0.0),
    ) -> None:
        """Put Pc at ``pose = (x, y, phi)`` (m, m, rad) moving with ``v = (u, w)`` (m/s, rad/s).

        The robot rolls without slipping from the start: wheel speeds ``(u +- b w) / r``
        (right +, left -), swivel casters aligned with (trailing) the velocity of their
        pivot. Height and level attitude are those of qpos0 (all contacts at z = 0).
        A payload starts at its position on the deck, moving with the chassis (welded again
        if it is fixed). Clears ctrl, ``qfrc_applied`` and warnings, sets time 0, and runs
        ``mj_forward``.
        """
        x, y, phi = (float(a) for a in np.asarray(pose, dtype=float).reshape(3))
        u, w = (float(a) for a in np.asarray(v, dtype=float).reshape(2))
        m, data = self.model, self.data
        mujoco.mj_resetData(m, data)
        c, s = math.cos(phi), math.sin(phi)
        i = self._qpos_root
        data.qpos[i : i + 2] = (x - self.d * c, y - self.d * s)  # P0 = Pc - d (cos, sin)
        data.qpos[i + 3 : i + 7] = (math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2))
        j = self._qvel_root
        data.qvel[j : j + 3] = (u * c, u * s, 0.0)  # world frame
        data.qvel[j + 3 : j + 6] = (0.0, 0.0, w)  # body frame (level: the same)
        data.qvel[self._qvel_wheels] = ((u + self.b * w) / self.r, (u - self.b * w) / self.r)
        for qpos_swivel, dof_swivel, dof_wheel, x_pivot, radius in self._casters:
            # Pivot velocity in the chassis frame: (u, w x_pivot); the wheel trails it.
            vx, vy = u, w * x_pivot
            speed = math.hypot(vx, vy)
            data.qpos[qpos_swivel] = math.atan2(vy, vx) if speed > 0 else 0.0
            data.qvel[dof_swivel] = -w  # keeps the fork's world heading (first order)
            data.qvel[dof_wheel] = speed / radius
        if self.payload is not None:
            self._reset_payload(x - self.d * c, y - self.d * s, phi, u, w)
        self.memory = PlantMemory(phi, self._welded())
        mujoco.mj_forward(m, data)

    def _reset_payload(self, x0: float, y0: float, phi: float, u: float, w: float) -> None:
        """The payload on the deck, with the chassis at ``(x0, y0)`` (P0) heading ``phi``."""
        assert self.payload is not None and isinstance(self._payload, MujocoPayload)
        data, pl = self.data, self._payload
        c, s = math.cos(phi), math.sin(phi)
        x, y = self.payload.position
        z = float(self.model.body("payload").pos[2])
        k = pl.qpos
        data.qpos[k : k + 3] = (x0 + c * x - s * y, y0 + s * x + c * y, z)
        data.qpos[k + 3 : k + 7] = (math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2))
        dof = int(self.model.joint("payload").dofadr[0])
        # Rigid motion with the chassis: v = v_P0 + w z x (R p); angular velocity (0, 0, w).
        data.qvel[dof : dof + 3] = (u * c - w * (s * x + c * y), u * s + w * (c * x - s * y), 0)
        data.qvel[dof + 3 : dof + 6] = (0.0, 0.0, w)

    def _yaw(self) -> float:
        """Yaw of the chassis (rad, wrapped) from the free-joint quaternion."""
        i = self._qpos_root + 3
        qw, qx, qy, qz = self.data.qpos[i : i + 4]
        return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))

    def read(self) -> Reading:
        """:func:`mujoco_read` now (the heading continued in :attr:`memory`)."""
        reading, self.memory = mujoco_read(self.arrays, self.memory)
        return reading

    def pose(self) -> Array:
        """``(x, y, phi)``, shape ``(3,)``: world x, y of Pc (m) and the unwrapped yaw (rad)."""
        r = self.read()
        return np.array((r.x, r.y, r.phi))

    def velocity(self) -> Array:
        """``v = (u, w)``, shape ``(2,)``: forward speed of P0 (m/s) and yaw rate (rad/s)."""
        r = self.read()
        return np.array((r.u, r.w))

    def lateral_slip(self) -> float:
        """Velocity of P0 across the heading (m/s); zero when the rolling constraint holds.

        MuJoCo enforces the wheel contacts at the geometry of the start of each step, so
        after ``mj_step`` the velocity is aligned with the heading of one step earlier:
        a robot that rolls without slipping reads about ``-u w dt`` here (measured: the
        residual beyond that term is ~1e-4 m/s for the paper's inputs at dt = 1 ms).
        """
        return self.read().slip

    def wheel_angles(self) -> Array:
        """Hinge angles (rad) of the right and left wheels, shape ``(2,)``."""
        return self.data.qpos[self._qpos_wheels].copy()

    def wheel_speeds(self) -> Array:
        """Hinge speeds (rad/s) of the right and left wheels, shape ``(2,)``."""
        return self.data.qvel[self._qvel_wheels].copy()

    @property
    def heading(self) -> float:
        """The unwrapped yaw of the last reading (rad)."""
        return float(self.memory.heading)

    # -- inputs --------------------------------------------------------------------------
    def set_torques(self, tau: ArrayLike) -> None:
        """Motor torques ``tau = (tau_r, tau_l)`` (N m), held until changed (``data.ctrl``)."""
        self.data.ctrl[self._ctrl] = np.asarray(tau, dtype=float).reshape(2)

    def set_disturbance(self, tau_d: ArrayLike) -> None:
        """Disturbance torques ``tau_d = (right, left)`` (N m) on the wheel hinges (eq. 2).

        Applied as generalized forces (``data.qfrc_applied``) on the two wheel DOFs, so they
        enter exactly like ``tau``: ``B (tau + tau_d)``. Held until changed.
        """
        self.data.qfrc_applied[self._qvel_wheels] = np.asarray(tau_d, dtype=float).reshape(2)

    # -- stepping ------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps (``mj_step``) with the current inputs held."""
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        if n:
            mujoco.mj_step(self.model, self.data, n)
            heading = self.memory.heading
            self.memory = self.memory._replace(heading=heading + wrap_angle(self._yaw() - heading))

    def python_step(self, model_ptr: int, data_ptr: int) -> None:
        """One ``mj_step`` from Python: the interpreted step loop's physics step."""
        mujoco.mj_step(self.model, self.data)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings since the last reset, ``{mjtWarning name: count}`` (nonzero only)."""
        return {
            name: int(self.data.warning[i].number)
            for i, name in enumerate(_WARNING_NAMES)
            if self.data.warning[i].number
        }

    def warning_text(self) -> str:
        """The warnings raised, in words (the divergence reason of a warning)."""
        warnings = self.warnings()
        return "MuJoCo warning: " + ", ".join(f"{k} (x{v})" for k, v in warnings.items())

    def kinetic_energy(self) -> float:
        """Kinetic energy of the whole robot, ``1/2 qvel^T M(qpos) qvel`` (J)."""
        m, data = self.model, self.data
        # Recompute the mass matrix at the current qpos (after mj_step it is one step old)
        # in a scratch MjData, so the simulation state and warnings stay untouched.
        scratch = mujoco.MjData(m)
        scratch.qpos[:] = data.qpos
        mujoco.mj_fwdPosition(m, scratch)
        mv = np.zeros(m.nv)
        mujoco.mj_mulM(m, scratch, mv, data.qvel)
        return 0.5 * float(data.qvel @ mv)
