"""Controller plugins: the protocol, the built-in two-loop controllers, and the registry.

A controller never sees ``MjData``: each control period it receives the measured pose of
Pc, the measured velocity ``(u, w)`` of P0 and the reference sample, and returns wheel
torques with the intermediate signals (:class:`ControlOutput`). The same object can
therefore drive the MuJoCo plant, the analytic plant, or MuJoCo's own control callback.

Built-in controllers (``controller.type`` in a scenario):

==================  ====================================================================
``asmc``            the paper: adaptive kinematic loop (eqs. 9-10) + adaptive sliding-mode
                    torque loop with disturbance estimator (eqs. 12-23)
``smc``             classic sliding mode, ``k_s sgn(s)`` (eq. 19)
``smc_boundary``    boundary-layer sliding mode, ``k_s sat(s / phi)``
``computed_torque`` computed-torque PI-on-velocity baseline, no estimator
==================  ====================================================================

Third-party controllers register a factory under the entry-point group
``wmr_mujoco.controllers``; the factory is called as ``factory(spec)`` with a
:class:`ControllerSpec` and must return an object satisfying :class:`Controller`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol, runtime_checkable

from wmr_mujoco.dynamics import ScalarModel
from wmr_mujoco.kinematic import AdaptiveKinematicController, DHatLaw
from wmr_mujoco.params import DynamicModel, RobotParams
from wmr_mujoco.torque import (
    ComputedTorqueController,
    Realisation,
    SlidingModeTorqueController,
    TorqueOutput,
)

if TYPE_CHECKING:
    from wmr_mujoco.reference import ReferenceSample

ENTRY_POINT_GROUP = "wmr_mujoco.controllers"

Pair = tuple[float, float]
Triple = tuple[float, float, float]


class ControlOutput(NamedTuple):
    """What a controller returns each control period (SI units, wheel pairs ``[right, left]``).

    Attributes:
        tau: wheel torques to apply (N m).
        tau_eq, tau_fb, tau_comp: the parts of ``tau``
            (see :class:`~wmr_mujoco.torque.TorqueOutput`).
        e: tracking errors ``(e1, e2, e3)`` of eq. 5.
        v_star, v_star_dot: velocity command of eq. 9 and its derivative.
        s: sliding surface of eq. 12.
        d_hat: estimate of ``d`` (eq. 10), m.
        tau_d_hat: disturbance estimate (eq. 23), N m.
    """

    tau: Pair
    tau_eq: Pair
    tau_fb: Pair
    tau_comp: Pair
    e: Triple
    v_star: Pair
    v_star_dot: Pair
    s: Pair
    d_hat: float
    tau_d_hat: Pair


@runtime_checkable
class Controller(Protocol):
    """The controller plugin interface."""

    name: str

    def reset(self, dt: float) -> None:
        """Return to the initial adaptive state; ``dt`` is the control period (s)."""

    def compute(self, t: float, pose: Triple, v: Pair, ref: ReferenceSample) -> ControlOutput:
        """Torques for the measured ``pose`` of Pc and ``v`` of P0 at time ``t``."""
        ...

    def adaptive_state(self) -> dict[str, Any]:
        """The controller's adaptive state (e.g. ``d_hat``, ``tau_d_hat``), for inspection."""
        ...


@dataclass(frozen=True)
class KinematicGains:
    """Kinematic loop options (scenario section ``controller.kinematic``).

    Attributes:
        k1, k2: gains of eq. 9.
        d_hat_law: ``corrected`` (default, NOTES.md erratum 1), ``printed`` or ``fixed``.
        d_hat0: initial estimate of ``d`` (m).
    """

    k1: float = 0.1
    k2: float = 0.1
    d_hat_law: DHatLaw = "corrected"
    d_hat0: float = 0.0


@dataclass(frozen=True)
class TorqueGains:
    """Torque loop options (scenario section ``controller.torque``); see :mod:`wmr_mujoco.torque`.

    Attributes:
        lam: ``Lambda`` of eq. 12 per channel (1/s).
        K: ``K`` of eq. 21 per channel.
        K_d: ``K_d`` of eq. 23 per channel.
        k_s: switching gain of eq. 18 (``smc``, ``smc_boundary``).
        boundary_layer: boundary-layer width (``smc_boundary``).
        realisation: discrete realisation of the ``e_v''`` term.
        filter_bandwidth: bandwidth of the ``filtered`` realisation (rad/s).
        kp, ki: gains of ``computed_torque``.
        tau_max: torque saturation (N m); 0 means none.
        tau_d_hat0: initial disturbance estimate (N m).
    """

    lam: Pair = (25.0, 25.0)
    K: Pair = (0.09, 0.09)
    K_d: Pair = (2.0, 2.0)
    k_s: Pair = (5.0, 6.0)
    boundary_layer: Pair = (0.5, 0.5)
    realisation: Realisation = "implicit"
    filter_bandwidth: float = 100.0
    kp: Pair = (10.0, 10.0)
    ki: Pair = (0.0, 0.0)
    tau_max: float = 0.0
    tau_d_hat0: Pair = (0.0, 0.0)


@dataclass(frozen=True)
class ControllerSpec:
    """Everything needed to build a controller (scenario section ``controller``).

    Attributes:
        type: registered controller name.
        model: the controller's dynamic model (``printed``, ``physical``, ``physical_wheels``).
        nominal: the controller's nominal parameters (separate from the plant's).
        kinematic: kinematic loop options.
        torque: torque loop options.
        options: free-form options for third-party controllers.
    """

    type: str = "asmc"
    model: DynamicModel = "physical_wheels"
    nominal: RobotParams = field(default_factory=RobotParams)
    kinematic: KinematicGains = field(default_factory=KinematicGains)
    torque: TorqueGains = field(default_factory=TorqueGains)
    options: dict[str, Any] = field(default_factory=dict)


