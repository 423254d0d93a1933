"""The signals of a run: one table that lays out the rows, the result arrays and the log;
and the :class:`Recorder` that takes the rows as they are written.

Every control period the step loop writes one **row** of floats (:func:`write_row`, the one
row writer). :data:`SIGNALS` declares, in column order, what each signal is: its name, its
components, its unit, a description and the log channel (topic) that carries it. From that
one table follow

- the column layout of a row (:data:`WIDTH`, :data:`COLUMNS`),
- the result arrays of a run (:class:`Signals`: ``signals.tau`` has shape ``(n, 2)``),
- the log's channels and their fields (``wmr_mujoco.recording``): a signal ``tau`` with
  components ``right, left`` on topic ``/wmr/step`` is logged as the fields
  ``tau.right`` and ``tau.left`` of that topic; a scalar signal as a field of its own name.

Adding a signal is one entry here, one value in :func:`write_row` and the code that
computes it. Components are ordered ``[right, left]`` for wheel quantities, ``[u, w]`` for
velocities and velocity channels, ``[x, y, phi]`` for poses; units are SI.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

POSE = ("x", "y", "phi")
VELOCITY = ("u", "w")
WHEELS = ("right", "left")
ERRORS = ("e1", "e2", "e3")


@dataclass(frozen=True)
class SignalSpec:
    """One signal of a row.

    Attributes:
        name: the signal's name, in results (``signals.tau``) and in the log (``tau.right``).
        components: names of its components, ``()`` for a scalar.
        unit: SI unit (of every component).
        doc: what it is, with the paper's equation where there is one.
        topic: the log channel that carries it.
    """

    name: str
    components: tuple[str, ...]
    unit: str
    doc: str
    topic: str

    @property
    def width(self) -> int:
        """Number of columns of the signal in a row."""
        return len(self.components) or 1

    @property
    def fields(self) -> tuple[str, ...]:
        """Its field paths in the log: ``("tau.right", "tau.left")``, or ``("d_hat",)``."""
        if not self.components:
            return (self.name,)
        return tuple(f"{self.name}.{c}" for c in self.components)


STEP = "/wmr/step"
"""The topic of every per-step signal: one message a control step holds the whole row.
(Logs written before held one topic per group of signals, ``/wmr/state``,
``/wmr/control``...: ten messages a step, whose record headers and index entries made the
60 s log 44 % larger. They still load: the reader follows each file's own table.)"""

SIGNALS: tuple[SignalSpec, ...] = (
    SignalSpec("t", (), "s", "simulation time", STEP),
    SignalSpec("pose", POSE, "m, m, rad", "true pose of Pc, heading unwrapped (eq. 1)", STEP),
    SignalSpec("v", VELOCITY, "m/s, rad/s", "true velocity of P0: forward speed, yaw rate", STEP),
    SignalSpec("pose_meas", POSE, "m, m, rad", "pose the controller saw (sensor model)", STEP),
    SignalSpec("v_meas", VELOCITY, "m/s, rad/s", "velocity the controller saw", STEP),
    SignalSpec("wheel_angle", WHEELS, "rad", "wheel hinge angles", STEP),
    SignalSpec("wheel_speed", WHEELS, "rad/s", "wheel hinge speeds", STEP),
    SignalSpec("q_r", POSE, "m, m, rad", "reference pose of Pc (eq. 4)", STEP),
    SignalSpec("v_r", VELOCITY, "m/s, rad/s", "reference velocity (eq. 4)", STEP),
    SignalSpec("e", ERRORS, "m, m, rad", "tracking errors of eq. 5, measured pose", STEP),
    SignalSpec("v_star", VELOCITY, "m/s, rad/s", "velocity command of eq. 9", STEP),
    SignalSpec("v_star_dot", VELOCITY, "m/s^2, rad/s^2", "time derivative of v*", STEP),
    SignalSpec("d_hat", (), "m", "estimate of d (eq. 10)", STEP),
    SignalSpec("s", VELOCITY, "m/s^2, rad/s^2", "sliding surface of eq. 12 (an acceleration: "
               "e_v' + 2 Lambda e_v + Lambda^2 int e_v)", STEP),
    SignalSpec("tau", WHEELS, "N m", "wheel torques applied, after saturation", STEP),
    SignalSpec("tau_eq", WHEELS, "N m", "equivalent-control part (eq. 15)", STEP),
    SignalSpec("tau_fb", WHEELS, "N m", "feedback, K s (eq. 21) or switching (eq. 18)", STEP),
    SignalSpec("tau_comp", WHEELS, "N m", "disturbance compensation -tau_d_hat (eq. 20)", STEP),
    SignalSpec("tau_d", WHEELS, "N m", "true disturbance on the wheels (eq. 2)", STEP),
    SignalSpec("tau_d_hat", WHEELS, "N m", "disturbance estimate (eq. 23)", STEP),
    SignalSpec("slip", (), "m/s", "lateral slip velocity of P0, the residual of the "
               "nonholonomic constraint of eq. 1 (0 on the analytic plant)", STEP),
    SignalSpec("slip_ratio", WHEELS, "1", "longitudinal slip ratio of each wheel, "
               "(r Omega - v_x) / max(|r Omega|, |v_x|, 0.01 m/s) (0 on the analytic plant)", STEP),
    SignalSpec("slip_velocity", ("right", "left", "lateral"), "m/s", "slip velocity at the "
               "contacts: longitudinal r Omega - v_x of each wheel, and along the axle (the same "
               "for both wheels)", STEP),
    SignalSpec("truth", ("m", "inertia", "d"), "kg, kg m^2, m", "the robot's true m, I about P0 "
               "and d (P0 to the centre of mass of chassis and payload) of eq. 2", STEP),
    SignalSpec("payload_pose", ("x", "y", "z", "yaw"), "m, m, m, rad",
               "the payload's centre and yaw (zeros without a payload body)", STEP),
    SignalSpec("attitude", ("z", "roll", "pitch"), "m, rad, rad", "height of P0 and the "
               "chassis's roll and pitch (uneven ground tilts it; analytic: r, 0, 0)", STEP),
    SignalSpec("tau_motor", WHEELS, "N m", "wheel torques the motors delivered (tau without "
               "motors)", STEP),
    SignalSpec("motor_voltage", WHEELS, "V", "driver voltages (0 without motors)", STEP),
    SignalSpec("motor_current", WHEELS, "A", "motor currents (0 without motors)", STEP),
    SignalSpec("encoder_counts", WHEELS, "count", "wheel encoder counts (0 without encoders)",
               STEP),
    SignalSpec("wheel_speed_est", WHEELS, "rad/s", "wheel speeds the drive sees: the encoders' "
               "estimate, else the true hinge speeds", STEP),
)  # fmt: skip
"""Every signal of a row, in column order."""


def _columns() -> dict[str, slice]:
    out, col = {}, 0
    for spec in SIGNALS:
        out[spec.name] = slice(col, col + spec.width)
        col += spec.width
    return out


COLUMNS: Mapping[str, slice] = _columns()
"""Columns of each signal in a row."""

WIDTH: int = sum(spec.width for spec in SIGNALS)
"""Number of float columns of one row."""

SPECS: Mapping[str, SignalSpec] = {spec.name: spec for spec in SIGNALS}
"""Each signal's spec by name."""

TOPICS: tuple[str, ...] = tuple(dict.fromkeys(spec.topic for spec in SIGNALS))
"""The log channels of the per-step signals, in first-use order."""


def column(name: str, component: str | None = None) -> int:
    """The column of one component of a signal (``column("tau", "left")``) or of a scalar."""
    spec = SPECS[name]
    start = COLUMNS[name].start
    if component is None:
        if spec.components:
            raise ValueError(f"signal {name!r} has components {spec.components}; name one")
        return start
    return start + spec.components.index(component)


def write_row(
    row: Array,
    t: float,
    s: Any,
    pose_m: tuple[float, float, float],
    v_m: tuple[float, float],
    ref: Array,
    out: Any,
    tau_d_r: float,
    tau_d_l: float,
    act: Any,
    enc: Any,
) -> None:
    """Write one control period's row: the one row writer, in :data:`SIGNALS` order.

    ``s`` is the plant's :class:`~wmr_mujoco.plant.arrays.Reading`, ``ref`` the reference
    sample ``(x_r, y_r, phi_r, u_r, w_r, u_r', w_r')``, ``out`` the
    controller's :class:`~wmr_mujoco.control.ControlOutput`, ``act`` the motors'
    :class:`~wmr_mujoco.plant.motor.Actuation`, ``enc`` the
    :class:`~wmr_mujoco.sim.sensor.Encoders` readings.
    """
    row[:] = (
        t, s.x, s.y, s.phi, s.u, s.w, pose_m[0], pose_m[1], pose_m[2], v_m[0], v_m[1],
        s.wheel_angle_r, s.wheel_angle_l, s.wheel_speed_r, s.wheel_speed_l,
        ref[0], ref[1], ref[2], ref[3], ref[4],
        out.e[0], out.e[1], out.e[2], out.v_star[0], out.v_star[1],
        out.v_star_dot[0], out.v_star_dot[1], out.d_hat, out.s[0], out.s[1],
        out.tau[0], out.tau[1], out.tau_eq[0], out.tau_eq[1], out.tau_fb[0], out.tau_fb[1],
        out.tau_comp[0], out.tau_comp[1], tau_d_r, tau_d_l, out.tau_d_hat[0], out.tau_d_hat[1],
        s.slip, s.slip_ratio_r, s.slip_ratio_l, s.slip_velocity_r, s.slip_velocity_l,
        s.slip_lateral, s.m_true, s.I_true, s.d_true,
        s.payload_x, s.payload_y, s.payload_z, s.payload_yaw, s.z, s.roll, s.pitch,
        act.tau_r, act.tau_l, act.volt_r, act.volt_l, act.amp_r, act.amp_l,
        enc.count_r, enc.count_l, enc.omega_r, enc.omega_l,
    )  # fmt: skip


@dataclass(frozen=True)
class Signals(Mapping[str, Array]):
    """Every signal of a run as arrays, time axis first, views of one ``(n, WIDTH)`` array.

    ``signals["tau"]`` (or :meth:`get`) has shape ``(n, 2)``, ``signals["t"]`` ``(n,)``; the
    common ones are properties too (``signals.t``, ``signals.pose``, ``signals.tau``).
    """

    rows: Array

    def __post_init__(self) -> None:
        if self.rows.ndim != 2 or self.rows.shape[1] != WIDTH:
            raise ValueError(f"rows must have shape (n, {WIDTH}), got {self.rows.shape}")

    def __getitem__(self, name: str) -> Array:
        cols = COLUMNS[name]
        return self.rows[:, cols.start] if not SPECS[name].components else self.rows[:, cols]

    def __iter__(self) -> Iterator[str]:
        return iter(COLUMNS)

    def __len__(self) -> int:
        return len(COLUMNS)

    @property
    def n(self) -> int:
        """Number of rows (control periods)."""
        return int(self.rows.shape[0])

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Array]) -> Signals:
        """Signals from one array per signal (every signal of :data:`SIGNALS` present)."""
        missing = [s.name for s in SIGNALS if s.name not in arrays]
        if missing:
            raise ValueError(f"missing signals {missing}")
        n = len(arrays["t"])
        rows = np.empty((n, WIDTH))
        for spec in SIGNALS:
            rows[:, COLUMNS[spec.name]] = np.asarray(arrays[spec.name], float).reshape(n, -1)
        return cls(rows)

    @property
    def t(self) -> Array:
        """``(n,)`` simulation time (s)."""
        return self["t"]

    @property
    def pose(self) -> Array:
        """``(n, 3)`` true pose of Pc."""
        return self["pose"]

    @property
    def v(self) -> Array:
        """``(n, 2)`` true velocity ``(u, w)`` of P0."""
        return self["v"]

    @property
    def q_r(self) -> Array:
        """``(n, 3)`` reference pose of Pc."""
        return self["q_r"]

    @property
    def tau(self) -> Array:
        """``(n, 2)`` wheel torques applied."""
        return self["tau"]

    @property
    def tau_d(self) -> Array:
        """``(n, 2)`` true disturbance torques."""
        return self["tau_d"]

    @property
    def tau_d_hat(self) -> Array:
        """``(n, 2)`` disturbance estimate (eq. 23)."""
        return self["tau_d_hat"]

    @property
    def d_hat(self) -> Array:
        """``(n,)`` estimate of d (eq. 10)."""
        return self["d_hat"]


