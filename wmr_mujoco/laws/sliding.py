"""The torque loop: the adaptive sliding-mode controller of eqs. 12-23, classic sliding mode
(eqs. 18-19), and a computed-torque baseline.

Per velocity channel ``j`` (``u`` and ``w``), with the velocity error ``e_v = v* - v``:

- sliding surface, eq. 12: ``s = e_v' + 2 Lambda e_v + Lambda^2 int(e_v)``;
- equivalent control, eq. 15: ``a_eq = v*' + e_v''/(2 Lambda) + (Lambda/2) e_v``;
- the paper's ASMC, eq. 22: ``a = a_eq + K s - E1 tau_d_hat`` (eqs. 20-21) with the
  disturbance estimator of eq. 23, ``tau_d_hat' = -K_d^{-1} E1^T s``
  (``K_d^{-T} = K_d^{-1}`` for the diagonal ``K_d`` used);
- classic SMC, eq. 19: ``a = a_eq + k_s sgn(s)`` (eq. 18), or with a boundary layer
  ``k_s sat(s / phi)``.

Every law is written as the acceleration ``a = E1 tau`` it asks of the nominal model and
turned into torques by ``tau = B^{-1} (M a + C(v) v)`` (:func:`~.dynamics.torque`).

The feedback term is a type of its own (:class:`LinearFeedback`, :class:`SignFeedback`,
:class:`BoundaryFeedback`), and so is each realisation of eq. 22 below; the functions
that differ between them are ``functools.singledispatch`` functions of that argument, so
the compiled loop is specialised for the law it runs (``wmr_mujoco.sim.kernel``).

**The ``e_v''`` term is an algebraic loop** (``docs/modelling.md#eq-22-realisation``): ``s``
holds ``e_v' = v*' - v'`` and ``v'`` depends on the torque being computed, so eq. 22 is
implicit in ``tau``. The realisation chooses its discretisation at control period ``dt``:

- :class:`Implicit` (default): solve the discrete equation for the acceleration ``a`` of
  the coming period. The actual acceleration is ``a + rho``, where ``rho`` (the effect of
  ``tau_d``, model error and Coriolis error) is estimated from the last period,
  ``rho_hat = (v_k - v_{k-1})/dt - a_{k-1}``. With ``e_v'(k) = v*'(k) - a`` and
  ``e_v''(k) = (e_v'(k) - e_v'(k-1))/dt``, eq. 22 becomes linear in ``a``::

      a (1 + c + K) = v*' + c (v*' - e_v'(k-1)) + (Lambda/2) e_v - E1 tau_d_hat + rho_hat
                      + K (v*' + 2 Lambda e_v + Lambda^2 int e_v),      c = 1 / (2 Lambda dt)

  and ``s = v*' - a + 2 Lambda e_v + Lambda^2 int e_v``. For the switching laws the
  surface is predicted with the feedback left out, then the switching term is added.
- :class:`Drop`: the same without the ``e_v''/(2 Lambda)`` term (``c = 0``).
- :class:`Naive`: previous-step finite differences of ``e_v`` (diverges within
  milliseconds: a parasitic discrete root near z = -21).
- :class:`Filtered`: ``e_v'`` and ``e_v''`` from cascaded first-order "dirty derivative"
  filters of bandwidth ``bandwidth`` (rad/s); stable near 100 rad/s, diverges at 200-300.
"""

from __future__ import annotations

from functools import singledispatch
from typing import Any, NamedTuple

from wmr_mujoco.laws.dynamics import Coefficients, acceleration, e1, e1_inverse, e1_transpose
from wmr_mujoco.laws.dynamics import torque as torque_for
from wmr_mujoco.laws.scalar import clip, sat, sgn

Pair = tuple[float, float]


# ----------------------------------------------------------------------- the feedback laws
class LinearFeedback(NamedTuple):
    """Eq. 21's ``K s`` with the disturbance estimator of eq. 23: the paper's ASMC (eq. 22).

    Attributes:
        K: gain per channel (1/s).
        K_d: estimator gain of eq. 23 per channel.
    """

    K: Pair
    K_d: Pair


class SignFeedback(NamedTuple):
    """Eq. 18's ``k_s sgn(s)``: classic sliding mode (eq. 19), no estimator.

    Attributes:
        k_s: switching gain per channel (m/s^2, rad/s^2).
    """

    k_s: Pair


class BoundaryFeedback(NamedTuple):
    """Eq. 18 with a boundary layer, ``k_s sat(s / phi)``, no estimator.

    Attributes:
        k_s: switching gain per channel (m/s^2, rad/s^2).
        boundary_layer: width ``phi`` per channel (units of ``s``).
    """

    k_s: Pair
    boundary_layer: Pair


