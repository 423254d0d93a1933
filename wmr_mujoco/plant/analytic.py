"""The analytic plant: eqs. 1-2 integrated with fixed-step RK4, the inputs held per step.

Its state lives in :attr:`AnalyticPlant.arrays` (``x = (x, y, phi, u, w, wheel angle right,
wheel angle left)``, :class:`~.arrays.AnalyticArrays`), which the step loop reads and advances
with :func:`analytic_read` and :func:`analytic_advance` (the step loop's calls of :mod:`.drive`,
registered here). It has no wheel slip and no casters: it is the model the
controller assumes, with the plant's own parameters.

What it has of the effects beyond the paper is their honest equivalent in eq. 2: a payload
is rigid (its mass properties added to the chassis's, :func:`wmr_mujoco.model.payload.combined`,
at its start position also when it may slide) until it is released, when the model switches
to the robot alone; motors and encoders act on it as on the MuJoCo robot (they are outside
the plant); the ground is flat and grips (no slope, relief, obstacles or slip).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import singledispatch
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.laws.dynamics import (
    Coefficients,
    physical_coefficients,
    printed_coefficients,
    rk4_step,
)
from wmr_mujoco.model.payload import Payload, combined
from wmr_mujoco.names import DynamicModel, PlantName
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant.arrays import (
    AnalyticArrays,
    AnalyticPayload,
    NoPayload,
    PlantMemory,
    Reading,
)
from wmr_mujoco.plant.drive import actuate, advance, events, problem, read

Array = NDArray[np.float64]


@singledispatch
def truth(payload: Any, attached: bool) -> tuple[float, float, float]:
    """The robot's true ``(m, I, d)`` (kg, kg m^2, m) with the payload as it is now."""
    raise TypeError(f"not a payload: {type(payload).__name__}")


@truth.register
def _(payload: NoPayload, attached: bool) -> tuple[float, float, float]:
    m, inertia, _, d = payload.robot
    return m, inertia, d


@truth.register
def _(payload: AnalyticPayload, attached: bool) -> tuple[float, float, float]:
    return payload.carried if attached else payload.released


@read.register
def analytic_read(p: AnalyticArrays, memory: PlantMemory) -> tuple[Reading, PlantMemory]:
    """The reading of the analytic state: no slip, wheel speeds ``(u +- b w) / r``, the
    mass properties of the model in use (with the payload until it is released)."""
    x = p.x
    u, w = x[3], x[4]
    b, r = p.coef.b, p.coef.r
    m, inertia, d = truth(p.payload, memory.attached)
    reading = Reading(
        x[0], x[1], x[2], u, w, 0.0, x[5], x[6], (u + b * w) / r, (u - b * w) / r,
        0.0, 0.0, 0.0, 0.0, 0.0, m, inertia, d, 0.0, 0.0, 0.0, 0.0, r, 0.0, 0.0,
    )  # fmt: skip
    return reading, memory


@events.register
def analytic_release(p: AnalyticArrays, memory: PlantMemory, t: float) -> PlantMemory:
    """At ``t`` (s) past the payload's release time, drop it from the model (once)."""
    if memory.attached and t >= p.payload.release_time:
        return PlantMemory(memory.heading, False)
    return memory


@actuate.register
def analytic_actuate(
    p: AnalyticArrays, tau_r: float, tau_l: float, tau_d_r: float, tau_d_l: float
) -> None:
    """The total wheel torques ``tau + tau_d`` (N m), held over the next step."""
    p.inputs[0] = tau_r + tau_d_r
    p.inputs[1] = tau_l + tau_d_l


@advance.register
def analytic_plant_step(
    p: AnalyticArrays, mj_step: Callable[[int, int], None], memory: PlantMemory, dt: float
) -> None:
    """One RK4 step of ``dt`` (s) of the model in use (``mj_step`` is not used)."""
    coef = p.coef if memory.attached else p.coef_released
    analytic_advance(p.x, coef, p.d, dt, p.inputs[0], p.inputs[1])


@problem.register
def analytic_problem(p: AnalyticArrays) -> bool:
    """Never: the analytic plant raises no warning."""
    return False