class TorqueLoop(Protocol):
    def reset(self) -> None: ...
    def step(self, dt: float, v: Pair, v_star: Pair, v_star_dot: Pair) -> TorqueOutput: ...
    def adaptive_state(self) -> dict[str, list[float]]: ...


class TwoLoopController:
    """The paper's structure (Fig. 2): kinematic loop -> ``v*`` -> torque loop -> ``tau``."""

    def __init__(self, name: str, kinematic: AdaptiveKinematicController, torque: TorqueLoop):
        self.name = name
        self.kinematic = kinematic
        self.torque = torque
        self.dt = 1e-3

    def reset(self, dt: float) -> None:
        if not dt > 0:
            raise ValueError(f"control period must be > 0, got {dt!r}")
        self.dt = float(dt)
        self.kinematic.reset()
        self.torque.reset()

    def compute(self, t: float, pose: Triple, v: Pair, ref: ReferenceSample) -> ControlOutput:
        q_r, v_r, v_r_dot = ref.q, ref.v, ref.v_dot
        cmd = self.kinematic.command(
            pose,
            v,
            (float(q_r[0]), float(q_r[1]), float(q_r[2])),
            (float(v_r[0]), float(v_r[1])),
            (float(v_r_dot[0]), float(v_r_dot[1])),
        )
        out = self.torque.step(self.dt, v, cmd.v_star, cmd.v_star_dot)
        self.kinematic.update(cmd, v, float(v_r[0]), self.dt)
        return ControlOutput(
            out.tau,
            out.tau_eq,
            out.tau_fb,
            out.tau_comp,
            cmd.e,
            cmd.v_star,
            cmd.v_star_dot,
            out.s,
            cmd.d_hat,
            out.tau_d_hat,
        )

    def adaptive_state(self) -> dict[str, Any]:
        return {"d_hat": self.kinematic.d_hat, **self.torque.adaptive_state()}


def _kinematic(spec: ControllerSpec) -> AdaptiveKinematicController:
    k = spec.kinematic
    return AdaptiveKinematicController(k.k1, k.k2, law=k.d_hat_law, d_hat0=k.d_hat0)


def _smc(spec: ControllerSpec, feedback: str) -> SlidingModeTorqueController:
    g = spec.torque
    return SlidingModeTorqueController(
        ScalarModel(spec.nominal, spec.model),
        lam=g.lam,
        feedback=feedback,  # type: ignore[arg-type]
        K=g.K,
        K_d=g.K_d,
        k_s=g.k_s,
        boundary_layer=g.boundary_layer,
        realisation=g.realisation,
        filter_bandwidth=g.filter_bandwidth,
        tau_max=g.tau_max or None,
        tau_d_hat0=g.tau_d_hat0,
    )


def make_asmc(spec: ControllerSpec) -> Controller:
    """The paper's adaptive sliding-mode controller (eqs. 9-10 and 12-23)."""
    return TwoLoopController("asmc", _kinematic(spec), _smc(spec, "linear"))


def make_smc(spec: ControllerSpec) -> Controller:
    """Classic sliding-mode torque loop (eq. 19) under the adaptive kinematic loop."""
    return TwoLoopController("smc", _kinematic(spec), _smc(spec, "sign"))


def make_smc_boundary(spec: ControllerSpec) -> Controller:
    """Boundary-layer sliding-mode torque loop under the adaptive kinematic loop."""
    return TwoLoopController("smc_boundary", _kinematic(spec), _smc(spec, "boundary"))


def make_computed_torque(spec: ControllerSpec) -> Controller:
    """Computed-torque baseline under the adaptive kinematic loop."""
    g = spec.torque
    torque = ComputedTorqueController(
        ScalarModel(spec.nominal, spec.model), kp=g.kp, ki=g.ki, tau_max=g.tau_max or None
    )
    return TwoLoopController("computed_torque", _kinematic(spec), torque)


ControllerFactory = Callable[[ControllerSpec], Controller]

BUILTIN_CONTROLLERS: dict[str, ControllerFactory] = {
    "asmc": make_asmc,
    "smc": make_smc,
    "smc_boundary": make_smc_boundary,
    "computed_torque": make_computed_torque,
}


def available_controllers() -> dict[str, str]:
    """Names of every controller (built-in and installed plugins) -> one-line description."""
    names = {n: (f.__doc__ or "").strip().splitlines()[0] for n, f in BUILTIN_CONTROLLERS.items()}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        names.setdefault(ep.name, f"plugin {ep.value}")
    return names


def make_controller(spec: ControllerSpec) -> Controller:
    """Build the controller named ``spec.type`` (built-in first, then entry points)."""
    factory = BUILTIN_CONTROLLERS.get(spec.type)
    if factory is None:
        for ep in entry_points(group=ENTRY_POINT_GROUP):
            if ep.name == spec.type:
                factory = ep.load()
                break
    if factory is None:
        raise ValueError(
            f"controller.type: unknown controller {spec.type!r}; "
            f"available: {sorted(available_controllers())}"
        )
    controller = factory(spec)
    if not isinstance(controller, Controller):
        raise TypeError(
            f"controller factory {spec.type!r} returned {controller!r}, not a Controller"
        )
    return controller
