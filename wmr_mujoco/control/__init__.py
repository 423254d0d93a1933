"""Controllers: the protocol the step loop calls, the paper's two-loop controller, the registry."""

from __future__ import annotations

from wmr_mujoco.control.guard import GuardedController, PluginError, PluginFailure
from wmr_mujoco.control.protocol import Controller, ControlOutput, StepController, control_step
from wmr_mujoco.control.registry import (
    BUILTIN_CONTROLLERS,
    D_HAT_LAWS,
    ENTRY_POINT_GROUP,
    REALISATIONS,
    ControllerSpec,
    KinematicGains,
    TorqueGains,
    available_controllers,
    make_controller,
    plugin_factory,
)
from wmr_mujoco.control.two_loop import (
    AdaptiveKinematicController,
    KinematicCommand,
    TwoLoop,
    TwoLoopController,
    TwoLoopState,
    two_loop_step,
)

__all__ = [
    "BUILTIN_CONTROLLERS",
    "D_HAT_LAWS",
    "ENTRY_POINT_GROUP",
    "REALISATIONS",
    "AdaptiveKinematicController",
    "ControlOutput",
    "Controller",
    "ControllerSpec",
    "GuardedController",
    "KinematicCommand",
    "KinematicGains",
    "PluginError",
    "PluginFailure",
    "StepController",
    "TorqueGains",
    "TwoLoop",
    "TwoLoopController",
    "TwoLoopState",
    "available_controllers",
    "control_step",
    "make_controller",
    "plugin_factory",
    "two_loop_step",
]