# -- the per-step view of the first version, kept until the recorders take blocks only ---
SIGNAL_NAMES: tuple[str, ...] = tuple(spec.name for spec in SIGNALS)
SIGNAL_SHAPES: dict[str, tuple[int, ...]] = {
    spec.name: (spec.width,) if spec.components else () for spec in SIGNALS
}
SIGNAL_WIDTH: int = WIDTH


@dataclass
class StepSignals:
    """One control step's signals (fields as :data:`SIGNALS`)."""

    t: float
    pose: Array
    v: Array
    pose_meas: Array
    v_meas: Array
    wheel_angle: Array
    wheel_speed: Array
    q_r: Array
    v_r: Array
    e: Array
    v_star: Array
    v_star_dot: Array
    d_hat: float
    s: Array
    tau: Array
    tau_eq: Array
    tau_fb: Array
    tau_comp: Array
    tau_d: Array
    tau_d_hat: Array
    slip: float
    # The signals beyond the first version's, with neutral defaults for callers that build
    # steps by keyword (tests of the recorders).
    slip_ratio: Array = field(default_factory=lambda: np.zeros(2))
    slip_velocity: Array = field(default_factory=lambda: np.zeros(3))
    truth: Array = field(default_factory=lambda: np.zeros(3))
    payload_pose: Array = field(default_factory=lambda: np.zeros(4))
    attitude: Array = field(default_factory=lambda: np.zeros(3))
    tau_motor: Array = field(default_factory=lambda: np.zeros(2))
    motor_voltage: Array = field(default_factory=lambda: np.zeros(2))
    motor_current: Array = field(default_factory=lambda: np.zeros(2))
    encoder_counts: Array = field(default_factory=lambda: np.zeros(2))
    wheel_speed_est: Array = field(default_factory=lambda: np.zeros(2))


def split_row(row: Array) -> list[Any]:
    """The signals of a flat row (or of ``rows.T``), in SIGNALS order, as views."""
    return [row[COLUMNS[s.name].start] if not s.components else row[COLUMNS[s.name]]
            for s in SIGNALS]  # fmt: skip


class RecorderError(RuntimeError):
    """A recorder can take no more rows (its writer died, its disk is full): the run stops
    at the last block every recorder took, and the run's result says why
    (:attr:`wmr_mujoco.sim.SimResult.recorder_error`)."""


class Recorder(Protocol):
    """What the driver hands the rows to (the MCAP log, the live view, a test)."""

    def record_rows(self, rows: NDArray[np.float64]) -> None:
        """Take the next consecutive ``(k, WIDTH)`` rows (a view valid during the call)."""