Feedback = LinearFeedback | SignFeedback | BoundaryFeedback


# ----------------------------------------------------------------------- the realisations
class Implicit(NamedTuple):
    """Eq. 22 solved for the coming period's acceleration (module docstring; the default)."""


class Drop(NamedTuple):
    """Eq. 22 without its ``e_v''/(2 Lambda)`` term."""


class Naive(NamedTuple):
    """Previous-step finite differences of ``e_v`` (diverges within milliseconds)."""


class Filtered(NamedTuple):
    """Cascaded dirty-derivative filters of ``e_v``.

    Attributes:
        bandwidth: the filters' bandwidth (rad/s).
    """

    bandwidth: float


Realisation = Implicit | Drop | Naive | Filtered

Memory = tuple[float, ...]
"""What a realisation keeps of one channel between periods: ``()`` for :class:`Implicit`
and :class:`Drop`, ``(e_v, e_v')`` for :class:`Naive`, the two filter states for
:class:`Filtered`."""


class SlidingModeConfig(NamedTuple):
    """Configuration of the sliding-mode torque loop (pairs are per channel ``u, w``).

    Attributes:
        model: the controller's nominal model (eq. 2).
        lam: ``Lambda`` of eq. 12 (1/s).
        feedback: the feedback law (eq. 21, 18, or 18 with a boundary layer).
        realisation: the discretisation of the ``e_v''`` term.
        tau_max: torque saturation (N m), used when ``saturate``.
        saturate: clip the torques to ``[-tau_max, tau_max]``.
    """

    model: Coefficients
    lam: Pair
    feedback: Any
    realisation: Any
    tau_max: float
    saturate: bool


class SlidingModeState(NamedTuple):
    """The torque loop's memory between control periods.

    Attributes:
        first: no period has run yet (the robot is taken to have been at rest before t = 0).
        v_prev: the measured velocity of the last period.
        v_star_dot_prev: ``v*'`` of the last period.
        a_prev: the acceleration the nominal model predicted for the last period's torques.
        memory_u, memory_w: the realisation's memory of each channel (:data:`Memory`).
        integral: ``int e_v`` of eq. 12.
        tau_d_hat: the disturbance estimate of eq. 23 (N m).
    """

    first: bool
    v_prev: Pair
    v_star_dot_prev: Pair
    a_prev: Pair
    memory_u: Any
    memory_w: Any
    integral: Pair
    tau_d_hat: Pair


class TorqueOutput(NamedTuple):
    """One torque-loop period. Torques in N m, ``[right, left]``.

    Attributes:
        tau: torques to apply (after saturation).
        tau_eq: equivalent-control part (eq. 15) including the Coriolis compensation.
        tau_fb: feedback part, ``E1^{-1} K s`` (eq. 21) or ``E1^{-1} k_s sgn(s)`` (eq. 18).
        tau_comp: disturbance compensation ``-tau_d_hat`` (eq. 20).
        s: the sliding surface of eq. 12 ``(s_u, s_w)``.
        tau_d_hat: disturbance estimate used in this period (eq. 23).
    """

    tau: Pair
    tau_eq: Pair
    tau_fb: Pair
    tau_comp: Pair
    s: Pair
    tau_d_hat: Pair


# ----------------------------------------------------------------------- the equations
def surface(ev_dot: float, ev: float, integral: float, lam: float) -> float:
    """Eq. 12: ``s = e_v' + 2 Lambda e_v + Lambda^2 int(e_v)`` for one channel."""
    return ev_dot + 2.0 * lam * ev + lam * lam * integral


def equivalent_control(v_star_dot: float, ev_ddot_term: float, ev: float, lam: float) -> float:
    """Eq. 15: ``a_eq = v*' + e_v''/(2 Lambda) + (Lambda/2) e_v`` for one channel.

    ``ev_ddot_term`` is ``e_v''/(2 Lambda)`` as the realisation discretises it.
    """
    return v_star_dot + ev_ddot_term + 0.5 * lam * ev


def switching(k_s: float, s: float) -> float:
    """Eq. 18: the discontinuous term ``k_s sgn(s)``."""
    return k_s * sgn(s)


def boundary_switching(k_s: float, s: float, boundary_layer: float) -> float:
    """The boundary-layer variant of eq. 18: ``k_s sat(s / phi)``."""
    return k_s * sat(s / boundary_layer)


def pid_term(K: float, s: float) -> float:
    """Eq. 21: the feedback term ``K s``."""
    return K * s


