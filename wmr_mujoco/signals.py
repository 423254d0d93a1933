"""The signals of one control step: what the runner hands to recorders and result arrays.

One :class:`StepSignals` per control period. Every vector is a numpy array in SI units;
``(2,)`` vectors are ordered ``[right, left]`` for wheel quantities and ``[u, w]`` for
velocities. Recorders (MCAP, live streaming) and :class:`wmr_mujoco.sim.SimResult` use these
names, so a name here is a name in the log and in the result.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass
class StepSignals:
    """Everything measured and computed at one control step.

    Attributes:
        t: simulation time (s).
        pose: ``(3,)`` true pose ``(x, y, phi)`` of Pc (m, m, rad).
        v: ``(2,)`` true velocity ``(u, w)`` of P0 (m/s, rad/s).
        pose_meas: ``(3,)`` pose the controller saw (after noise and delay).
        v_meas: ``(2,)`` velocity the controller saw.
        wheel_angle: ``(2,)`` wheel hinge angles (rad), right, left.
        wheel_speed: ``(2,)`` wheel hinge speeds (rad/s), right, left.
        q_r: ``(3,)`` reference pose of Pc (eq. 4).
        v_r: ``(2,)`` reference velocity ``(u_r, w_r)``.
        e: ``(3,)`` tracking errors ``(e1, e2, e3)`` of eq. 5, from the measured pose.
        v_star: ``(2,)`` velocity command ``(u*, w*)`` of eq. 9.
        v_star_dot: ``(2,)`` its time derivative.
        d_hat: estimate of ``d`` (eq. 10), m.
        s: ``(2,)`` sliding surface of eq. 12.
        tau: ``(2,)`` wheel torques applied (after saturation), N m.
        tau_eq: ``(2,)`` equivalent-control part (eq. 15), N m.
        tau_fb: ``(2,)`` feedback part (``K s`` of eq. 21, or ``k_s sgn(s)`` of eq. 18), N m.
        tau_comp: ``(2,)`` disturbance compensation ``-tau_d_hat`` (eq. 20), N m.
        tau_d: ``(2,)`` true disturbance torque injected on the wheels, N m.
        tau_d_hat: ``(2,)`` its estimate (eq. 23), N m.
        slip: lateral slip velocity of P0 (m/s); zero on the analytic plant.
    """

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


SIGNAL_NAMES: tuple[str, ...] = tuple(f.name for f in fields(StepSignals))
"""Field names of :class:`StepSignals`, in order."""

SIGNAL_SHAPES: dict[str, tuple[int, ...]] = {
    "t": (),
    "pose": (3,),
    "v": (2,),
    "pose_meas": (3,),
    "v_meas": (2,),
    "wheel_angle": (2,),
    "wheel_speed": (2,),
    "q_r": (3,),
    "v_r": (2,),
    "e": (3,),
    "v_star": (2,),
    "v_star_dot": (2,),
    "d_hat": (),
    "s": (2,),
    "tau": (2,),
    "tau_eq": (2,),
    "tau_fb": (2,),
    "tau_comp": (2,),
    "tau_d": (2,),
    "tau_d_hat": (2,),
    "slip": (),
}
"""Shape of each signal at one step (``()`` for a scalar)."""


def _offsets() -> list[tuple[int, int, bool]]:
    out, col = [], 0
    for name in SIGNAL_NAMES:
        shape = SIGNAL_SHAPES[name]
        width = shape[0] if shape else 1
        out.append((col, col + width, not shape))
        col += width
    return out


_OFFSETS = _offsets()
SIGNAL_WIDTH: int = _OFFSETS[-1][1]
"""Number of float columns of one step's flat row: the signals in SIGNAL_NAMES order."""


def split_row(row: Array) -> list[Any]:
    """The signals of a flat row (or of ``rows.T``), in SIGNAL_NAMES order, as views.

    ``StepSignals(*split_row(row))`` rebuilds one step from its row.
    """
    return [row[a] if scalar else row[a:b] for a, b, scalar in _OFFSETS]
