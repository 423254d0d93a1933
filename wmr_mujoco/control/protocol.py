r"""What a controller is to the step loop: :func:`control_step`, :class:`Controller` and
:class:`ControlOutput`.

A controller never sees ``MjData``: each control period it receives the measured pose of
Pc, the measured velocity ``(u, w)`` of P0 and the reference sample, and returns wheel
torques with the intermediate signals. The same controller can therefore drive the MuJoCo
plant, the analytic plant, or MuJoCo's own control callback.

The step loop's one call into a controller is :func:`control_step`, dispatched on the type
of the controller's configuration. A compiled controller is a configuration and a state
(``NamedTuple``\ s) and a step function registered for the configuration's type
(``@control_step.register``): the built-in :func:`~.two_loop.two_loop_step`, or a plugin's
(``docs/interfaces.md``); numba compiles the loop for it. Any other object is a Python
:class:`Controller`, called through its ``compute`` method, interpreted.
"""

from __future__ import annotations

from functools import singledispatch
from typing import Any, NamedTuple, Protocol, runtime_checkable

from wmr_mujoco.reference import ReferenceSample

Pair = tuple[float, float]
Triple = tuple[float, float, float]


class ControlOutput(NamedTuple):
    """What a controller returns each control period (SI units, wheel pairs ``[right, left]``).

    Attributes:
        tau: wheel torques to apply (N m).
        tau_eq, tau_fb, tau_comp: the parts of ``tau``: equivalent control (eq. 15),
            feedback (eq. 21 or 18), disturbance compensation (eq. 20).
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
    """The controller plugin interface (a third-party controller implements these three)."""

    name: str

    def reset(self, dt: float) -> None:
        """Return to the initial adaptive state; ``dt`` is the control period (s)."""

    def compute(self, t: float, pose: Triple, v: Pair, ref: ReferenceSample) -> ControlOutput:
        """Torques for the measured ``pose`` of Pc and ``v`` of P0 at time ``t``."""
        ...

    def adaptive_state(self) -> dict[str, Any]:
        """The controller's adaptive state (e.g. ``d_hat``, ``tau_d_hat``), for inspection."""
        ...


@singledispatch
def control_step(
    controller: Any, state: Any, dt: float, t: float, pose: Triple, v: Pair, ref: Any
) -> tuple[ControlOutput, Any]:
    """The step loop's one call into the controller: ``(ControlOutput, next state)`` for
    one control period of ``dt`` (s) at time ``t``, the measured ``pose`` and ``v`` and the
    reference sample ``ref`` (7 floats ``(x_r, y_r, phi_r, u_r, w_r, u_r', w_r')``).

    This is the Python :class:`Controller`'s meaning: ``controller.compute`` (it keeps its
    own state; ``state`` passes through). A compiled controller registers its step
    function for its configuration's type.
    """
    return controller.compute(t, pose, v, ReferenceSample.from_row(ref)), state


class StepController:
    """A controller the step loop compiles: a configuration, its state, and the step function
    registered as :func:`control_step` for the configuration's type.

    Args:
        name: the controller's name.
        config: its configuration, a ``NamedTuple`` (of floats, tuples, NamedTuples and
            numpy arrays) whose type has a step function registered with
            ``@control_step.register``.
        initial_state: ``config -> state``, the state at t = 0 (a NamedTuple or tuple of
            floats; what the step function takes and returns).

    :meth:`compute` runs the same step function from Python, so the object is also a
    :class:`Controller` (MuJoCo's control callback, tests).
    """

    def __init__(self, name: str, config: Any, initial_state: Any) -> None:
        if control_step.dispatch(type(config)) is control_step.dispatch(object):
            raise TypeError(
                f"controller {name!r}: no step function is registered for its configuration "
                f"{type(config).__name__} (@control_step.register)"
            )
        self.name = name
        self.config = config
        self.initial_state = initial_state
        self.state = initial_state(config)
        self.dt = 1e-3

    @property
    def modules(self) -> frozenset[str]:
        """The modules of the configuration's type and step function outside the package:
        what the compiled loop must see of a plugin (none for a built-in)."""
        step = control_step.dispatch(type(self.config))
        found = {type(self.config).__module__, step.__module__}
        return frozenset(m for m in found if m.split(".")[0] != "wmr_mujoco")

    def reset(self, dt: float) -> None:
        if not dt > 0:
            raise ValueError(f"control period must be > 0, got {dt!r}")
        self.dt = float(dt)
        self.state = self.initial_state(self.config)

    def compute(self, t: float, pose: Triple, v: Pair, ref: ReferenceSample) -> ControlOutput:
        out, self.state = control_step(self.config, self.state, self.dt, t, pose, v, ref.row())
        return out

    def adaptive_state(self) -> dict[str, Any]:
        state = self.state
        return dict(state._asdict()) if hasattr(state, "_asdict") else {"state": state}