def compensation(model: Coefficients, tau_d_hat: Pair) -> Pair:
    """Eq. 20: the disturbance compensation ``-E1 tau_d_hat`` (an acceleration)."""
    return e1(model, -tau_d_hat[0], -tau_d_hat[1])


def control_acceleration(a_eq: float, feedback: float, comp: float) -> float:
    """Eqs. 19 and 22: ``E1 tau = a_eq + feedback + compensation``: ``a_eq + k_s sgn(s)``
    (eq. 19, no compensation) or ``a_eq + K s - E1 tau_d_hat`` (eq. 22)."""
    return a_eq + feedback + comp


def estimate_step(model: Coefficients, tau_d_hat: Pair, s: Pair, K_d: Pair, dt: float) -> Pair:
    """Eq. 23: ``tau_d_hat' = -K_d^{-1} E1^T s``, one explicit Euler step of ``dt`` (s)."""
    g = e1_transpose(model, s[0], s[1])
    return tau_d_hat[0] - dt * g[0] / K_d[0], tau_d_hat[1] - dt * g[1] / K_d[1]


# ----------------------------------------------------------------------- per feedback law
@singledispatch
def feedback_term(fb: Any, j: int, s: float) -> float:
    """The feedback term of channel ``j`` for the surface ``s``."""
    raise TypeError(f"not a feedback law: {fb!r}")


@feedback_term.register
def _(fb: LinearFeedback, j: int, s: float) -> float:
    return pid_term(fb.K[j], s)


@feedback_term.register
def _(fb: SignFeedback, j: int, s: float) -> float:
    return switching(fb.k_s[j], s)


@feedback_term.register
def _(fb: BoundaryFeedback, j: int, s: float) -> float:
    return boundary_switching(fb.k_s[j], s, fb.boundary_layer[j])


@singledispatch
def solve_implicit(
    fb: Any, j: int, known: float, s0: float, c: float
) -> tuple[float, float, float]:
    """Eqs. 12 and 22 with the coming period's acceleration ``a`` unknown: ``(a, feedback,
    s)`` for the known part ``known`` of eq. 22, the surface ``s0`` at ``e_v' = v*'`` and
    ``c = 1 / (2 Lambda dt)`` (0 for :class:`Drop`)."""
    raise TypeError(f"not a feedback law: {fb!r}")


def _solve_switching(
    fb: Any, j: int, known: float, s0: float, c: float
) -> tuple[float, float, float]:
    """A switching term is taken at the surface predicted without it."""
    s = s0 - known / (1.0 + c)
    fb_value = feedback_term(fb, j, s)
    return (known + fb_value) / (1.0 + c), fb_value, s


solve_implicit.register(SignFeedback, _solve_switching)
solve_implicit.register(BoundaryFeedback, _solve_switching)


@solve_implicit.register
def _(fb: LinearFeedback, j: int, known: float, s0: float, c: float) -> tuple[float, float, float]:
    # K s is linear in a: eq. 22 is solved for it.
    K = fb.K[j]
    a = (known + K * s0) / (1.0 + c + K)
    s = s0 - a
    return a, pid_term(K, s), s


@singledispatch
def uses_estimator(fb: Any) -> bool:
    """Whether the law compensates the disturbance estimate (eqs. 20 and 23): the ASMC."""
    return False


@uses_estimator.register
def _(fb: LinearFeedback) -> bool:
    return True


@singledispatch
def estimator_gain(fb: Any) -> Pair:
    """``K_d`` of eq. 23 (unused by the laws without the estimator)."""
    return (1.0, 1.0)


@estimator_gain.register
def _(fb: LinearFeedback) -> Pair:
    return fb.K_d


# ----------------------------------------------------------------------- per realisation
@singledispatch
def initial_memory(realisation: Any) -> Memory:
    """A channel's memory at t = 0 for ``realisation``: nothing for :class:`Implicit` and
    :class:`Drop`."""
    return ()


@initial_memory.register
def _(realisation: Naive) -> Memory:
    return (0.0, 0.0)


@initial_memory.register
def _(realisation: Filtered) -> Memory:
    return (0.0, 0.0)


class ChannelInput(NamedTuple):
    """What one velocity channel of eq. 22 works with in a period.

    Attributes:
        first: no period has run yet.
        dt: the control period (s).
        v_star_dot: ``v*'`` of the channel.
        ev: the velocity error ``e_v = v* - v``.
        ev_dot_prev: ``e_v'`` of the last period, from the measured acceleration.
        rho: the acceleration the nominal model missed in the last period.
        comp: the channel's disturbance compensation (eq. 20).
        integral: ``int e_v`` (eq. 12).
    """

    first: bool
    dt: float
    v_star_dot: float
    ev: float
    ev_dot_prev: float
    rho: float
    comp: float
    integral: float


