"""The ``/wmr/view`` channel: what the layout plots that is not a signal of the row, at the
display rate.

A plot in Foxglove draws message fields, not their differences, and its XY mode takes one
x path for every series. So the log carries, at the rate of ``/tf`` (and of the live view),
one message of :data:`VIEW_SIGNALS`, computed from that step's row and the run's constants:

- ``tau_d_error``: the error of the disturbance estimate, ``tau_d_hat - tau_d`` (eq. 23);
- ``tau_limit``: the torque saturation ``+tau_max`` and ``-tau_max`` (NaN: no saturation);
- ``xy_x``, ``xy_y_reference``, ``xy_y_robot``: the x of the reference and of Pc, and the
  y of each with NaN in the other's place: an XY plot of ``xy_y_reference[:]`` and
  ``xy_y_robot[:]`` against ``xy_x[:]`` draws the reference path and the travelled path as
  two lines (Foxglove pairs the values by index and skips NaN).

The per-step signals stay on ``/wmr/step``, every step, bit for bit; these are for the eye.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.recording.channels import ChannelSpec
from wmr_mujoco.signals import COLUMNS, WHEELS, SignalSpec

__all__ = ["VIEW", "VIEW_SIGNALS", "VIEW_TOPIC", "view_values"]

VIEW_TOPIC = "/wmr/view"
_XY = ("reference", "robot")

VIEW_SIGNALS: tuple[SignalSpec, ...] = (
    SignalSpec("tau_d_error", WHEELS, "N m",
               "error of the disturbance estimate, tau_d_hat - tau_d (eq. 23)", VIEW_TOPIC),
    SignalSpec("tau_limit", ("upper", "lower"), "N m",
               "torque saturation, +tau_max and -tau_max (NaN: none)", VIEW_TOPIC),
    SignalSpec("xy_x", _XY, "m", "x of the reference and of Pc (the XY plot's x axis)",
               VIEW_TOPIC),
    SignalSpec("xy_y_reference", _XY, "m", "y of the reference, then NaN", VIEW_TOPIC),
    SignalSpec("xy_y_robot", _XY, "m", "NaN, then y of Pc", VIEW_TOPIC),
)  # fmt: skip
"""The fields of ``/wmr/view``, in message order."""

VIEW = ChannelSpec(
    VIEW_TOPIC,
    VIEW_SIGNALS,
    tuple(range(sum(s.width for s in VIEW_SIGNALS))),
    arrays=("xy_x", "xy_y_reference", "xy_y_robot"),
)
"""The channel (its columns index :func:`view_values`' output)."""

_TAU_D, _TAU_D_HAT = COLUMNS["tau_d"], COLUMNS["tau_d_hat"]
_POSE, _Q_R = COLUMNS["pose"], COLUMNS["q_r"]


def view_values(rows: NDArray[np.float64], tau_max: float) -> NDArray[np.float64]:
    """The numbers of ``/wmr/view`` for rows ``(k, WIDTH)``: ``(k, 10)``, message order.

    ``tau_max``: the torque saturation (N m), 0 for none.
    """
    k = len(rows)
    out = np.full((k, len(VIEW.column_tuple)), np.nan)
    out[:, 0:2] = rows[:, _TAU_D_HAT] - rows[:, _TAU_D]
    if tau_max > 0.0:
        out[:, 2], out[:, 3] = tau_max, -tau_max
    x, y, x_r, y_r = rows[:, _POSE.start], rows[:, _POSE.start + 1], rows[:, _Q_R.start], \
        rows[:, _Q_R.start + 1]  # fmt: skip
    out[:, 4], out[:, 5] = x_r, x
    out[:, 6] = y_r  # xy_y_reference: (y_r, NaN)
    out[:, 9] = y  # xy_y_robot: (NaN, y)
    return out