def analytic_advance(
    x: Array, coef: Coefficients, d: float, h: float, tau_r: float, tau_l: float
) -> None:
    """``x`` one RK4 step of ``h`` (s) later, in place, with the total torques held."""
    state, wheel = rk4_step(coef, d, h, (x[0], x[1], x[2], x[3], x[4]), (x[5], x[6]), tau_r, tau_l)
    x[0], x[1], x[2], x[3], x[4] = state
    x[5], x[6] = wheel


def payload_coefficients(
    params: RobotParams, payload: Payload | None, model: DynamicModel
) -> Coefficients:
    """Eq. 2's matrices of the robot carrying ``payload`` rigidly at its start position:
    ``m``, ``I``, ``m_c d`` of :func:`~wmr_mujoco.model.payload.combined` in the chosen model
    (the centre of mass of chassis and payload may lie behind the axle, ``d < 0``)."""
    if payload is None:
        return params.coefficients(model)
    mp = combined(params, payload)
    if model == "printed":
        return printed_coefficients(mp.m, mp.I, mp.d, params.b, params.r)
    I_w = params.I_w if model == "physical_wheels" else 0.0
    return physical_coefficients(mp.m, mp.I, mp.m_c, mp.d, params.b, params.r, I_w)


class AnalyticPlant:
    """The analytic model of the robot (eqs. 1-2) with the plant's parameters.

    Args:
        params: the plant's parameters.
        model: which dynamic model of eq. 2 (``docs/errata.md#inertia-matrix``).
        timestep: the RK4 step (s).
        payload: a payload carried rigidly until its release (module docstring).
    """

    name: PlantName = "analytic"

    def __init__(
        self,
        params: RobotParams,
        model: DynamicModel = "physical_wheels",
        *,
        timestep: float,
        payload: Payload | None = None,
    ) -> None:
        self.params = params
        self.model: DynamicModel = model
        self.payload = payload
        self.coef = payload_coefficients(params, payload, model)
        self._timestep = float(timestep)
        payload_arrays: NoPayload | AnalyticPayload = NoPayload(
            (params.m, params.I, params.m_c, params.d)
        )
        if payload is not None:
            mp = combined(params, payload)
            payload_arrays = AnalyticPayload(
                payload.release_time, (mp.m, mp.I, mp.d), (params.m, params.I, params.d)
            )
        self.arrays = AnalyticArrays(
            np.zeros(7), np.zeros(2), self.coef, params.coefficients(model), params.d,
            payload_arrays,
        )  # fmt: skip
        self.memory = PlantMemory(0.0, payload is not None)

    @property
    def timestep(self) -> float:
        """The RK4 step (s)."""
        return self._timestep

    def reset(self, pose: tuple[float, float, float], v: tuple[float, float]) -> None:
        """Pc at ``pose``, P0 moving with ``v``, wheel angles zero, the payload on board."""
        self.arrays.x[:] = (*pose, *v, 0.0, 0.0)
        self.arrays.inputs[:] = 0.0
        self.memory = PlantMemory(float(pose[2]), self.payload is not None)

    def warning_text(self) -> str:
        return "no warning"  # the analytic plant raises none

    def python_step(self, model_ptr: int, data_ptr: int) -> None:
        """Not used: the analytic plant is advanced by :func:`analytic_advance`."""


def integrate(coef: Coefficients, d: float, h: float, x0: Array, tau: Array, tau_d: Array) -> Array:
    """The analytic plant from ``x0`` (``(7,)``, as :attr:`AnalyticPlant.arrays` ``.x``) over
    ``len(tau)`` steps of ``h`` (s), ``tau`` and ``tau_d`` ``(n, 2)`` held over each step:
    the states ``(n + 1, 7)``, ``x0`` first (open-loop predictions of ``wmr compare``)."""
    n = tau.shape[0]
    out = np.empty((n + 1, 7))
    x = x0.copy()
    out[0, :] = x
    for k in range(n):
        analytic_advance(x, coef, d, h, tau[k, 0] + tau_d[k, 0], tau[k, 1] + tau_d[k, 1])
        out[k + 1, :] = x
    return out