@singledispatch
def channel(
    realisation: Any, cfg: SlidingModeConfig, j: int, x: ChannelInput, memory: Any
) -> tuple[float, float, float, Any]:
    """One velocity channel ``j`` of eqs. 12, 15, 18/21 and 19/22 in the realisation
    ``realisation``: ``(a, feedback, s, memory)`` (module docstring)."""
    raise TypeError(f"not a realisation of eq. 22: {realisation!r}")


@channel.register
def _(
    realisation: Implicit, cfg: SlidingModeConfig, j: int, x: ChannelInput, memory: Any
) -> tuple[float, float, float, Any]:
    return _solved(cfg, j, 1.0 / (2.0 * cfg.lam[j] * x.dt), x, memory)


@channel.register
def _(
    realisation: Drop, cfg: SlidingModeConfig, j: int, x: ChannelInput, memory: Any
) -> tuple[float, float, float, Any]:
    return _solved(cfg, j, 0.0, x, memory)


def _solved(
    cfg: SlidingModeConfig, j: int, c: float, x: ChannelInput, memory: Any
) -> tuple[float, float, float, Any]:
    """:class:`Implicit` (``c = 1 / (2 Lambda dt)``) and :class:`Drop` (``c = 0``)."""
    lam, g, ev = cfg.lam[j], x.v_star_dot, x.ev
    # Eqs. 15 and 22 with the unknown acceleration a moved to the left-hand side.
    known = equivalent_control(g, c * (g - x.ev_dot_prev), ev, lam) + x.comp + x.rho
    s0 = surface(g, ev, x.integral, lam)  # eq. 12 at e_v' = v*' (a moved left)
    a, fb, s = solve_implicit(cfg.feedback, j, known, s0, c)
    a_eq = equivalent_control(g, c * (g - a - x.ev_dot_prev), ev, lam)
    return control_acceleration(a_eq, fb, x.comp), fb, s, memory


@channel.register
def _(
    realisation: Naive, cfg: SlidingModeConfig, j: int, x: ChannelInput, memory: Any
) -> tuple[float, float, float, Any]:
    ev_prev, ev_dot_last = memory
    ev_dot = 0.0 if x.first else (x.ev - ev_prev) / x.dt
    ev_ddot = 0.0 if x.first else (ev_dot - ev_dot_last) / x.dt
    return _differentiated(cfg, j, x, ev_dot, ev_ddot, (x.ev, ev_dot))


@channel.register
def _(
    realisation: Filtered, cfg: SlidingModeConfig, j: int, x: ChannelInput, memory: Any
) -> tuple[float, float, float, Any]:
    filt1, filt2 = memory
    wf = realisation.bandwidth
    if x.first:
        filt1 = x.ev
    ev_dot = wf * (x.ev - filt1)  # two cascaded dirty derivatives
    ev_ddot = wf * (ev_dot - filt2)
    return _differentiated(cfg, j, x, ev_dot, ev_ddot,
                           (filt1 + x.dt * ev_dot, filt2 + x.dt * ev_ddot))  # fmt: skip


def _differentiated(
    cfg: SlidingModeConfig, j: int, x: ChannelInput, ev_dot: float, ev_ddot: float, memory: Any
) -> tuple[float, float, float, Any]:
    """:class:`Naive` and :class:`Filtered`: eqs. 12, 15 and 19/22 with ``e_v'`` and
    ``e_v''`` from ``e_v``'s own history."""
    lam = cfg.lam[j]
    s = surface(ev_dot, x.ev, x.integral, lam)
    fb = feedback_term(cfg.feedback, j, s)
    a_eq = equivalent_control(x.v_star_dot, ev_ddot / (2.0 * lam), x.ev, lam)
    return control_acceleration(a_eq, fb, x.comp), fb, s, memory


# ----------------------------------------------------------------------- one period
def initial_state(cfg: SlidingModeConfig, tau_d_hat0: Pair) -> SlidingModeState:
    """The state at t = 0: zero memories and integral, the estimate at ``tau_d_hat0``."""
    z = (0.0, 0.0)
    m = initial_memory(cfg.realisation)
    return SlidingModeState(True, z, z, z, m, m, z, tau_d_hat0)


