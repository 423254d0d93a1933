"""What the step loop reads and drives, for either plant: five calls on the plant's arrays.

The step loop (:func:`wmr_mujoco.sim.loop.run_steps`) never sees ``MjData`` or the analytic
plant's object: each plant hands it its arrays (:class:`~.arrays.MujocoArrays`, views of
``MjData``'s arrays; :class:`~.arrays.AnalyticArrays`, the analytic state) and the loop
calls :func:`events`, :func:`read`, :func:`actuate`, :func:`advance` and :func:`problem` on
them. Each is a ``functools.singledispatch`` function of the plant's arrays, whose
implementations are in :mod:`.mujoco` and :mod:`.analytic`: the loop runs them as Python or
compiled alike, and numba specialises the compiled loop for the plant it drives.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import singledispatch
from typing import Any, Protocol

from wmr_mujoco.names import PlantName
from wmr_mujoco.plant.arrays import PlantMemory, Reading


@singledispatch
def events(p: Any, memory: PlantMemory, t: float) -> PlantMemory:
    """What the scenario changes in the plant at time ``t`` (s): the payload's release."""
    raise TypeError(f"not a plant's arrays: {type(p).__name__}")


@singledispatch
def read(p: Any, memory: PlantMemory) -> tuple[Reading, PlantMemory]:
    """The plant's true state now, the heading continued from ``memory``."""
    raise TypeError(f"not a plant's arrays: {type(p).__name__}")


@singledispatch
def actuate(p: Any, tau_r: float, tau_l: float, tau_d_r: float, tau_d_l: float) -> None:
    """Hold the motor torques ``tau`` and the disturbance ``tau_d`` (N m) over the next step."""
    raise TypeError(f"not a plant's arrays: {type(p).__name__}")


@singledispatch
def advance(p: Any, mj_step: Callable[[int, int], None], memory: PlantMemory, dt: float) -> None:
    """One physics step of ``dt`` (s): MuJoCo's ``mj_step``, or the analytic RK4 step."""
    raise TypeError(f"not a plant's arrays: {type(p).__name__}")


@singledispatch
def problem(p: Any) -> bool:
    """Whether the plant raised a warning since its reset (MuJoCo's; the analytic never does)."""
    raise TypeError(f"not a plant's arrays: {type(p).__name__}")


class Plant(Protocol):
    """A plant the step loop can drive: its arrays, its reset, and the words for a warning."""

    name: PlantName
    arrays: Any
    memory: PlantMemory
    """The plant's :class:`~.arrays.PlantMemory` after its reset or the last period run."""

    @property
    def timestep(self) -> float:
        """The physics step (s)."""
        ...

    def reset(self, pose: tuple[float, float, float], v: tuple[float, float]) -> None:
        """Put Pc at ``pose`` moving with ``v = (u, w)``, rolling without slip, time 0."""

    def warning_text(self) -> str:
        """What the plant's warning (:func:`problem`) was, in words."""
        ...

    def python_step(self, model_ptr: int, data_ptr: int) -> None:
        """One physics step, called from Python (the interpreted step loop)."""
