"""Named access to the MuJoCo robot: the only module that indexes ``MjModel``/``MjData`` arrays.

Like a dm_control ``Physics`` with named accessors: :class:`Robot` turns ``MjData`` into the
measured state of the paper (pose ``q = (x, y, phi)`` of Pc, velocities ``v = (u, w)`` of
P0, eq. 1) and writes the wheel torques ``tau`` and the disturbance ``tau_d`` (eq. 16).
Everything is read straight from ``qpos``/``qvel`` (never from ``xpos``, which after
``mj_step`` describes the state before the step).

MuJoCo's free joint: ``qpos = (position of the body origin P0 in the world, unit
quaternion w x y z)``; ``qvel = (linear velocity of P0 in the world frame, angular
velocity in the body frame)`` (checked in ``tests/test_robot.py``).

:class:`BatchLayout` is the same reading and writing for many robots at once, on the flat
state and control vectors of ``mujoco.rollout`` (the lockstep batch engine,
:mod:`wmr_mujoco.lockstep`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from wmr_mujoco._jit import jitable
from wmr_mujoco.kinematic import wrap_angle

Array = NDArray[np.float64]
atan2, cos, sin = math.atan2, math.cos, math.sin

# mjtWarning names indexed by value (data.warning[i] counts warning i).
_WARNING_NAMES = [
    name
    for name, _ in sorted(mujoco.mjtWarning.__members__.items(), key=lambda kv: int(kv[1]))
    if name != "mjNWARNING"
]


@jitable
def measure(
    qpos: Sequence[float] | Array, qvel: Sequence[float] | Array, d: float, phi_last: float
) -> tuple[float, float, float, float, float, float]:
    """The measured state from the free joint's ``qpos`` (7) and ``qvel`` (6) entries.

    Returns ``(x, y, phi, u, w, slip)`` (see :meth:`Robot.read`); ``phi`` is the yaw
    unwrapped against ``phi_last``. ``qpos``/``qvel`` may be lists or array slices.
    """
    px, py, qw, qx, qy, qz = qpos[0], qpos[1], qpos[3], qpos[4], qpos[5], qpos[6]
    vx, vy, wx, wy, wz = qvel[0], qvel[1], qvel[3], qvel[4], qvel[5]
    # Heading axis = first column of the chassis rotation matrix.
    hx = 1.0 - 2.0 * (qy * qy + qz * qz)
    hy = 2.0 * (qx * qy + qw * qz)
    yaw = atan2(hy, hx)
    # Unwrap against the last reading, so that callers stepping MuJoCo themselves
    # (e.g. MuJoCo's control callback) see a continuous heading too.
    phi = phi_last + wrap_angle(yaw - phi_last)
    c, s = cos(yaw), sin(yaw)
    # World angular velocity z = third row of R times the body-frame angular velocity.
    w = (
        2.0 * (qx * qz - qw * qy) * wx
        + 2.0 * (qy * qz + qw * qx) * wy
        + (1.0 - 2.0 * (qx * qx + qy * qy)) * wz
    )
    # hx, hy is not exactly unit when the chassis pitches; Pc sits d along the body x axis.
    return px + d * hx, py + d * hy, phi, vx * c + vy * s, w, -vx * s + vy * c


KERNEL_INDEX = (
    "qpos_root",
    "qvel_root",
    "qpos_wheel_right",
    "qpos_wheel_left",
    "dof_wheel_right",
    "dof_wheel_left",
    "ctrl_right",
    "ctrl_left",
)
"""Entries of :meth:`Robot.kernel_arrays`' index array, in order."""


@jitable
def measure_data(
    qpos: Array, qvel: Array, idx: NDArray[np.int64], d: float, phi_last: float
) -> tuple[float, float, float, float, float, float]:
    """:func:`measure` on the whole ``qpos``/``qvel`` arrays, at the :data:`KERNEL_INDEX`."""
    i, j = idx[0], idx[1]
    return measure(qpos[i : i + 7], qvel[j : j + 6], d, phi_last)


