"""Whether a logged control step rolls: the test :mod:`~wmr_mujoco.analysis.compare` and
:mod:`~wmr_mujoco.analysis.identify` apply before they hold a step to eq. 2.

Light on purpose (numpy and the parameters only): ``wmr batch --identify`` imports it in the
batch's main process, which leaves matplotlib to the plotter's process.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.params import RobotParams

__all__ = ["SLIP_THRESHOLD", "wheel_slip"]

Array = NDArray[np.float64]

SLIP_THRESHOLD = 1e-3
"""Longitudinal wheel slip (m/s) above which a step counts as not rolling.

While rolling, the logged slip of the ideal wheel stays below about 2e-4 m/s; a spinning
wheel slips by up to 1.5 m/s (measured on the paper scenarios)."""


def wheel_slip(sig: Mapping[str, Array], params: RobotParams) -> Array:
    """Longitudinal slip of each driven wheel, ``r omega - (u +- b w)`` (m/s), shape ``(N, 2)``.

    Zero while the wheel rolls (the constraint behind eq. 1 and ``B`` of eq. 2); right
    wheel ``+ b w``, left ``- b w``.
    """
    v, ws = sig["v"], sig["wheel_speed"]
    return np.stack(
        [
            params.r * ws[:, 0] - (v[:, 0] + params.b * v[:, 1]),
            params.r * ws[:, 1] - (v[:, 0] - params.b * v[:, 1]),
        ],
        axis=1,
    )