def sliding_mode_step(
    cfg: SlidingModeConfig,
    state: SlidingModeState,
    dt: float,
    v: Pair,
    v_star: Pair,
    v_star_dot: Pair,
) -> tuple[TorqueOutput, SlidingModeState]:
    """One control period of eqs. 12-23 (module docstring): the output and the next state."""
    coef = cfg.model
    estimate = uses_estimator(cfg.feedback)
    u, w = v
    ev = (v_star[0] - u, v_star[1] - w)
    g = v_star_dot
    tau_d_hat = state.tau_d_hat
    comp = compensation(coef, tau_d_hat) if estimate else (0.0, 0.0)
    if state.first:
        # The robot is taken to have been at rest (or at constant velocity) before t = 0.
        rho = (0.0, 0.0)
        ev_dot_prev = (g[0], g[1])
    else:
        a_meas = ((u - state.v_prev[0]) / dt, (w - state.v_prev[1]) / dt)
        rho = (a_meas[0] - state.a_prev[0], a_meas[1] - state.a_prev[1])
        ev_dot_prev = (state.v_star_dot_prev[0] - a_meas[0], state.v_star_dot_prev[1] - a_meas[1])
    integral = state.integral
    r = cfg.realisation
    first = state.first
    x_u = ChannelInput(first, dt, g[0], ev[0], ev_dot_prev[0], rho[0], comp[0], integral[0])
    x_w = ChannelInput(first, dt, g[1], ev[1], ev_dot_prev[1], rho[1], comp[1], integral[1])
    a_u, fb_u, s_u, mem_u = channel(r, cfg, 0, x_u, state.memory_u)
    a_w, fb_w, s_w, mem_w = channel(r, cfg, 1, x_w, state.memory_w)
    tau = torque_for(coef, u, w, a_u, a_w)
    tau_fb = e1_inverse(coef, fb_u, fb_w)
    tau_comp = (-tau_d_hat[0], -tau_d_hat[1]) if estimate else (0.0, 0.0)
    tau_eq = (tau[0] - tau_fb[0] - tau_comp[0], tau[1] - tau_fb[1] - tau_comp[1])
    if cfg.saturate:
        tau = (clip(tau[0], -cfg.tau_max, cfg.tau_max), clip(tau[1], -cfg.tau_max, cfg.tau_max))
    out = TorqueOutput(tau, tau_eq, tau_fb, tau_comp, (s_u, s_w), tau_d_hat)
    a_next = acceleration(coef, u, w, tau[0], tau[1])
    if estimate:
        tau_d_hat = estimate_step(coef, tau_d_hat, (s_u, s_w), estimator_gain(cfg.feedback), dt)
    integral = (integral[0] + dt * ev[0], integral[1] + dt * ev[1])
    return out, SlidingModeState(False, (u, w), (g[0], g[1]), a_next, mem_u, mem_w, integral,
                                 tau_d_hat)  # fmt: skip


class ComputedTorqueConfig(NamedTuple):
    """The computed-torque baseline: ``a = v*' + k_p e_v + k_i int(e_v)``, no estimator.

    Attributes:
        model: the controller's nominal model.
        kp: proportional gain per channel (1/s).
        ki: integral gain per channel (1/s^2).
        tau_max: torque saturation (N m), used when ``saturate``.
        saturate: clip the torques.
    """

    model: Coefficients
    kp: Pair
    ki: Pair
    tau_max: float
    saturate: bool


def computed_torque_step(
    cfg: ComputedTorqueConfig, integral: Pair, dt: float, v: Pair, v_star: Pair, v_star_dot: Pair
) -> tuple[TorqueOutput, Pair]:
    """The computed-torque baseline for one period: the output (``s`` reports ``e_v``) and
    the next ``int e_v``. A PI law on the velocity error with the nominal model's inverse
    dynamics ``tau = B^{-1} (M a + C v)``."""
    coef = cfg.model
    kp, ki = cfg.kp, cfg.ki
    ev = (v_star[0] - v[0], v_star[1] - v[1])
    fb = (kp[0] * ev[0] + ki[0] * integral[0], kp[1] * ev[1] + ki[1] * integral[1])
    tau = torque_for(coef, v[0], v[1], v_star_dot[0] + fb[0], v_star_dot[1] + fb[1])
    tau_fb = e1_inverse(coef, fb[0], fb[1])
    tau_eq = (tau[0] - tau_fb[0], tau[1] - tau_fb[1])
    if cfg.saturate:
        tau = (clip(tau[0], -cfg.tau_max, cfg.tau_max), clip(tau[1], -cfg.tau_max, cfg.tau_max))
    zero = (0.0, 0.0)
    return TorqueOutput(tau, tau_eq, tau_fb, zero, ev, zero), (
        integral[0] + dt * ev[0],
        integral[1] + dt * ev[1],
    )