@jitable
def wheel_data(
    qpos: Array, qvel: Array, idx: NDArray[np.int64]
) -> tuple[float, float, float, float]:
    """``(angle_right, angle_left, speed_right, speed_left)`` as :meth:`Robot.wheels`."""
    return qpos[idx[2]], qpos[idx[3]], qvel[idx[4]], qvel[idx[5]]


@jitable
def apply_data(
    ctrl: Array,
    qfrc: Array,
    idx: NDArray[np.int64],
    tau_r: float,
    tau_l: float,
    tau_d_r: float,
    tau_d_l: float,
) -> None:
    """What :meth:`Robot.apply` writes, on the whole ``ctrl``/``qfrc_applied`` arrays."""
    ctrl[idx[6]] = tau_r
    ctrl[idx[7]] = tau_l
    qfrc[idx[4]] = tau_d_r
    qfrc[idx[5]] = tau_d_l


class Robot:
    """The differential-drive robot in MuJoCo, with named accessors.

    Args:
        model: a model built by :func:`wmr_mujoco.model.build_model` (any caster/wheel).
        data: its data; a fresh ``MjData`` if omitted.
        d: the CoM offset (m) the model was built with, to place Pc relative to P0.

    The heading ``phi`` is unwrapped (continuous): it is tracked at every :meth:`pose` and
    :meth:`step` call, so it stays continuous if the robot turns by less than pi between
    two such calls (a control period, not a whole run), also when MuJoCo is stepped by
    other code (a viewer, ``mj_step`` with a control callback that calls :meth:`pose`).
    """

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData | None = None, *, d: float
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
        self._wheel_idx = (
            (int(self._qpos_wheels[0]), int(self._qpos_wheels[1])),
            (int(self._qvel_wheels[0]), int(self._qvel_wheels[1])),
        )
        self._ctrl_idx = (int(self._ctrl[0]), int(self._ctrl[1]))
        # A view of data.warning[:].number: reading it costs no MuJoCo call.
        self._warning_counts = self.data.warning.number
        self._no_warnings = np.zeros_like(self._warning_counts).tobytes()
        self._phi = 0.0
        self._phi = self._yaw()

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
    def reset(self, pose: ArrayLike = (0.0, 0.0, 0.0), v: ArrayLike = (0.0, 0.0)) -> None:
        """Put Pc at ``pose = (x, y, phi)`` (m, m, rad) moving with ``v = (u, w)`` (m/s, rad/s).

        The robot rolls without slipping from the start: wheel speeds ``(u +- b w) / r``
        (right +, left -), swivel casters aligned with (trailing) the velocity of their
        pivot. Height and level attitude are those of qpos0 (all contacts at z = 0).
        Clears ctrl, ``qfrc_applied`` and warnings, sets time 0, and runs ``mj_forward``.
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
        self._phi = phi
        mujoco.mj_forward(m, data)

    def _yaw(self) -> float:
        """Yaw of the chassis (rad, wrapped) from the free-joint quaternion."""
        i = self._qpos_root + 3
        qw, qx, qy, qz = self.data.qpos[i : i + 4]
        return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))

    def read(self) -> tuple[float, float, float, float, float, float]:
        """Everything the runner measures, in one pass over ``qpos``/``qvel``.

        Returns ``(x, y, phi, u, w, slip)``: Pc position (m), unwrapped yaw (rad), forward
        speed of P0 (m/s), yaw rate (rad/s) and lateral slip of P0 (m/s). Plain floats: this
        runs every control step, and numpy's per-call overhead would dominate it.
        """
        i, j = self._qpos_root, self._qvel_root
        out = measure(
            self.data.qpos[i : i + 7].tolist(),
            self.data.qvel[j : j + 6].tolist(),
            self.d,
            self._phi,
        )
        self._phi = out[2]
        return out

    def pose(self) -> Array:
        """``(x, y, phi)``, shape ``(3,)``: world x, y of Pc (m) and the unwrapped yaw (rad)."""
        return np.array(self.read()[:3])

    def velocity(self) -> Array:
        """``v = (u, w)``, shape ``(2,)``: forward speed of P0 (m/s) and yaw rate (rad/s)."""
        return np.array(self.read()[3:5])

    def lateral_slip(self) -> float:
        """Velocity of P0 across the heading (m/s); zero when the rolling constraint holds.

        MuJoCo enforces the wheel contacts at the geometry of the start of each step, so
        after ``mj_step`` the velocity is aligned with the heading of one step earlier:
        a robot that rolls without slipping reads about ``-u w dt`` here (measured: the
        residual beyond that term is ~1e-4 m/s for the paper's inputs at dt = 1 ms).
        """
        return self.read()[5]

    def wheels(self) -> tuple[float, float, float, float]:
        """Wheel hinges: ``(angle_right, angle_left, speed_right, speed_left)`` (rad, rad/s)."""
        qpos, qvel = self.data.qpos, self.data.qvel
        a, b = self._wheel_idx
        return qpos.item(a[0]), qpos.item(a[1]), qvel.item(b[0]), qvel.item(b[1])

    def wheel_angles(self) -> Array:
        """Hinge angles (rad) of the right and left wheels, shape ``(2,)``."""
        return self.data.qpos[self._qpos_wheels].copy()

    def wheel_speeds(self) -> Array:
        """Hinge speeds (rad/s) of the right and left wheels, shape ``(2,)``."""
        return self.data.qvel[self._qvel_wheels].copy()

    # -- inputs --------------------------------------------------------------------------
    def apply(self, tau_r: float, tau_l: float, tau_d_r: float, tau_d_l: float) -> None:
        """Set motor torques and disturbance torques at once (N m); floats, for the step loop."""
        ctrl, qfrc = self.data.ctrl, self.data.qfrc_applied
        (cr, cl), (dr, dl) = self._ctrl_idx, self._wheel_idx[1]
        ctrl[cr] = tau_r
        ctrl[cl] = tau_l
        qfrc[dr] = tau_d_r
        qfrc[dl] = tau_d_l

    def advance(self, tau_r: float, tau_l: float, tau_d_r: float, tau_d_l: float) -> None:
        """:meth:`apply` these inputs and take one ``mj_step``: the runner's per-step path.

        Unlike :meth:`step` it leaves the heading to be unwrapped by the next :meth:`read`
        (the runner reads every control period, far less than half a turn).
        """
        self.apply(tau_r, tau_l, tau_d_r, tau_d_l)
        mujoco.mj_step(self.model, self.data)

    def kernel_arrays(self) -> tuple[int, int, Array, Array, Array, Array, Any, NDArray[np.int64]]:
        """What a compiled step loop needs to read and drive this robot without Python.

        ``(model address, data address, qpos, qvel, ctrl, qfrc_applied, warning counts,
        index)``: the arrays are views of ``MjData`` and ``index`` holds the
        :data:`KERNEL_INDEX` entries for :func:`measure_data`, :func:`wheel_data` and
        :func:`apply_data`.
        """
        (wr, wl), (dr, dl) = self._wheel_idx
        cr, cl = self._ctrl_idx
        index = np.array([self._qpos_root, self._qvel_root, wr, wl, dr, dl, cr, cl], np.int64)
        data = self.data
        return (
            self.model._address,
            data._address,
            data.qpos,
            data.qvel,
            data.ctrl,
            data.qfrc_applied,
            self._warning_counts,
            index,
        )

    @property
    def heading(self) -> float:
        """The unwrapped yaw of the last reading (rad)."""
        return self._phi

    @heading.setter
    def heading(self, phi: float) -> None:
        self._phi = float(phi)

    def has_warnings(self) -> bool:
        """Whether MuJoCo raised any warning since the last reset (cheap: every step)."""
        return self._warning_counts.tobytes() != self._no_warnings

    def set_torques(self, tau: ArrayLike) -> None:
        """Motor torques ``tau = (tau_r, tau_l)`` (N m), held until changed (``data.ctrl``)."""
        self.data.ctrl[self._ctrl] = np.asarray(tau, dtype=float).reshape(2)

    def set_disturbance(self, tau_d: ArrayLike) -> None:
        """Disturbance torques ``tau_d = (right, left)`` (N m) on the wheel hinges (eq. 16).

        Applied as generalized forces (``data.qfrc_applied``) on the two wheel DOFs, so they
        enter exactly like ``tau``: ``B (tau + tau_d)``. Held until changed.
        """
        self.data.qfrc_applied[self._qvel_wheels] = np.asarray(tau_d, dtype=float).reshape(2)

    def set_state(self, state: ArrayLike) -> None:
        """Set the full physics state (``mjSTATE_FULLPHYSICS``, as ``mujoco.rollout``
        returns it) and re-read the heading; inputs and warnings are left as they are."""
        mujoco.mj_setState(
            self.model, self.data, np.asarray(state, dtype=np.float64), BatchLayout.STATE_SPEC
        )
        self._phi = self._yaw()

    def get_state(self) -> Array:
        """The full physics state (``mjSTATE_FULLPHYSICS``), shape ``(nstate,)``."""
        out = np.empty(mujoco.mj_stateSize(self.model, BatchLayout.STATE_SPEC))
        mujoco.mj_getState(self.model, self.data, out, BatchLayout.STATE_SPEC)
        return out

    # -- stepping ------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps (``mj_step``) with the current inputs held."""
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        if n:
            mujoco.mj_step(self.model, self.data, n)
            self._phi += wrap_angle(self._yaw() - self._phi)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings since the last reset, ``{mjtWarning name: count}`` (nonzero only)."""
        return {
            name: int(self.data.warning[i].number)
            for i, name in enumerate(_WARNING_NAMES)
            if self.data.warning[i].number
        }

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


class BatchLayout:
    """Where the robot's quantities sit in MuJoCo's flat state and control vectors, so that
    many robots can be read and driven at once (``mujoco.rollout``).

    States are ``mjSTATE_FULLPHYSICS`` vectors (what ``mujoco.rollout`` takes and returns),
    controls ``mjSTATE_CTRL | mjSTATE_QFRC_APPLIED`` vectors (:attr:`CONTROL_SPEC`): the
    wheel torques ``tau`` in ``ctrl`` and ``tau_d`` on the wheel hinges in ``qfrc_applied``,
    as :meth:`Robot.apply` writes them. Every robot of a batch must have the same layout
    (the same caster and wheel kind); their numbers (masses, sizes) may differ.

    Args:
        robot: any robot of the batch.

    Attributes:
        nstate, ncontrol: lengths of a state and a control vector.
    """

    STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    CONTROL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)

    def __init__(self, robot: Robot) -> None:
        m = robot.model
        self.nstate = int(mujoco.mj_stateSize(m, self.STATE_SPEC))
        self.ncontrol = int(mujoco.mj_stateSize(m, self.CONTROL_SPEC))

        def offset(spec: int, part: mujoco.mjtState) -> int:
            # mj_getState concatenates the parts of a spec in the order of their bits.
            return int(mujoco.mj_stateSize(m, spec & (int(part) - 1)))

        qpos = offset(self.STATE_SPEC, mujoco.mjtState.mjSTATE_QPOS)
        qvel = offset(self.STATE_SPEC, mujoco.mjtState.mjSTATE_QVEL)
        self.time = offset(self.STATE_SPEC, mujoco.mjtState.mjSTATE_TIME)
        self._qvel = slice(qvel, qvel + m.nv)
        self._root_qpos = qpos + robot._qpos_root
        self._root_qvel = qvel + robot._qvel_root
        (ar, al), (sr, sl) = robot._wheel_idx
        self._wheel_angle = (qpos + ar, qpos + al)
        self._wheel_speed = (qvel + sr, qvel + sl)
        ctrl = offset(self.CONTROL_SPEC, mujoco.mjtState.mjSTATE_CTRL)
        qfrc = offset(self.CONTROL_SPEC, mujoco.mjtState.mjSTATE_QFRC_APPLIED)
        self._ctrl = (ctrl + robot._ctrl_idx[0], ctrl + robot._ctrl_idx[1])
        self._qfrc = (qfrc + sr, qfrc + sl)
        self.signature = (m.nq, m.nv, m.nu, m.na, self.nstate, self.ncontrol)
        """Sizes that must agree between the robots of one batch."""

    def read(self, states: Array, phi_prev: Array, d: Array) -> tuple[Array, ...]:
        """:meth:`Robot.read` plus :meth:`Robot.wheels` of ``B`` robots at once.

        Args:
            states: ``(B, nstate)`` full physics states.
            phi_prev: ``(B,)`` each robot's previous heading (rad), to unwrap against.
            d: ``(B,)`` CoM offsets (m).

        Returns:
            ``(x, y, phi, u, w, slip, wheel_angle_r, wheel_angle_l, wheel_speed_r,
            wheel_speed_l)``, each ``(B,)``: the same formulas as :meth:`Robot.read`.
        """
        i, j = self._root_qpos, self._root_qvel
        px, py, qw, qx, qy, qz = (states[:, i + k] for k in (0, 1, 3, 4, 5, 6))
        vx, vy, wx, wy, wz = (states[:, j + k] for k in (0, 1, 3, 4, 5))
        hx = 1.0 - 2.0 * (qy * qy + qz * qz)
        hy = 2.0 * (qx * qy + qw * qz)
        yaw = np.arctan2(hy, hx)
        phi = phi_prev + wrap_angle(yaw - phi_prev)
        c, s = np.cos(yaw), np.sin(yaw)
        w = (
            2.0 * (qx * qz - qw * qy) * wx
            + 2.0 * (qy * qz + qw * qx) * wy
            + (1.0 - 2.0 * (qx * qx + qy * qy)) * wz
        )
        (ar, al), (sr, sl) = self._wheel_angle, self._wheel_speed
        return (
            px + d * hx,
            py + d * hy,
            phi,
            vx * c + vy * s,
            w,
            -vx * s + vy * c,
            states[:, ar],
            states[:, al],
            states[:, sr],
            states[:, sl],
        )

    def write_controls(
        self, control: Array, tau_r: Array, tau_l: Array, tau_d_r: Array, tau_d_l: Array
    ) -> None:
        """Fill ``control`` ``(B, nstep, ncontrol)``: torques ``(B,)`` held over the
        ``nstep`` physics steps, disturbances ``(B, nstep)`` per step (N m)."""
        control[:, :, self._ctrl[0]] = tau_r[:, None]
        control[:, :, self._ctrl[1]] = tau_l[:, None]
        control[:, :, self._qfrc[0]] = tau_d_r
        control[:, :, self._qfrc[1]] = tau_d_l

    def controls_of(self, control: Array) -> tuple[float, float, float, float]:
        """``(tau_r, tau_l, tau_d_r, tau_d_l)`` of one control vector ``(ncontrol,)``."""
        return (
            float(control[self._ctrl[0]]),
            float(control[self._ctrl[1]]),
            float(control[self._qfrc[0]]),
            float(control[self._qfrc[1]]),
        )

    def warmstart(self, before: Array, after: Array, dt: float) -> Array:
        """``(B, nv)`` estimate of ``qacc_warmstart`` (the constraint solver's initial guess,
        which ``mj_step`` leaves at the last ``qacc``) from two consecutive ``(B, nstate)``
        states: ``(qvel_after - qvel_before) / dt``. ``mujoco.rollout`` does not return it;
        without it every call would start the solver from zero."""
        return (after[:, self._qvel] - before[:, self._qvel]) / dt

    def times(self, states: Array) -> Array:
        """``(B,)`` simulation times (s) of ``(B, nstate)`` states."""
        return states[:, self.time]
