"""The plants the step loop drives: the MuJoCo robot and the analytic model of eqs. 1-2.

:class:`~.mujoco.MujocoPlant` is the only code that indexes MuJoCo's arrays;
:class:`~.analytic.AnalyticPlant` integrates the analytic model. Each hands the step loop its
arrays (:class:`~.arrays.MujocoArrays`, :class:`~.arrays.AnalyticArrays`), read and driven by
the calls of :mod:`.drive`, which dispatch on their type.
"""

from __future__ import annotations

from wmr_mujoco.plant.analytic import AnalyticPlant
from wmr_mujoco.plant.arrays import AnalyticArrays, MujocoArrays, PlantMemory, Reading
from wmr_mujoco.plant.drive import Plant
from wmr_mujoco.plant.mujoco import MujocoPlant

__all__ = [
    "AnalyticArrays",
    "AnalyticPlant",
    "MujocoArrays",
    "MujocoPlant",
    "Plant",
    "PlantMemory",
    "Reading",
]
