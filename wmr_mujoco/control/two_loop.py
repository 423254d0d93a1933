"""The paper's two-loop controller (Fig. 2): kinematic loop -> ``v*`` -> torque loop -> ``tau``.

:func:`two_loop_step` is the one place the two loops are put together: eq. 9 with the
``d_hat`` law of eq. 10 (:mod:`wmr_mujoco.laws.tracking`), then the torque loop of the
controller's :class:`TwoLoop` configuration: the sliding-mode loop of eqs. 12-23
(:class:`~wmr_mujoco.laws.sliding.SlidingModeConfig`) or the computed-torque baseline
(:class:`~wmr_mujoco.laws.sliding.ComputedTorqueConfig`), chosen by its type
(:func:`torque_step`). It is a pure function of a :class:`TwoLoop` and a
:class:`TwoLoopState`, registered as the :func:`~wmr_mujoco.control.protocol.control_step`
of :class:`TwoLoop`, so the step loop runs it compiled; :class:`TwoLoopController` (a
:class:`~.protocol.StepController`) is also a :class:`~.protocol.Controller` object for Python
callers (MuJoCo's control callback, tests, plugins that reuse it).
"""

from __future__ import annotations

from functools import singledispatch
from typing import Any, NamedTuple

from wmr_mujoco.control.protocol import ControlOutput, Pair, StepController, Triple, control_step
from wmr_mujoco.laws.codes import DHatLaw, parse
from wmr_mujoco.laws.sliding import (
    ComputedTorqueConfig,
    SlidingModeConfig,
    SlidingModeState,
    TorqueOutput,
    computed_torque_step,
    initial_state,
    sliding_mode_step,
)
from wmr_mujoco.laws.tracking import KinematicConfig, d_hat_step, velocity_command

Row = Any
"""A reference sample as 7 floats ``(x_r, y_r, phi_r, u_r, w_r, u_r', w_r')`` (a tuple or a
row of the step loop's reference block)."""

TorqueConfig = SlidingModeConfig | ComputedTorqueConfig
"""A torque loop: eqs. 12-23, or the computed-torque baseline."""


class TwoLoop(NamedTuple):
    """A built-in controller: the kinematic loop and one torque loop.

    Attributes:
        kinematic: gains and ``d_hat`` law of eqs. 9-10.
        torque: the torque loop (:data:`TorqueConfig`); its type chooses the law.
        d_hat0: initial estimate of ``d`` (m).
        tau_d_hat0: initial disturbance estimate (N m).
    """

    kinematic: KinematicConfig
    torque: Any
    d_hat0: float
    tau_d_hat0: Pair


class TwoLoopState(NamedTuple):
    """The adaptive state of a built-in controller.

    Attributes:
        d_hat: estimate of ``d`` (eq. 10), m.
        torque: the torque loop's memory: a
            :class:`~wmr_mujoco.laws.sliding.SlidingModeState` (``tau_d_hat``, ``int e_v``,
            ...), or the computed-torque loop's ``int e_v``.
    """

    d_hat: float
    torque: Any


@singledispatch
def initial_torque_state(cfg: Any, tau_d_hat0: Pair) -> Any:
    """The torque loop's memory at t = 0 for the configuration ``cfg``."""
    raise TypeError(f"not a torque loop: {cfg!r}")


@initial_torque_state.register
def _(cfg: SlidingModeConfig, tau_d_hat0: Pair) -> SlidingModeState:
    return initial_state(cfg, tau_d_hat0)


@initial_torque_state.register
def _(cfg: ComputedTorqueConfig, tau_d_hat0: Pair) -> Pair:
    return (0.0, 0.0)


@singledispatch
def torque_step(
    cfg: Any, state: Any, dt: float, v: Pair, v_star: Pair, v_star_dot: Pair
) -> tuple[TorqueOutput, Any]:
    """One period of the torque loop ``cfg`` from its memory ``state``."""
    raise TypeError(f"not a torque loop: {cfg!r}")


@torque_step.register
def _(
    cfg: SlidingModeConfig, state: Any, dt: float, v: Pair, v_star: Pair, v_star_dot: Pair
) -> tuple[TorqueOutput, Any]:
    return sliding_mode_step(cfg, state, dt, v, v_star, v_star_dot)


