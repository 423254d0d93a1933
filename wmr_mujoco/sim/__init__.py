"""Simulation: the signals of a run, the one step loop, its compiled kernel and the metrics.

==================  ====================================================================
:mod:`.signals`     the signal table: row layout, result arrays, log fields; the row writer
:mod:`.loop`        the step loop (read, sense, control, record, actuate, step), written once
:mod:`.sensor`      the measurement model (noise, delay)
:mod:`.kernel`      the step loop compiled with numba, cached by what it inlines
:mod:`.metrics`     the summary metrics, accumulated block by block
:mod:`.simulate`    the chunked driver of a run or a population (recorders, progress,
                    Ctrl-C) and the results
:mod:`.callback`    a controller as MuJoCo's control callback
:mod:`.options`     the options of a run
==================  ====================================================================
"""

from __future__ import annotations

from wmr_mujoco.signals import Recorder, RecorderError
from wmr_mujoco.sim.callback import MujocoControlCallback
from wmr_mujoco.sim.options import SensorOptions, SimOptions, whole_multiple
from wmr_mujoco.sim.simulate import (
    CHUNK,
    Member,
    SimResult,
    simulate,
    simulate_population,
)

__all__ = [
    "CHUNK",
    "Member",
    "MujocoControlCallback",
    "Recorder",
    "RecorderError",
    "SensorOptions",
    "SimOptions",
    "SimResult",
    "simulate",
    "simulate_population",
    "whole_multiple",
]
