"""A compiled plugin controller: the paper's kinematic loop (eqs. 9-10) and a plain PD law
on the velocity error, as a configuration, a state and a step function.

Installed, it is chosen with ``--set controller.type=pd`` and its gains with
``--set controller.options.kp=40`` (``kp``, ``kd``). The step loop compiles ``pd_step``
with the loop, as it does the built-in controllers: nothing of it runs as Python per step.
"""

from __future__ import annotations

from typing import NamedTuple

from wmr_mujoco.control import ControllerSpec, ControlOutput, StepController, control_step
from wmr_mujoco.laws.codes import DHatLaw, parse
from wmr_mujoco.laws.tracking import KinematicConfig, d_hat_step, velocity_command


class PdConfig(NamedTuple):
    """The controller's configuration: floats, tuples and NamedTuples (numba types them)."""

    kinematic: KinematicConfig
    kp: float
    kd: float
    d_hat0: float


class PdState(NamedTuple):
    """What one control period leaves for the next."""

    d_hat: float
    e_v: tuple[float, float]


@control_step.register
def pd_step(
    cfg: PdConfig,
    state: PdState,
    dt: float,
    t: float,
    pose: tuple[float, float, float],
    v: tuple[float, float],
    ref: tuple[float, ...],
) -> tuple[ControlOutput, PdState]:
    """One control period: eq. 9's ``v*``, then ``tau = kp e_v + kd e_v'`` on each channel
    mixed to the wheels, then eq. 10's ``d_hat`` update."""
    e, v_star, v_star_dot = velocity_command(
        pose, v, (ref[0], ref[1], ref[2]), (ref[3], ref[4]), (ref[5], ref[6]), state.d_hat,
        cfg.kinematic,
    )  # fmt: skip
    e_v = (v_star[0] - v[0], v_star[1] - v[1])
    f = cfg.kp * e_v[0] + cfg.kd * (e_v[0] - state.e_v[0]) / dt
    n = cfg.kp * e_v[1] + cfg.kd * (e_v[1] - state.e_v[1]) / dt
    tau = (f + n, f - n)
    zero = (0.0, 0.0)
    out = ControlOutput(tau, zero, tau, zero, e, v_star, v_star_dot, e_v, state.d_hat, zero)
    d_hat = d_hat_step(cfg.kinematic.law, state.d_hat, e[2], v[0], ref[3], dt)
    return out, PdState(d_hat, e_v)


def initial(cfg: PdConfig) -> PdState:
    """The state at t = 0."""
    return PdState(cfg.d_hat0, (0.0, 0.0))


def make(spec: ControllerSpec) -> StepController:
    """The entry point: the controller of a scenario's ``controller`` section."""
    k = spec.kinematic
    law = DHatLaw(parse(DHatLaw, k.d_hat_law))
    cfg = PdConfig(
        KinematicConfig(float(k.k1), float(k.k2), law),
        float(spec.options.get("kp", 40.0)),
        float(spec.options.get("kd", 0.0)),
        float(k.d_hat0),
    )
    return StepController("pd", cfg, initial)
