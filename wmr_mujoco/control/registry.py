"""Controller specifications and the registry of built-in and plugin controllers.

Built-in controllers (``controller.type`` in a scenario), all under the adaptive kinematic
loop of eqs. 9-10:

==================  ====================================================================
``asmc``            the paper: adaptive sliding-mode torque loop with disturbance
                    estimator (eqs. 12-23)
``smc``             classic sliding mode, ``k_s sgn(s)`` (eq. 19)
``smc_boundary``    boundary-layer sliding mode, ``k_s sat(s / phi)``
``computed_torque`` computed-torque PI-on-velocity baseline, no estimator
==================  ====================================================================

Third-party controllers register a factory under the entry-point group
``wmr_mujoco.controllers``; the factory is called as ``factory(spec)`` with a
:class:`ControllerSpec` and must return an object satisfying
:class:`~wmr_mujoco.control.protocol.Controller`. A plugin is untrusted input: one that
cannot be loaded or built is a :class:`~wmr_mujoco.control.guard.PluginError` naming it,
and a Python controller it builds runs behind a
:class:`~wmr_mujoco.control.guard.GuardedController` (a compiled one,
:class:`~wmr_mujoco.control.protocol.StepController`, is typed by numba instead).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from wmr_mujoco.control.guard import GuardedController, PluginError, describe, raised
from wmr_mujoco.control.protocol import Controller, Pair, StepController
from wmr_mujoco.control.two_loop import TwoLoop, TwoLoopController
from wmr_mujoco.keys import (
    FINITE,
    NON_NEGATIVE,
    POSITIVE,
    any_table,
    choice,
    param,
    section,
    string,
    vector,
)
from wmr_mujoco.laws.codes import DHatLaw, names, parse
from wmr_mujoco.laws.sliding import (
    BoundaryFeedback,
    ComputedTorqueConfig,
    Drop,
    Filtered,
    Implicit,
    LinearFeedback,
    Naive,
    SignFeedback,
    SlidingModeConfig,
)
from wmr_mujoco.laws.tracking import KinematicConfig
from wmr_mujoco.names import DYNAMIC_MODELS, DynamicModel
from wmr_mujoco.params import RobotParams

ENTRY_POINT_GROUP = "wmr_mujoco.controllers"

D_HAT_LAWS: tuple[str, ...] = names(DHatLaw)
"""Scenario names of the ``d_hat`` laws (``controller.kinematic.d_hat_law``)."""
REALISATIONS: tuple[str, ...] = ("implicit", "drop", "naive", "filtered")
"""Scenario names of the realisations of eq. 22 (``controller.torque.realisation``), in the
order of :mod:`wmr_mujoco.laws.sliding`."""


@dataclass(frozen=True)
class KinematicGains:
    """Kinematic loop options (scenario section ``controller.kinematic``); the ``corrected``
    law is ``docs/errata.md#eq-10-sign``."""

    k1: float = param(0.1, POSITIVE, "gain k1 of eq. 9", "1/s")
    k2: float = param(0.1, POSITIVE, "gain k2 of eq. 9", "1/m")
    d_hat_law: str = param(
        "corrected", choice(D_HAT_LAWS), "d_hat law of eq. 10: corrected (default), printed, fixed"
    )
    d_hat0: float = param(0.0, FINITE, "initial estimate of d", "m")


@dataclass(frozen=True)
class TorqueGains:
    """Torque loop options (scenario section ``controller.torque``); see
    :mod:`wmr_mujoco.laws.sliding`."""

    lam: Pair = param(
        (25.0, 25.0), vector(2, 0.0, lo_open=True), "Lambda of eq. 12, per channel u, w", "1/s"
    )
    K: Pair = param((0.09, 0.09), vector(2, 0.0), "K of eq. 21, per channel")
    K_d: Pair = param((2.0, 2.0), vector(2, 0.0, lo_open=True), "K_d of eq. 23, per channel")
    k_s: Pair = param((5.0, 6.0), vector(2, 0.0), "switching gain of eq. 18 (smc, smc_boundary)")
    boundary_layer: Pair = param(
        (0.5, 0.5), vector(2, 0.0, lo_open=True), "boundary layer width (smc_boundary)"
    )
    realisation: str = param(
        "implicit",
        choice(REALISATIONS),
        "discrete realisation of the e_v'' term: " + ", ".join(REALISATIONS),
    )
    filter_bandwidth: float = param(
        100.0, POSITIVE, "bandwidth of the filtered realisation", "rad/s"
    )
    kp: Pair = param((10.0, 10.0), vector(2, 0.0), "proportional gain of computed_torque", "1/s")
    ki: Pair = param((0.0, 0.0), vector(2, 0.0), "integral gain of computed_torque", "1/s^2")
    tau_max: float = param(0.0, NON_NEGATIVE, "torque saturation ({unit}); 0 = none", "N m")
    tau_d_hat0: Pair = param((0.0, 0.0), vector(2), "initial disturbance estimate", "N m")


@dataclass(frozen=True)
class ControllerSpec:
    """Everything needed to build a controller (scenario section ``controller``): the
    controller's nominal parameters are separate from the plant's."""

    type: str = param(
        "asmc", string, "controller name: asmc, smc, smc_boundary, computed_torque or a plugin"
    )
    model: DynamicModel = param(
        "physical_wheels",
        choice(DYNAMIC_MODELS),
        "controller's dynamic model: " + ", ".join(DYNAMIC_MODELS),
    )
    nominal: RobotParams = section(RobotParams, "controller's nominal model")
    kinematic: KinematicGains = section(KinematicGains)
    torque: TorqueGains = section(TorqueGains)
    options: dict[str, Any] = param(
        factory=dict, check=any_table, doc="free-form options passed to plugin controllers"
    )