@torque_step.register
def _(
    cfg: ComputedTorqueConfig, state: Any, dt: float, v: Pair, v_star: Pair, v_star_dot: Pair
) -> tuple[TorqueOutput, Any]:
    return computed_torque_step(cfg, state, dt, v, v_star, v_star_dot)


def initial(cfg: TwoLoop) -> TwoLoopState:
    """The state at t = 0 (``d_hat0``, ``tau_d_hat0``, zero integrals and memories)."""
    return TwoLoopState(cfg.d_hat0, initial_torque_state(cfg.torque, cfg.tau_d_hat0))


@control_step.register
def two_loop_step(
    cfg: TwoLoop, state: TwoLoopState, dt: float, t: float, pose: Triple, v: Pair, ref: Row
) -> tuple[ControlOutput, TwoLoopState]:
    """One control period of ``dt`` (s): eq. 9, the torque loop, then eq. 10's update.

    ``pose`` and ``v`` are what the controller measured; ``ref`` the reference sample.
    Returns the output (with the ``d_hat`` used in this period) and the next state.
    """
    q_r = (ref[0], ref[1], ref[2])
    v_r = (ref[3], ref[4])
    e, v_star, v_star_dot = velocity_command(
        pose, v, q_r, v_r, (ref[5], ref[6]), state.d_hat, cfg.kinematic
    )
    tq, torque_state = torque_step(cfg.torque, state.torque, dt, v, v_star, v_star_dot)
    d_hat = d_hat_step(cfg.kinematic.law, state.d_hat, e[2], v[0], v_r[0], dt)
    out = ControlOutput(
        tq.tau, tq.tau_eq, tq.tau_fb, tq.tau_comp, e, v_star, v_star_dot, tq.s, state.d_hat,
        tq.tau_d_hat,
    )  # fmt: skip
    return out, TwoLoopState(d_hat, torque_state)


class TwoLoopController(StepController):
    """A built-in controller: its :class:`TwoLoop` configuration and :func:`two_loop_step`,
    which the step loop runs compiled."""

    def __init__(self, name: str, config: TwoLoop) -> None:
        super().__init__(name, config, initial)

    def adaptive_state(self) -> dict[str, object]:
        s = self.state
        if isinstance(s.torque, SlidingModeState):
            return {
                "d_hat": s.d_hat,
                "tau_d_hat": list(s.torque.tau_d_hat),
                "integral_e_v": list(s.torque.integral),
            }
        return {"d_hat": s.d_hat, "integral_e_v": list(s.torque)}


class KinematicCommand(NamedTuple):
    """Output of one kinematic step: ``e`` (eq. 5), ``v*`` and ``v*'`` (eq. 9), ``d_hat`` used."""

    e: Triple
    v_star: Pair
    v_star_dot: Pair
    d_hat: float


class AdaptiveKinematicController:
    """The kinematic loop alone (eqs. 9-10), for plugin controllers that bring their own
    torque loop (see ``tests/integration/test_plugins.py``).

    Args:
        k1, k2: gains of eq. 9.
        law: the ``d_hat`` law (``"corrected"``, ``"printed"``, ``"fixed"``).
        d_hat0: initial estimate of ``d`` (m).
    """

    def __init__(
        self, k1: float = 0.1, k2: float = 0.1, *, law: str = "corrected", d_hat0: float = 0.0
    ) -> None:
        self.config = KinematicConfig(float(k1), float(k2), DHatLaw(parse(DHatLaw, law)))
        self.d_hat0 = float(d_hat0)
        self.d_hat = self.d_hat0

    def reset(self) -> None:
        self.d_hat = self.d_hat0

    def command(
        self, pose: Triple, v: Pair, q_r: Triple, v_r: Pair, v_r_dot: Pair
    ) -> KinematicCommand:
        """The command of eq. 9 (and its derivative) for the measured ``pose`` of Pc and ``v``."""
        e, v_star, v_star_dot = velocity_command(pose, v, q_r, v_r, v_r_dot, self.d_hat,
                                                 self.config)  # fmt: skip
        return KinematicCommand(e, v_star, v_star_dot, self.d_hat)

    def update(self, cmd: KinematicCommand, v: Pair, u_r: float, dt: float) -> None:
        """Advance ``d_hat`` by one control period ``dt`` (s) with eq. 10 (explicit Euler)."""
        self.d_hat = d_hat_step(self.config.law, self.d_hat, cmd.e[2], v[0], u_r, dt)
