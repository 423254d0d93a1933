"""Torque loop: the paper's adaptive sliding-mode controller (eqs. 12-23) and baselines.

Sliding surface (eq. 12), per velocity channel ``j`` (``u`` and ``w``), with
``e_v = v* - v``::

    s = e_v' + 2 Lambda e_v + Lambda^2 int(e_v)

Control laws, all written as the acceleration ``a_cmd = E1 tau`` they ask of the nominal
model (eq. 3) and turned into torques by ``tau = B^{-1} (M a_cmd + C(v) v)``:

- equivalent control, eq. 15:  ``a_eq = v*' + e_v''/(2 Lambda) + (Lambda/2) e_v``
- ``feedback="linear"`` (the paper's ASMC, eq. 22): ``a_cmd = a_eq + K s - E1 tau_d_hat``
  with the disturbance estimator of eq. 23, ``tau_d_hat' = -K_d^{-1} E1^T s``
  (``K_d^{-T} = K_d^{-1}`` for diagonal ``K_d``, NOTES.md item 6);
- ``feedback="sign"`` (classic SMC, eqs. 18-19): ``a_cmd = a_eq + k_s sgn(s)``;
- ``feedback="boundary"``: ``a_cmd = a_eq + k_s sat(s / phi)`` (boundary layer).

**The ``e_v''`` term is an algebraic loop** (NOTES.md, implementation notes): ``s`` holds
``e_v' = v*' - v'`` and ``v'`` depends on the torque being computed, so eq. 22 is implicit in
``tau``. ``realisation`` chooses how it is discretised, at control period ``dt``:

- ``"implicit"`` (default): solve the discrete equation for the acceleration ``a`` of the
  coming period. The actual acceleration is ``a = a_cmd + rho`` where ``rho`` (the effect of
  ``tau_d``, model error and Coriolis error) is estimated from the last period,
  ``rho_hat = (v_k - v_{k-1})/dt - a_cmd_{k-1}``. With ``e_v'(k) = v*'(k) - a`` and
  ``e_v''(k) = (e_v'(k) - e_v'(k-1))/dt``, eq. 22 becomes linear in ``a``::

      a (1 + c + K) = v*' + c (v*' - e_v'(k-1)) + (Lambda/2) e_v - E1 tau_d_hat + rho_hat
                      + K (v*' + 2 Lambda e_v + Lambda^2 int e_v),      c = 1 / (2 Lambda dt)

  and ``s = v*' - a + 2 Lambda e_v + Lambda^2 int e_v``. For ``sign``/``boundary`` the surface
  is predicted with the feedback left out, then the switching term is added.
- ``"drop"``: the same without the ``e_v''/(2 Lambda)`` term (``c = 0``).
- ``"naive"``: previous-step finite differences of ``e_v``; NOTES.md measured it to diverge
  within milliseconds (a parasitic discrete root near z = -21). Kept to show that.
- ``"filtered"``: ``e_v'`` and ``e_v''`` from cascaded first-order "dirty derivative" filters
  of bandwidth ``filter_bandwidth`` (rad/s); stable near 100 rad/s, diverges at 200-300.

The laws are the pure functions :func:`sliding_mode_step` and :func:`computed_torque_step`
on floats; the classes hold their configuration and state. The same source runs on numpy
arrays of shape ``(B,)`` (``ops=ARRAY_OPS``, the lockstep batch engine) and compiled in the
step loop of :mod:`wmr_mujoco.fastloop` (:mod:`wmr_mujoco._jit` explains how).
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple, get_args

from wmr_mujoco._jit import clip, jitable, sat, sgn
from wmr_mujoco.dynamics import (
    ScalarModel,
    model_acceleration,
    model_e1,
    model_e1_transpose,
    model_torque,
    model_torque_of_acceleration,
)
from wmr_mujoco.kinematic import SCALAR_OPS, Ops

Realisation = Literal["implicit", "drop", "naive", "filtered"]
REALISATIONS: tuple[Realisation, ...] = get_args(Realisation)
Feedback = Literal["linear", "sign", "boundary"]
FEEDBACKS: tuple[Feedback, ...] = get_args(Feedback)
# Codes the pure laws take for these names (their index).
_REALISATION_CODE = {name: i for i, name in enumerate(REALISATIONS)}
_FEEDBACK_CODE = {name: i for i, name in enumerate(FEEDBACKS)}

Pair = tuple[float, float]


class TorqueOutput(NamedTuple):
    """One torque-loop step. Torques in N m, ``[right, left]``.

    Attributes:
        tau: torques to apply (after saturation).
        tau_eq: equivalent-control part (eq. 15) including the Coriolis compensation.
        tau_fb: feedback part, ``E1^{-1} K s`` (eq. 21) or ``E1^{-1} k_s sgn(s)`` (eq. 18).
        tau_comp: disturbance compensation ``-tau_d_hat`` (eq. 20).
        s: the sliding surface of eq. 12 ``(s1, s2)``.
        tau_d_hat: disturbance estimate used in this step (eq. 23).
    """

    tau: Pair
    tau_eq: Pair
    tau_fb: Pair
    tau_comp: Pair
    s: Pair
    tau_d_hat: Pair


def _pair(x: float | tuple[float, ...] | list[float], name: str, ops: Ops = SCALAR_OPS) -> Pair:
    if isinstance(x, (int, float)):
        return ops.value(x), ops.value(x)
    if len(x) != 2:
        raise ValueError(f"{name} must be a number or a pair, got {x!r}")
    return ops.value(x[0]), ops.value(x[1])


@jitable
def _switch(feedback: int, k_s: float, boundary_layer: float, s: float) -> float:
    """The switching term: ``k_s sgn(s)`` (eq. 18) or ``k_s sat(s / phi)`` (boundary layer)."""
    if feedback == 1:
        return k_s * sgn(s)
    return k_s * sat(s / boundary_layer)


@jitable
def _channel(
    realisation: int,
    feedback: int,
    first: float,
    dt: float,
    lam: float,
    K: float,
    k_s: float,
    boundary_layer: float,
    wf: float,
    g: float,
    ev: float,
    ev_dot_prev: float,
    rho: float,
    comp: float,
    integral: float,
    memory: tuple[float, float, float, float],
) -> tuple[float, float, float, tuple[float, float, float, float]]:
    """Eqs. 12, 15, 18/21 and 22 on one velocity channel: ``(a_cmd, feedback, s, memory)``.

    ``memory`` is the ``naive``/``filtered`` state ``(e_v, e_v', filter 1, filter 2)``.
    """
    ev_prev, ev_dot_last, filt1, filt2 = memory
    if realisation <= 1:  # implicit, drop
        c = 1.0 / (2.0 * lam * dt) if realisation == 0 else 0.0
        rhs = g + c * (g - ev_dot_prev) + 0.5 * lam * ev + comp + rho
        s0 = g + 2.0 * lam * ev + lam * lam * integral
        if feedback == 0:
            a = (rhs + K * s0) / (1.0 + c + K)
            s = s0 - a
            fb = K * s
        else:
            s = s0 - rhs / (1.0 + c)
            fb = _switch(feedback, k_s, boundary_layer, s)
            a = (rhs + fb) / (1.0 + c)
        a_eq = g + c * (g - a - ev_dot_prev) + 0.5 * lam * ev
    else:
        if realisation == 2:  # naive
            ev_dot = 0.0 if first else (ev - ev_prev) / dt
            ev_ddot = 0.0 if first else (ev_dot - ev_dot_last) / dt
            ev_prev, ev_dot_last = ev, ev_dot
        else:  # filtered: two cascaded dirty derivatives
            if first:
                filt1 = ev
            ev_dot = wf * (ev - filt1)
            ev_ddot = wf * (ev_dot - filt2)
            filt1 = filt1 + dt * ev_dot
            filt2 = filt2 + dt * ev_ddot
        s = ev_dot + 2.0 * lam * ev + lam * lam * integral
        fb = K * s if feedback == 0 else _switch(feedback, k_s, boundary_layer, s)
        a_eq = g + ev_ddot / (2.0 * lam) + 0.5 * lam * ev
    return a_eq + fb + comp, fb, s, (ev_prev, ev_dot_last, filt1, filt2)


SlidingModeConfig = tuple[Any, ...]
"""``(coef, lam, K, K_d, k_s, boundary_layer, wf, tau_max, feedback, realisation, estimate,
saturate)`` (:meth:`SlidingModeTorqueController.config`)."""
SlidingModeState = tuple[Any, ...]
"""``(first, v_prev, v*'_prev, a_cmd_prev, memory_u, memory_w, int e_v, tau_d_hat)``."""


@jitable
def sliding_mode_step(
    cfg: SlidingModeConfig,
    state: SlidingModeState,
    dt: float,
    v: Pair,
    v_star: Pair,
    v_star_dot: Pair,
) -> tuple[tuple[Pair, Pair, Pair, Pair, Pair, Pair], SlidingModeState]:
    """One control period of eqs. 12-23 (module docstring): ``(outputs, next state)``.

    ``outputs`` are the fields of :class:`TorqueOutput` in order.
    """
    coef, lam, K, K_d, k_s, bl, wf, tau_max, feedback, realisation, estimate, saturate = cfg
    first, v_prev, g_prev, a_cmd_prev, mem_u, mem_w, integral, tau_d_hat = state
    u, w = v
    ev = (v_star[0] - u, v_star[1] - w)
    g = v_star_dot
    comp = model_e1(coef, -tau_d_hat[0], -tau_d_hat[1]) if estimate else (0.0, 0.0)
    if first:
        # The robot is taken to have been at rest (or at constant velocity) before t = 0.
        rho = (0.0, 0.0)
        ev_dot_prev = (g[0], g[1])
    else:
        a_meas = ((u - v_prev[0]) / dt, (w - v_prev[1]) / dt)
        rho = (a_meas[0] - a_cmd_prev[0], a_meas[1] - a_cmd_prev[1])
        ev_dot_prev = (g_prev[0] - a_meas[0], g_prev[1] - a_meas[1])
    a_u, fb_u, s_u, mem_u = _channel(
        realisation, feedback, first, dt, lam[0], K[0], k_s[0], bl[0], wf,
        g[0], ev[0], ev_dot_prev[0], rho[0], comp[0], integral[0], mem_u,
    )  # fmt: skip
    a_w, fb_w, s_w, mem_w = _channel(
        realisation, feedback, first, dt, lam[1], K[1], k_s[1], bl[1], wf,
        g[1], ev[1], ev_dot_prev[1], rho[1], comp[1], integral[1], mem_w,
    )  # fmt: skip
    tau = model_torque(coef, u, w, a_u, a_w)
    tau_fb = model_torque_of_acceleration(coef, fb_u, fb_w)
    tau_comp = (-tau_d_hat[0], -tau_d_hat[1]) if estimate else (0.0, 0.0)
    tau_eq = (tau[0] - tau_fb[0] - tau_comp[0], tau[1] - tau_fb[1] - tau_comp[1])
    if saturate:
        tau = (clip(tau[0], -tau_max, tau_max), clip(tau[1], -tau_max, tau_max))
    out = (tau, tau_eq, tau_fb, tau_comp, (s_u, s_w), tau_d_hat)
    # Memories for the next period.
    a_next = model_acceleration(coef, u, w, tau[0], tau[1])
    if estimate:
        # Eq. 23, explicit Euler.
        e1ts = model_e1_transpose(coef, s_u, s_w)
        tau_d_hat = (tau_d_hat[0] - dt * e1ts[0] / K_d[0], tau_d_hat[1] - dt * e1ts[1] / K_d[1])
    integral = (integral[0] + dt * ev[0], integral[1] + dt * ev[1])
    return out, (0.0, (u, w), (g[0], g[1]), a_next, mem_u, mem_w, integral, tau_d_hat)


@jitable
def computed_torque_step(
    cfg: tuple[Any, ...], integral: Pair, dt: float, v: Pair, v_star: Pair, v_star_dot: Pair
) -> tuple[tuple[Pair, Pair, Pair, Pair, Pair, Pair], Pair]:
    """The computed-torque baseline for one period: ``(outputs, next int e_v)``.

    ``cfg = (coef, kp, ki, tau_max, saturate)``; outputs as :class:`TorqueOutput`.
    """
    coef, kp, ki, tau_max, saturate = cfg
    ev = (v_star[0] - v[0], v_star[1] - v[1])
    fb = (kp[0] * ev[0] + ki[0] * integral[0], kp[1] * ev[1] + ki[1] * integral[1])
    tau = model_torque(coef, v[0], v[1], v_star_dot[0] + fb[0], v_star_dot[1] + fb[1])
    tau_fb = model_torque_of_acceleration(coef, fb[0], fb[1])
    tau_eq = (tau[0] - tau_fb[0], tau[1] - tau_fb[1])
    if saturate:
        tau = (clip(tau[0], -tau_max, tau_max), clip(tau[1], -tau_max, tau_max))
    zero = (0.0, 0.0)
    out = (tau, tau_eq, tau_fb, zero, ev, zero)
    return out, (integral[0] + dt * ev[0], integral[1] + dt * ev[1])


class SlidingModeTorqueController:
    """The sliding-mode torque loop of eqs. 12-23 (see the module docstring).

    Args:
        nominal: the controller's model of the robot (parameters and dynamic model).
        lam: ``Lambda`` of eq. 12, per channel (1/s).
        feedback: ``"linear"`` (``K s``, eq. 21), ``"sign"`` (eq. 18) or ``"boundary"``.
        K: gain of ``K s`` (1/s), for ``linear``.
        K_d: estimator gain of eq. 23, for ``linear``.
        k_s: switching gain (m/s^2, rad/s^2) for ``sign`` and ``boundary``.
        boundary_layer: width ``phi`` of the boundary layer, in units of ``s``.
        estimate_disturbance: use eqs. 20 and 23 (default only for ``linear``).
        realisation: discrete realisation of the ``e_v''`` term.
        filter_bandwidth: bandwidth of the ``filtered`` realisation (rad/s).
        tau_max: optional symmetric torque saturation (N m).
        tau_d_hat0: initial disturbance estimate (N m).
        ops: :data:`~wmr_mujoco.kinematic.SCALAR_OPS` (floats) or
            :data:`~wmr_mujoco.kinematic.ARRAY_OPS` (every gain, ``nominal``'s coefficients,
            the state and the inputs are arrays of shape ``(B,)``, one entry per robot).
    """

    def __init__(
        self,
        nominal: ScalarModel,
        *,
        lam: float | Pair = 25.0,
        feedback: Feedback = "linear",
        K: float | Pair = 0.09,
        K_d: float | Pair = 2.0,
        k_s: float | Pair = (5.0, 6.0),
        boundary_layer: float | Pair = 0.5,
        estimate_disturbance: bool | None = None,
        realisation: Realisation = "implicit",
        filter_bandwidth: float = 100.0,
        tau_max: float | None = None,
        tau_d_hat0: float | Pair = 0.0,
        ops: Ops = SCALAR_OPS,
    ) -> None:
        if feedback not in FEEDBACKS:
            raise ValueError(f"feedback must be one of {list(FEEDBACKS)}, got {feedback!r}")
        if realisation not in REALISATIONS:
            raise ValueError(
                f"realisation must be one of {list(REALISATIONS)}, got {realisation!r}"
            )
        self.nominal = nominal
        self.ops = ops
        self.lam = _pair(lam, "lam", ops)
        self.feedback: Feedback = feedback
        self.K = _pair(K, "K", ops)
        self.K_d = _pair(K_d, "K_d", ops)
        self.k_s = _pair(k_s, "k_s", ops)
        self.boundary_layer = _pair(boundary_layer, "boundary_layer", ops)
        self.estimate_disturbance = (
            feedback == "linear" if estimate_disturbance is None else estimate_disturbance
        )
        self.realisation: Realisation = realisation
        self.filter_bandwidth = ops.value(filter_bandwidth)
        self.tau_max = None if tau_max is None else ops.value(tau_max)
        self.tau_d_hat0 = _pair(tau_d_hat0, "tau_d_hat0", ops)
        self._step = ops.law(sliding_mode_step)
        self.reset()

    def config(self) -> SlidingModeConfig:
        """The configuration tuple :func:`sliding_mode_step` takes."""
        return (
            self.nominal.coefficients(),
            self.lam,
            self.K,
            self.K_d,
            self.k_s,
            self.boundary_layer,
            self.filter_bandwidth,
            0.0 if self.tau_max is None else self.tau_max,
            _FEEDBACK_CODE[self.feedback],
            _REALISATION_CODE[self.realisation],
            bool(self.estimate_disturbance),
            self.tau_max is not None,
        )

    def reset(self) -> None:
        """Zero the adaptive state: ``int e_v``, ``tau_d_hat`` (to ``tau_d_hat0``), memories."""
        z = self.ops.value(0.0)
        zero = (z, z)
        self.state: SlidingModeState = (
            1.0, zero, zero, zero, (z, z, z, z), (z, z, z, z), zero, self.tau_d_hat0
        )  # fmt: skip
        self._cfg = self.config()

    @property
    def tau_d_hat(self) -> Pair:
        """The disturbance estimate of eq. 23 (N m)."""
        return self.state[7]

    @property
    def integral(self) -> Pair:
        """``int e_v`` of eq. 12."""
        return self.state[6]

    def adaptive_state(self) -> dict[str, list[float]]:
        """The explicit, inspectable adaptive state."""
        return {"tau_d_hat": list(self.tau_d_hat), "integral_e_v": list(self.integral)}

    def step(self, dt: float, v: Pair, v_star: Pair, v_star_dot: Pair) -> TorqueOutput:
        """Torques for one control period of ``dt`` seconds given ``v``, ``v*`` and ``v*'``."""
        out, self.state = self._step(self._cfg, self.state, dt, v, v_star, v_star_dot)
        return TorqueOutput(*out)


class ComputedTorqueController:
    """Computed-torque baseline: ``a_cmd = v*' + k_p e_v + k_i int(e_v)``, no estimator.

    A PI law on the velocity error (a PD law on the pose through the kinematic loop), with
    the nominal model's inverse dynamics ``tau = B^{-1}(M a_cmd + C v)``. It reports
    ``s = e_v`` as its surface.
    """

    def __init__(
        self,
        nominal: ScalarModel,
        *,
        kp: float | Pair = 10.0,
        ki: float | Pair = 0.0,
        tau_max: float | None = None,
        ops: Ops = SCALAR_OPS,
    ) -> None:
        self.nominal = nominal
        self.ops = ops
        self.kp = _pair(kp, "kp", ops)
        self.ki = _pair(ki, "ki", ops)
        self.tau_max = None if tau_max is None else ops.value(tau_max)
        self._step = ops.law(computed_torque_step)
        self.reset()

    def reset(self) -> None:
        z = self.ops.value(0.0)
        self.integral: Pair = (z, z)
        self._cfg = (
            self.nominal.coefficients(),
            self.kp,
            self.ki,
            0.0 if self.tau_max is None else self.tau_max,
            self.tau_max is not None,
        )

    def adaptive_state(self) -> dict[str, list[float]]:
        return {"integral_e_v": list(self.integral)}

    def step(self, dt: float, v: Pair, v_star: Pair, v_star_dot: Pair) -> TorqueOutput:
        out, self.integral = self._step(self._cfg, self.integral, dt, v, v_star, v_star_dot)
        return TorqueOutput(*out)