def _pair(x: Any) -> Pair:
    return (float(x[0]), float(x[1]))


def realisation(name: str, filter_bandwidth: float) -> Any:
    """The realisation of eq. 22 named ``name`` (:data:`REALISATIONS`)."""
    if name == "filtered":
        return Filtered(float(filter_bandwidth))
    return {"implicit": Implicit(), "drop": Drop(), "naive": Naive()}[name]


def two_loop_config(spec: ControllerSpec, feedback: Any) -> TwoLoop:
    """The :class:`TwoLoop` of a built-in sliding-mode controller with the feedback law
    ``feedback`` (eq. 21's :class:`LinearFeedback` is the paper's ASMC), or of the
    computed-torque baseline with ``feedback=None``."""
    k, g = spec.kinematic, spec.torque
    coef = spec.nominal.coefficients(spec.model)
    saturate = g.tau_max > 0.0
    tau_max = float(g.tau_max) if saturate else 0.0
    kinematic = KinematicConfig(float(k.k1), float(k.k2), DHatLaw(parse(DHatLaw, k.d_hat_law)))
    torque: Any
    if feedback is None:
        torque = ComputedTorqueConfig(coef, _pair(g.kp), _pair(g.ki), tau_max, saturate)
    else:
        torque = SlidingModeConfig(
            model=coef,
            lam=_pair(g.lam),
            feedback=feedback,
            realisation=realisation(g.realisation, g.filter_bandwidth),
            tau_max=tau_max,
            saturate=saturate,
        )
    return TwoLoop(kinematic, torque, float(k.d_hat0), _pair(g.tau_d_hat0))


def make_asmc(spec: ControllerSpec) -> Controller:
    """The paper's adaptive sliding-mode controller (eqs. 9-10 and 12-23)."""
    feedback = LinearFeedback(_pair(spec.torque.K), _pair(spec.torque.K_d))
    return TwoLoopController("asmc", two_loop_config(spec, feedback))


def make_smc(spec: ControllerSpec) -> Controller:
    """Classic sliding-mode torque loop (eq. 19) under the adaptive kinematic loop."""
    return TwoLoopController("smc", two_loop_config(spec, SignFeedback(_pair(spec.torque.k_s))))


def make_smc_boundary(spec: ControllerSpec) -> Controller:
    """Boundary-layer sliding-mode torque loop under the adaptive kinematic loop."""
    g = spec.torque
    feedback = BoundaryFeedback(_pair(g.k_s), _pair(g.boundary_layer))
    return TwoLoopController("smc_boundary", two_loop_config(spec, feedback))


def make_computed_torque(spec: ControllerSpec) -> Controller:
    """Computed-torque baseline under the adaptive kinematic loop."""
    return TwoLoopController("computed_torque", two_loop_config(spec, None))


ControllerFactory = Callable[[ControllerSpec], Controller]

BUILTIN_CONTROLLERS: dict[str, ControllerFactory] = {
    "asmc": make_asmc,
    "smc": make_smc,
    "smc_boundary": make_smc_boundary,
    "computed_torque": make_computed_torque,
}


def available_controllers() -> dict[str, str]:
    """Names of every controller (built-in and installed plugins) -> one-line description."""
    names_ = {n: (f.__doc__ or "").strip().splitlines()[0] for n, f in BUILTIN_CONTROLLERS.items()}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        names_.setdefault(ep.name, f"plugin {ep.value}")
    return names_


def plugin_factory(name: str) -> ControllerFactory | None:
    """The factory of the plugin registered as ``name``, loaded; ``None`` if no installed
    distribution registers that name.

    Raises:
        PluginError: the entry point cannot be loaded (its module is missing or fails to
            import, it names no callable), naming the plugin and the entry point.
    """
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name != name:
            continue
        try:
            factory = ep.load()
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # SystemExit too: loading a plugin must not end us
            raise PluginError(
                f"controller.type: plugin {name!r} (entry point {ep.value}) cannot be "
                f"loaded: its import {raised(exc)}"
            ) from None
        if not callable(factory):
            raise PluginError(
                f"controller.type: plugin {name!r} (entry point {ep.value}) is not a "
                f"factory: it names {type(factory).__name__}, not a function"
            )
        return factory
    return None


def make_controller(spec: ControllerSpec) -> Controller:
    """Build the controller named ``spec.type`` (built-in first, then entry points); a
    plugin's controller comes behind a :class:`~wmr_mujoco.control.guard.GuardedController`.

    Raises:
        ValueError: no controller of that name.
        PluginError: the plugin cannot be loaded, its factory raises, or it returns
            something that is not a :class:`Controller`.
    """
    factory = BUILTIN_CONTROLLERS.get(spec.type)
    if factory is not None:
        return factory(spec)
    factory = plugin_factory(spec.type)
    if factory is None:
        raise ValueError(
            f"controller.type: unknown controller {spec.type!r}; "
            f"available: {sorted(available_controllers())}"
        )
    try:
        controller = factory(spec)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        raise PluginError(
            f"controller.type: plugin {spec.type!r}: its factory {raised(exc)}"
        ) from None
    if isinstance(controller, StepController):
        # Compiled (docs/interfaces.md): numba types its step function; the loop's own
        # checks (non-finite torque or state, bounds) judge what it returns.
        return controller
    if not isinstance(controller, Controller):
        raise PluginError(
            f"controller.type: plugin {spec.type!r}: its factory returned "
            f"{describe(controller)}, not a controller (an object with name, reset, "
            "compute and adaptive_state)"
        )
    return GuardedController(controller, spec.type)
