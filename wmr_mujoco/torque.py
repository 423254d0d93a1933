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

All arithmetic is on floats (see :class:`wmr_mujoco.dynamics.ScalarModel`), or, with
``ops=ARRAY_OPS``, unchanged on numpy arrays of shape ``(B,)`` holding one entry per robot
of a batch advanced in lockstep (:mod:`wmr_mujoco.lockstep`; :mod:`wmr_mujoco.kinematic`
explains the :class:`~wmr_mujoco.kinematic.Ops` namespaces).
"""

from __future__ import annotations

from typing import Literal, NamedTuple, get_args

from wmr_mujoco.dynamics import ScalarModel
from wmr_mujoco.kinematic import SCALAR_OPS, Ops

Realisation = Literal["implicit", "drop", "naive", "filtered"]
REALISATIONS: tuple[Realisation, ...] = get_args(Realisation)
Feedback = Literal["linear", "sign", "boundary"]
FEEDBACKS: tuple[Feedback, ...] = get_args(Feedback)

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
        self.reset()

    def reset(self) -> None:
        """Zero the adaptive state: ``int e_v``, ``tau_d_hat`` (to ``tau_d_hat0``), memories."""
        self.tau_d_hat: list[float] = list(self.tau_d_hat0)
        self.integral: list[float] = [0.0, 0.0]  # int e_v, eq. 12
        self._first = True
        self._v_prev = (0.0, 0.0)
        self._g_prev = (0.0, 0.0)  # v*' of the previous step
        self._a_cmd_prev = (0.0, 0.0)
        self._ev_prev = [0.0, 0.0]
        self._ev_dot_prev = [0.0, 0.0]
        self._filt1 = [0.0, 0.0]
        self._filt2 = [0.0, 0.0]

    def adaptive_state(self) -> dict[str, list[float]]:
        """The explicit, inspectable adaptive state."""
        return {"tau_d_hat": list(self.tau_d_hat), "integral_e_v": list(self.integral)}

    def step(self, dt: float, v: Pair, v_star: Pair, v_star_dot: Pair) -> TorqueOutput:
        """Torques for one control period of ``dt`` seconds given ``v``, ``v*`` and ``v*'``."""
        nom = self.nominal
        u, w = v
        ev = (v_star[0] - u, v_star[1] - w)
        g = v_star_dot
        comp = (
            nom.e1(-self.tau_d_hat[0], -self.tau_d_hat[1])
            if self.estimate_disturbance
            else (
                0.0,
                0.0,
            )
        )
        if self._first:
            # The robot is taken to have been at rest (or at constant velocity) before t = 0.
            a_meas = (0.0, 0.0)
            rho = (0.0, 0.0)
            ev_dot_prev = (g[0], g[1])
        else:
            a_meas = ((u - self._v_prev[0]) / dt, (w - self._v_prev[1]) / dt)
            rho = (a_meas[0] - self._a_cmd_prev[0], a_meas[1] - self._a_cmd_prev[1])
            ev_dot_prev = (self._g_prev[0] - a_meas[0], self._g_prev[1] - a_meas[1])

        a_cmd = [0.0, 0.0]
        fb = [0.0, 0.0]
        s = [0.0, 0.0]
        for j in range(2):
            lam = self.lam[j]
            integral = self.integral[j]
            if self.realisation in ("implicit", "drop"):
                c = 1.0 / (2.0 * lam * dt) if self.realisation == "implicit" else 0.0
                rhs = g[j] + c * (g[j] - ev_dot_prev[j]) + 0.5 * lam * ev[j] + comp[j] + rho[j]
                s0 = g[j] + 2.0 * lam * ev[j] + lam * lam * integral
                if self.feedback == "linear":
                    k = self.K[j]
                    a = (rhs + k * s0) / (1.0 + c + k)
                    s[j] = s0 - a
                    fb[j] = k * s[j]
                else:
                    s[j] = s0 - rhs / (1.0 + c)
                    fb[j] = self._switch(j, s[j])
                    a = (rhs + fb[j]) / (1.0 + c)
                a_eq = g[j] + c * (g[j] - a - ev_dot_prev[j]) + 0.5 * lam * ev[j]
            else:
                if self.realisation == "naive":
                    ev_dot = 0.0 if self._first else (ev[j] - self._ev_prev[j]) / dt
                    ev_ddot = 0.0 if self._first else (ev_dot - self._ev_dot_prev[j]) / dt
                    self._ev_prev[j] = ev[j]
                    self._ev_dot_prev[j] = ev_dot
                else:  # filtered: two cascaded dirty derivatives
                    wf = self.filter_bandwidth
                    if self._first:
                        self._filt1[j] = ev[j]
                    ev_dot = wf * (ev[j] - self._filt1[j])
                    ev_ddot = wf * (ev_dot - self._filt2[j])
                    self._filt1[j] = self._filt1[j] + dt * ev_dot
                    self._filt2[j] = self._filt2[j] + dt * ev_ddot
                s[j] = ev_dot + 2.0 * lam * ev[j] + lam * lam * integral
                fb[j] = self.K[j] * s[j] if self.feedback == "linear" else self._switch(j, s[j])
                a_eq = g[j] + ev_ddot / (2.0 * lam) + 0.5 * lam * ev[j]
            a_cmd[j] = a_eq + fb[j] + comp[j]

        tau = nom.torque(u, w, a_cmd[0], a_cmd[1])
        tau_fb = nom.torque_of_acceleration(fb[0], fb[1])
        tau_comp = (
            (-self.tau_d_hat[0], -self.tau_d_hat[1]) if self.estimate_disturbance else (0.0, 0.0)
        )
        tau_eq = (tau[0] - tau_fb[0] - tau_comp[0], tau[1] - tau_fb[1] - tau_comp[1])
        if self.tau_max is not None:
            tm, clip = self.tau_max, self.ops.clip
            tau = (clip(tau[0], -tm, tm), clip(tau[1], -tm, tm))
        out = TorqueOutput(
            tau, tau_eq, tau_fb, tau_comp, (s[0], s[1]), (self.tau_d_hat[0], self.tau_d_hat[1])
        )

        # Memories for the next period.
        self._a_cmd_prev = nom.acceleration(u, w, tau[0], tau[1])
        self._v_prev = (u, w)
        self._g_prev = (g[0], g[1])
        self._first = False
        if self.estimate_disturbance:
            # Eq. 23, explicit Euler. (Not ``-=``: arrays would be updated in place.)
            e1ts = nom.e1_transpose(s[0], s[1])
            self.tau_d_hat[0] = self.tau_d_hat[0] - dt * e1ts[0] / self.K_d[0]
            self.tau_d_hat[1] = self.tau_d_hat[1] - dt * e1ts[1] / self.K_d[1]
        self.integral[0] = self.integral[0] + dt * ev[0]
        self.integral[1] = self.integral[1] + dt * ev[1]
        return out

    def _switch(self, j: int, s: float) -> float:
        if self.feedback == "sign":
            return self.k_s[j] * self.ops.sign(s)  # eq. 18
        return self.k_s[j] * self.ops.sat(s / self.boundary_layer[j])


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
        self.reset()

    def reset(self) -> None:
        self.integral = [0.0, 0.0]

    def adaptive_state(self) -> dict[str, list[float]]:
        return {"integral_e_v": list(self.integral)}

    def step(self, dt: float, v: Pair, v_star: Pair, v_star_dot: Pair) -> TorqueOutput:
        ev = (v_star[0] - v[0], v_star[1] - v[1])
        fb = (
            self.kp[0] * ev[0] + self.ki[0] * self.integral[0],
            self.kp[1] * ev[1] + self.ki[1] * self.integral[1],
        )
        a_cmd = (v_star_dot[0] + fb[0], v_star_dot[1] + fb[1])
        tau = self.nominal.torque(v[0], v[1], *a_cmd)
        tau_fb = self.nominal.torque_of_acceleration(*fb)
        tau_eq = (tau[0] - tau_fb[0], tau[1] - tau_fb[1])
        if self.tau_max is not None:
            tm, clip = self.tau_max, self.ops.clip
            tau = (clip(tau[0], -tm, tm), clip(tau[1], -tm, tm))
        self.integral[0] = self.integral[0] + dt * ev[0]
        self.integral[1] = self.integral[1] + dt * ev[1]
        return TorqueOutput(tau, tau_eq, tau_fb, (0.0, 0.0), ev, (0.0, 0.0))
