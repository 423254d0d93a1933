"""A controller as MuJoCo's control callback (``mujoco.set_mjcb_control``).

MuJoCo's own loops (``mj_step`` from any code, the interactive viewer) then apply the
controller: at every control instant the callback runs the first half of the step loop's
period (:func:`~wmr_mujoco.sim.loop.control_period`: read, sense, control, record the row)
and holds the torques; ``tau_d`` is refreshed every physics step through the loop's own
:func:`~wmr_mujoco.plant.drive.actuate`. MuJoCo calls the callback inside ``mj_step``
after the state is known and before the actuation, so it sees and drives exactly what the
step loop does: the same scenario gives the same rows (``tests/unit/test_step_loop.py``).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.control.protocol import Controller, ControlOutput
from wmr_mujoco.disturbances import Disturbance
from wmr_mujoco.plant.drive import actuate
from wmr_mujoco.plant.motor import MotorParams, make_motor
from wmr_mujoco.plant.mujoco import MujocoPlant
from wmr_mujoco.reference import Reference, sample_row
from wmr_mujoco.signals import WIDTH
from wmr_mujoco.sim.loop import LoopState, control_period
from wmr_mujoco.sim.options import SensorOptions, whole_multiple
from wmr_mujoco.sim.sensor import NO_COUNTS, sensor_of

Array = NDArray[np.float64]


class MujocoControlCallback:
    """Run a controller as MuJoCo's control callback. Use as a context manager, so the
    global callback is removed afterwards::

        with MujocoControlCallback(plant, controller, reference, disturbance):
            mujoco.mj_step(plant.model, plant.data, 1000)

    Args:
        plant: the MuJoCo robot (reset it before stepping).
        controller: any :class:`~wmr_mujoco.control.Controller`; it is reset here.
        reference, disturbance: as for :func:`~wmr_mujoco.sim.simulate`.
        control_dt: control period (s), a whole number of physics steps (default one).
        sensor: the measurement model (noise is seeded by ``seed``).
        motor: DC motors between the controller and the wheels (default: none).

    Attributes:
        last: the last :class:`~wmr_mujoco.control.ControlOutput`.
        row: the last control step's row (:mod:`wmr_mujoco.signals`).
        calls: number of controller calls.
    """

    def __init__(
        self,
        plant: MujocoPlant,
        controller: Controller,
        reference: Reference,
        disturbance: Disturbance,
        *,
        control_dt: float | None = None,
        sensor: SensorOptions | None = None,
        seed: int = 0,
        motor: MotorParams | None = None,
    ) -> None:
        self.plant = plant
        self.controller = controller
        self.reference = reference
        self.disturbance = disturbance
        self.timestep = plant.timestep
        self.control_dt = float(control_dt or plant.timestep)
        self.substeps = whole_multiple(self.control_dt, self.timestep, "control_dt", "timestep")
        self._sensor, self._noise_std = sensor_of(sensor or SensorOptions(), self.control_dt)
        self._motor = make_motor(motor)
        self._state: LoopState | None = None
        self._tau = (0.0, 0.0)
        self._rng = np.random.default_rng(seed)
        self.steps = 0
        self.calls = 0
        self.last: ControlOutput | None = None
        self.row: Array = np.full(WIDTH, np.nan)
        controller.reset(self.control_dt)

    def __call__(self, model: Any, data: Any) -> None:
        # Time is counted in physics steps (not data.time) so that control instants are
        # exact, as in the step loop.
        k, r = divmod(self.steps, self.substeps)
        t = self.steps * self.timestep
        tau_d = self.disturbance(t)
        if r == 0:
            noise = (
                self._rng.standard_normal(5) * self._noise_std
                if self._sensor.noisy
                else np.zeros(5)
            )
            ref = np.array(sample_row(self.reference, k * self.control_dt))
            if self._state is None:  # the plant's memory as its reset left it
                self._state = LoopState(self.plant.memory, NO_COUNTS, (0.0, 0.0), None)
            _, self.last, act, self._state = control_period(
                self.plant.arrays, self._sensor, self._motor, self.controller, self._state, k,
                k * self.control_dt, self.control_dt, noise, ref, tau_d[0], tau_d[1], self.row,
            )  # fmt: skip
            self.plant.memory = self._state.plant
            self._tau = (act.tau_r, act.tau_l)
            self.calls += 1
        assert self.last is not None
        actuate(self.plant.arrays, self._tau[0], self._tau[1], tau_d[0], tau_d[1])
        self.steps += 1

    def __enter__(self) -> MujocoControlCallback:
        mujoco.set_mjcb_control(self)
        return self

    def __exit__(self, *exc: object) -> None:
        mujoco.set_mjcb_control(None)
