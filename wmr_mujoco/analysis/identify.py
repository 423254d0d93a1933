"""The plant's parameters from its logged motion and torques (``wmr identify``).

What plant does a recording show? Eq. 2 is linear in ``m``, ``I`` and ``c = m_c d``
(:mod:`wmr_mujoco.laws.identification` writes the regression once, beside the equation), so
a least-squares fit over the logged control periods estimates them, and optionally a
viscous damping of the wheel hinges and a constant torque bias of each wheel. Everything is
taken from the run's :class:`~wmr_mujoco.signals.Signals` and its scenario's known geometry
(``b``, ``r``, ``m_w``, ``I_w``), so the same function serves a log (``wmr identify``) and a
finished batch run (``wmr batch --identify``).

How, and why so (``docs/identify.md`` has the measurements):

- **Torques**: those the wheels received, ``tau_motor`` (the same as ``tau`` without
  motors), plus the logged disturbance ``tau_d``, which enters eq. 2 as ``B (tau + tau_d)``.
- **Accelerations**: the forward difference ``(v[k+1] - v[k]) / T`` over one control period
  ``T``, paired with ``v[k]`` and the torques held over that period. The torques of a
  sliding-mode controller change every period; any smoothing of ``v`` would smear those
  steps against torques that are not smeared alike. For MuJoCo at one physics step per
  control period the forward difference *is* the integrator's acceleration
  (:mod:`wmr_mujoco.analysis.compare`, question (a)); for the RK4 analytic plant it is the
  period's mean, ``O(T v'')`` from the start value.
- **Rolling only**: a period at whose start or end a driven wheel slips lengthwise by more
  than :data:`~wmr_mujoco.analysis.rolling.SLIP_THRESHOLD` breaks the rolling constraint
  that eq. 2 assumes (the start-up torque spins a wheel for tens of ms); it is left out.
- **Weights**: the force and moment lines (N, N m) are each divided by the RMS of their
  residual in a first, unweighted fit (two-step feasible weighted least squares).
- **Intervals**: 95 % from a Newey-West (Bartlett kernel) covariance of the scores summed
  over both lines of each period, with the Andrews (1991) AR(1) plug-in bandwidth
  (:mod:`~wmr_mujoco.analysis.hac`): the
  residuals are the plant's departures from eq. 2, strongly correlated from period to
  period, and ordinary least-squares intervals would be several times too narrow (both are
  reported: ``se`` and ``se_ols``). ``d`` by the delta method from ``c`` and ``m``.
- **Identifiable?** The condition number of the weighted regressor with unit-norm columns
  says whether the data excite every parameter (:data:`MAX_CONDITION`); a parameter is
  *identified* when its 95 % half-width is below its resolution (:data:`PARAMETERS`).
- **Model check**: ``c`` appears in both lines; fitted on each line alone, the two values
  differ by the part of the plant's motion eq. 2 does not hold. They are reported, and the
  interval of ``d`` is the hull of the joint one and the two lines' own: it holds the truth
  whenever one line is right (``docs/identify.md#method``).

Parameters not estimated are held at the values of the logged scenario's robot (``m``,
``I`` of eq. 2, ``d``); damping and bias at 0.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.analysis.hac import andrews_bandwidth, newey_west
from wmr_mujoco.analysis.rolling import SLIP_THRESHOLD, wheel_slip
from wmr_mujoco.laws.identification import THETA, centre_of_mass_offset, regressor, response
from wmr_mujoco.params import RobotParams

__all__ = [
    "DEFAULT_PARAMS",
    "MAX_CONDITION",
    "MIN_PERIODS",
    "PARAMETERS",
    "PLOT_METRICS",
    "Estimate",
    "Identification",
    "IdentifyError",
    "batch_entries",
    "identify",
    "parse_params",
    "parse_window",
    "quadrature_of",
]

Array = NDArray[np.float64]
Quadrature = Literal["left", "trapezoid"]

Z95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal distribution."""


@dataclass(frozen=True)
class Parameter:
    """One identifiable parameter.

    Attributes:
        name: its key in ``identify.json`` and the batch columns.
        unit: SI unit.
        doc: what it is.
        resolution: the 95 % half-width below which it counts as identified: a fraction
            of the estimate when ``relative``, else in ``unit``.
        relative: whether ``resolution`` is relative.
        token: the ``--params`` word that selects it.
        column: its unit for the batch columns (``identify_m_kg``).
    """

    name: str
    unit: str
    doc: str
    resolution: float
    relative: bool
    token: str
    column: str


PARAMETERS: tuple[Parameter, ...] = (
    Parameter("m", "kg", "total mass m = m_c + 2 m_w, payload included (eq. 2)", 0.02, True,
              "m", "kg"),
    Parameter("I", "kg m^2", "yaw inertia about P0, payload included (eq. 2)", 0.05, True,
              "I", "kgm2"),
    Parameter("d", "m", "P0 to the centre of mass off the axle, d = c / (m - 2 m_w)", 0.005,
              False, "d", "m"),
    Parameter("damping", "N m s/rad", "viscous damping of each wheel hinge", 0.01, False,
              "damping", "Nms"),
    Parameter("bias_right", "N m", "constant torque on the right wheel beyond the logged one",
              0.05, False, "bias", "Nm"),
    Parameter("bias_left", "N m", "constant torque on the left wheel beyond the logged one",
              0.05, False, "bias", "Nm"),
)  # fmt: skip
"""Every parameter ``wmr identify`` can estimate, in report order."""

SPECS: Mapping[str, Parameter] = {p.name: p for p in PARAMETERS}
TOKENS: tuple[str, ...] = tuple(dict.fromkeys(p.token for p in PARAMETERS))
DEFAULT_PARAMS: tuple[str, ...] = ("m", "I", "d")
"""What ``wmr identify`` and ``wmr batch --identify`` estimate by default."""

MAX_CONDITION = 1000.0
"""Condition number of the weighted regressor (unit-norm columns) above which the excitation
is called insufficient: a relative error of 1e-3 in the data may then move a parameter by
its whole size. The paper's runs measure 2-5, a run that never turns is singular."""

MIN_EXCITATION = 1e-3
"""A parameter whose change by its characteristic size (its scenario value; for ``d`` half
an axle) moves the fitted response by less than this fraction of its RMS, once the other
parameters have made up for it, is not excited by the data: it is not identifiable from
them, however narrow a statistical interval may come out."""

MIN_PERIODS = 100
"""Fewest rolling control periods a window must hold for any estimate (below, the report
says the window is too short for every parameter). Not a limit of the data, which in a
simulation determine the parameters within a few periods, but of the interval: the
residuals stay correlated over tens to hundreds of periods (the Newey-West bandwidth of
the paper's runs), which fewer periods cannot measure."""

PLOT_METRICS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("identify_condition_number", ("identify_condition_number",), "1"),
    ("identify_m_error_kg", ("identify_m_error_kg",), "kg"),
    ("identify_I_error_kgm2", ("identify_I_error_kgm2",), "kg m^2"),
    ("identify_d_error_m", ("identify_d_error_m",), "m"),
)
"""(name, columns, unit) of the batch figures ``wmr batch --identify`` adds, as
:data:`wmr_mujoco.sweep.report.PLOT_METRICS`."""


class IdentifyError(ValueError):
    """Input identification cannot use (a window outside the log, rows holding NaN, an
    unknown parameter): the message names it (exit code 2)."""


@dataclass(frozen=True)
class Estimate:
    """One identified parameter.

    Attributes:
        name, unit: see :class:`Parameter`.
        estimate: the least-squares value (NaN when the data do not determine it).
        low, high: its 95 % interval (HAC).
        se: its standard error (HAC); ``se_ols``: the ordinary least-squares one.
        truth: the logged true value, averaged over the window (None when the log lacks it).
        truth_range: the smallest and largest logged truth in the window.
        adaptive: the controller's own estimate at the window's end (``d_hat`` for ``d``).
        identified: the interval is finite and narrower than the resolution.
        note: why not, when not.
        by_line: for ``d``, its value from ``c`` fitted on each line of eq. 2 alone.
    """

    name: str
    unit: str
    estimate: float
    low: float
    high: float
    se: float
    se_ols: float
    truth: float | None
    truth_range: tuple[float, float] | None
    adaptive: float | None
    identified: bool
    note: str = ""
    by_line: dict[str, float] = field(default_factory=dict)

    @property
    def covered(self) -> bool | None:
        """Whether the interval holds the truth (None without a truth)."""
        if self.truth is None or not math.isfinite(self.low):
            return None
        return bool(self.low <= self.truth <= self.high)

    @property
    def error(self) -> float | None:
        """Estimate minus truth (None without a truth)."""
        return None if self.truth is None else self.estimate - self.truth

    def as_dict(self) -> dict[str, object]:
        return {
            "unit": self.unit,
            "estimate": self.estimate,
            "ci95": [self.low, self.high],
            "se": self.se,
            "se_ols": self.se_ols,
            "truth": self.truth,
            "truth_range": None if self.truth_range is None else list(self.truth_range),
            "error": self.error,
            "covered": self.covered,
            "adaptive": self.adaptive,
            "identified": self.identified,
            "note": self.note,
            **({"by_line": self.by_line} if self.by_line else {}),
        }


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found in a window of a run.

    Attributes:
        window: ``(t0, t1)`` (s) of the samples used.
        periods: rolling control periods used; ``slipping``: those left out.
        estimates: by parameter name (only the estimated ones), in :data:`PARAMETERS` order.
        held: the parameters held at known values (not estimated).
        condition_number: of the weighted regressor with unit-norm columns.
        excitation_sufficient: ``condition_number < MAX_CONDITION`` and enough periods.
        bandwidth: the Newey-West lag (control periods).
        residual_rms: ``[force (N), moment (N m)]`` residual RMS of the fit.
        response_rms: ``[force, moment]`` RMS of what was fitted.
        coriolis_check: ``c`` fitted on each line alone (kg m), when ``d`` is estimated.
        series: ``t``, measured and fitted responses, for the figures (not in the JSON).
    """

    window: tuple[float, float]
    periods: int
    slipping: int
    estimates: dict[str, Estimate]
    held: dict[str, float]
    condition_number: float
    excitation_sufficient: bool
    bandwidth: int
    residual_rms: tuple[float, float]
    response_rms: tuple[float, float]
    coriolis_check: dict[str, float] | None
    series: dict[str, Array] = field(default_factory=dict, repr=False, compare=False)

    def as_dict(self) -> dict[str, object]:
        """The content of ``identify.json`` below its header: parameters by name first."""
        return {
            **{name: est.as_dict() for name, est in self.estimates.items()},
            "window_s": list(self.window),
            "periods": self.periods,
            "slipping_periods": self.slipping,
            "held": self.held,
            "condition_number": self.condition_number,
            "excitation_sufficient": self.excitation_sufficient,
            "max_condition": MAX_CONDITION,
            "hac_bandwidth_periods": self.bandwidth,
            "residual_rms": list(self.residual_rms),
            "response_rms": list(self.response_rms),
            "coriolis_check_kg_m": self.coriolis_check,
        }


# --------------------------------------------------------------------------- parsing
def parse_params(text: str | None) -> tuple[str, ...]:
    """``--params m,I,d,damping,bias`` as parameter names (``bias`` is both wheels').

    Raises:
        IdentifyError: an unknown word or none at all.
    """
    if text is None:
        return DEFAULT_PARAMS
    words = [w.strip() for w in text.split(",") if w.strip()]
    if not words:
        raise IdentifyError(f"--params {text!r}: expected a list of {','.join(TOKENS)}")
    names: list[str] = []
    for w in words:
        if w not in TOKENS:
            raise IdentifyError(f"--params {text!r}: unknown parameter {w!r}; "
                                f"known: {','.join(TOKENS)}")  # fmt: skip
        names += [p.name for p in PARAMETERS if p.token == w]
    return tuple(p.name for p in PARAMETERS if p.name in names)


_WINDOW = re.compile(r"^\s*([^:]*):([^:]*)\s*$")


def parse_window(text: str | None) -> tuple[float | None, float | None]:
    """``--window T0:T1`` (s); either end may be left out (``10:``, ``:30``).

    Raises:
        IdentifyError: not of that form, or not numbers.
    """
    if text is None:
        return None, None
    m = _WINDOW.match(text)
    if m is None:
        raise IdentifyError(f"--window {text!r}: expected T0:T1 in seconds, e.g. 10:30")
    ends: list[float | None] = []
    for part in m.groups():
        part = part.strip()
        if not part:
            ends.append(None)
            continue
        try:
            value = float(part)
        except ValueError:
            raise IdentifyError(f"--window {text!r}: {part!r} is not a number of seconds") from None
        if not math.isfinite(value):
            raise IdentifyError(f"--window {text!r}: {part!r} is not a finite time")
        ends.append(value)
    return ends[0], ends[1]


def _window_rows(
    t: Array, control_dt: float, window: tuple[float | None, float | None]
) -> tuple[slice, tuple[float, float]]:
    """The rows ``k0 .. k1`` (inclusive) whose times lie in ``window``, checked against the log."""
    if len(t) < 2:
        raise IdentifyError(f"the log holds {len(t)} step(s); identification needs two or more")
    # The last row's period ends one control period after it: that is where the run ends.
    first, last = float(t[0]), float(t[-1]) + control_dt
    t0 = first if window[0] is None else window[0]
    t1 = last if window[1] is None else window[1]
    tol = 1e-6 * control_dt
    span = f"the log runs from {first:g} to {last:g} s"
    if t1 <= t0:
        what = "of zero length" if t1 == t0 else "ends before it starts"
        raise IdentifyError(f"--window {t0:g}:{t1:g}: the window is {what}; {span}")
    if t0 < first - tol or t1 > last + tol:
        raise IdentifyError(f"--window {t0:g}:{t1:g}: outside the log; {span}")
    k0 = int(np.searchsorted(t, t0 - tol, side="left"))
    # Row k1 ends the last period: the periods k0 .. k1 - 1 lie inside [t0, t1].
    k1 = int(np.searchsorted(t, t1 + tol, side="right")) - 1
    if t1 > float(t[-1]) + tol:
        k1 = len(t) - 1
    if k1 <= k0:
        raise IdentifyError(f"--window {t0:g}:{t1:g}: holds no whole control period "
                            f"(T = {control_dt:g} s); {span}")  # fmt: skip
    return slice(k0, k1 + 1), (float(t[k0]), float(t[k1]))


def quadrature_of(plant: str, substeps: int) -> Quadrature:
    """How a period's terms in ``v`` pair with its mean acceleration on ``plant`` stepped
    ``substeps`` physics steps a control period.

    ``left`` (their value at the period's start) for MuJoCo at one physics step per control
    period, whose integrator takes the step's acceleration there; ``trapezoid`` (the mean of
    start and end) for the RK4 analytic plant and for several physics steps a period, where
    the forward difference is the period's mean acceleration.
    """
    return "left" if plant == "mujoco" and substeps == 1 else "trapezoid"


# --------------------------------------------------------------------------- the fit
@dataclass(frozen=True)
class _Data:
    """The stacked lines of the window: regressor ``phi`` ``(n, 2, 6)``, response ``y``
    ``(n, 2)`` and the times ``t`` ``(n,)`` of the rolling periods."""

    phi: Array
    y: Array
    t: Array
    slipping: int


def _data(
    sig: Mapping[str, Array],
    robot: RobotParams,
    control_dt: float,
    rows: slice,
    quadrature: Quadrature,
) -> _Data:
    needed = ("t", "v", "tau", "tau_d", "wheel_speed")
    k0 = rows.start
    block = {name: np.asarray(sig[name][rows], dtype=float) for name in needed}
    tau = block["tau"]
    delivered = sig.get("tau_motor")
    if delivered is not None and np.all(np.isfinite(delivered[rows])):
        tau = np.asarray(delivered[rows], dtype=float)
    for name, values in block.items():
        bad = ~np.isfinite(values.reshape(len(values), -1)).all(axis=1)
        if bad.any():
            where = np.flatnonzero(bad)
            raise IdentifyError(
                f"signal {name!r} is not finite in {len(where)} row(s) of the window "
                f"(first at t = {block['t'][where[0]]:g} s, step {k0 + where[0]}); choose "
                "a --window without them"
            )
    v, total = block["v"], tau + block["tau_d"]
    slipping = np.max(np.abs(wheel_slip(block, robot)), axis=1) > SLIP_THRESHOLD
    rolling = ~(slipping[:-1] | slipping[1:])
    dv = np.diff(v, axis=0) / control_dt
    du, dw = dv[:, 0], dv[:, 1]
    phi_u, phi_w = regressor(robot.b, robot.r, v[:-1, 0], v[:-1, 1], du, dw)
    if quadrature == "trapezoid":  # the period's mean of the terms in v, not their start
        end_u, end_w = regressor(robot.b, robot.r, v[1:, 0], v[1:, 1], du, dw)
        phi_u, phi_w = 0.5 * (phi_u + end_u), 0.5 * (phi_w + end_w)
    y_u, y_w = response(robot.b, robot.r, robot.I_w, total[:-1, 0], total[:-1, 1], du, dw)
    phi = np.stack([phi_u, phi_w], axis=1)[rolling]
    y = np.stack([y_u, y_w], axis=1)[rolling]
    return _Data(phi, y, block["t"][:-1][rolling], int(np.sum(~rolling)))


def _design(
    data: _Data, names: Sequence[str], robot: RobotParams
) -> tuple[Array, Array, list[str], dict[str, float], Array]:
    """The columns of the estimated parameters and the response less the held ones.

    The unknowns are those of :data:`THETA` with ``c`` standing for ``d``; with ``d`` held
    and ``m`` estimated, ``c = (m - 2 m_w) d`` puts ``d`` times the ``c`` column into ``m``'s.
    """
    held_values = {"m": robot.m, "I": robot.I, "d": robot.d, "damping": 0.0,
                   "bias_right": 0.0, "bias_left": 0.0}  # fmt: skip
    held = {k: v for k, v in held_values.items() if k not in names}
    col = {name: data.phi[..., i] for i, name in enumerate(THETA)}
    y = data.y.copy()
    unknowns: list[str] = []
    cols: list[Array] = []
    for name in THETA:
        key = "d" if name == "c" else name
        if key in names:
            unknowns.append(name)
            cols.append(col[name])
    if "d" not in names:
        d = held["d"]
        if "m" in names:
            cols[unknowns.index("m")] = col["m"] + d * col["c"]
            y -= -2.0 * robot.m_w * d * col["c"]
        else:
            y -= (held["m"] - 2.0 * robot.m_w) * d * col["c"]
    for name in ("m", "I", "damping", "bias_right", "bias_left"):
        if name in held:
            y -= held[name] * col[name]
    x = np.stack(cols, axis=-1) if cols else np.empty((*y.shape, 0))
    return x, y, unknowns, held, _characteristic(data, robot, unknowns)


def _characteristic(data: _Data, robot: RobotParams, unknowns: Sequence[str]) -> Array:
    """Each unknown's characteristic size: the scenario's ``m`` and ``I``; ``c`` of a
    centre of mass half an axle ahead, ``(m - 2 m_w) b``; for damping, the damping that
    would take the whole torque at the run's wheel speeds; for a bias, the RMS torque."""
    y_u, y_w = data.y[:, 0], data.y[:, 1]
    tau_rms = 0.5 * robot.r * float(np.sqrt(np.mean(y_u**2 + (y_w / robot.b) ** 2))) or 1.0
    # The damping column of the force line is 2 u / r^2 = (omega_r + omega_l) / r.
    omega_rms = float(np.sqrt(np.mean((0.5 * robot.r * data.phi[:, 0, 3]) ** 2))) or 1.0
    size = {
        "m": robot.m,
        "I": robot.I,
        "c": (robot.m - 2.0 * robot.m_w) * robot.b,
        "damping": tau_rms / omega_rms,
        "bias_right": tau_rms,
        "bias_left": tau_rms,
    }
    return np.array([size[name] for name in unknowns])


@dataclass(frozen=True)
class _Fit:
    theta: Array
    cov: Array
    cov_ols: Array
    condition: float
    excitation: Array
    lag: int
    residual: Array
    singular: NDArray[np.bool_]


RESIDUAL_FLOOR = 1e-6
"""A line's residual RMS is taken as at least this fraction of the response's scale when
it weights the line: a line the run barely drives (the moment line of a run that never
turns, whose torques differ by rounding) is not made to dominate by its tiny residual."""


def _force_scale(y: Array, b: float) -> float:
    """The RMS of the response in force units (the moment line divided by ``b``), N."""
    scale = float(np.sqrt(np.mean(y[:, 0] ** 2 + (y[:, 1] / b) ** 2)))
    return scale if scale > 0 else 1.0


def _fit(x: Array, y: Array, chars: Array, b: float, force_scale: float | None = None) -> _Fit:
    """Weighted least squares of ``y (n, 2) ~ x (n, 2, p)`` with HAC and OLS covariances.

    ``chars`` ``(p,)`` are the parameters' characteristic sizes and ``b`` the half axle
    (m): the excitation measures (condition number, :func:`_excitation`) look at the
    response in force units (the moment line divided by ``b``) relative to its RMS, and at
    each parameter changed by its characteristic size; ``force_scale`` (default: of ``y``)
    is that RMS.
    """
    n, _, p = x.shape
    to_force = np.array([1.0, 1.0 / b])
    force_scale = force_scale or _force_scale(y, b)
    floor = RESIDUAL_FLOOR * force_scale / to_force
    weights = to_force / force_scale  # first both lines in force units, then
    for _ in range(2):  # each line divided by its residual RMS
        xw, yw = x * weights[None, :, None], y * weights[None, :]
        theta, *_ = np.linalg.lstsq(xw.reshape(-1, p), yw.reshape(-1), rcond=None)
        rms = np.sqrt(np.mean((y - np.einsum("nkp,p->nk", x, theta)) ** 2, axis=0))
        weights = 1.0 / np.maximum(rms, floor)
    xw, yw = x * weights[None, :, None], y * weights[None, :]
    a = xw.reshape(-1, p)
    norms = np.sqrt(np.sum(a**2, axis=0))
    safe = np.where(norms > 0, norms, 1.0)
    u_, s, vt = np.linalg.svd(a / safe, full_matrices=False)
    tiny = s <= 1e-12 * (s[0] if len(s) else 1.0)
    inv_s = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, s))
    theta = (vt.T @ (inv_s * (u_.T @ yw.reshape(-1)))) / safe
    e = yw - np.einsum("nkp,p->nk", xw, theta)
    # (A^T A)^+ in the parameters' own units.
    bread = (vt.T * inv_s**2) @ vt / np.outer(safe, safe)
    dof = max(1, 2 * n - p)
    cov_ols = bread * float(np.sum(e**2)) / dof
    scores = np.einsum("nkp,nk->np", xw, e)
    lag = andrews_bandwidth(scores)
    cov = bread @ newey_west(scores, lag) @ bread * (2 * n / dof)
    # A parameter with weight in a direction the data do not see is not determined.
    singular = norms == 0
    for k in np.flatnonzero(tiny):
        singular |= np.abs(vt[k]) > 1e-6
    phys = (x * (to_force / force_scale)[None, :, None] * chars).reshape(-1, p) / math.sqrt(n)
    condition, excitation = _excitation(phys)
    return _Fit(theta, cov, cov_ols, condition, excitation, lag,
                y - np.einsum("nkp,p->nk", x, theta), singular)  # fmt: skip


def _excitation(a: Array) -> tuple[float, Array]:
    """The condition number of the scaled regressor ``a`` and each parameter's excitation.

    A parameter's excitation is ``1 / sqrt([(a^T a)^-1]_jj)``: the RMS change of the
    response, relative to its RMS, that a change of the parameter by its characteristic
    size causes when the other parameters make up for it as well as they can (1 for a
    parameter that alone drives the response, 0 for one the data do not see).
    """
    _, s, vt = np.linalg.svd(a, full_matrices=False)
    if not len(s) or s[0] <= 0.0:
        return math.inf, np.zeros(a.shape[1])
    seen = s > 1e-15 * s[0]
    condition = float(s[0] / s[-1]) if seen.all() else math.inf
    blind = (np.abs(vt[~seen]) > 1e-9).any(axis=0)
    diag = np.sum((vt[seen] / s[seen, None]) ** 2, axis=0)
    return condition, np.where(blind, 0.0, 1.0 / np.sqrt(np.maximum(diag, 1e-300)))


LINES = ("force_line", "moment_line")


def _line_fits(
    x: Array, y: Array, chars: Array, b: float, unknowns: Sequence[str]
) -> dict[str, tuple[float, float]]:
    """``c`` fitted on each line of eq. 2 alone, ``{line: (c, se)}`` (kg m), for the lines
    whose own data excite ``c``: under eq. 2 both estimate the same ``c``."""
    out: dict[str, tuple[float, float]] = {}
    for line, name in enumerate(LINES):
        cols = [i for i in range(x.shape[2]) if np.any(x[:, line, i] != 0)]
        if unknowns.index("c") not in cols:
            continue
        xl, yl = np.zeros((*x.shape[:2], len(cols))), np.zeros_like(y)
        xl[:, line], yl[:, line] = x[:, line][:, cols], y[:, line]
        # Excited or not relative to the whole response: a line the run barely drives
        # (the moment line of a straight run) holds no c, however it fits its own rounding.
        fit = _fit(xl, yl, chars[cols], b, _force_scale(y, b))
        k = cols.index(unknowns.index("c"))
        if fit.excitation[k] >= MIN_EXCITATION and not fit.singular[k]:
            out[name] = (float(fit.theta[k]), math.sqrt(max(float(fit.cov[k, k]), 0.0)))
    return out


# --------------------------------------------------------------------------- the result
def _truth(sig: Mapping[str, Array], rows: slice) -> dict[str, tuple[float, float, float]]:
    """``{name: (mean, min, max)}`` of the logged truth (m, I, d) in the window."""
    truth = sig.get("truth")
    if truth is None:
        return {}
    block = np.asarray(truth[rows], dtype=float)
    if not np.all(np.isfinite(block)):
        return {}
    return {name: (float(np.mean(block[:, i])), float(np.min(block[:, i])),
                   float(np.max(block[:, i])))
            for i, name in enumerate(("m", "I", "d"))}  # fmt: skip


def _estimate(
    name: str,
    fit: _Fit,
    unknowns: list[str],
    held: Mapping[str, float],
    robot: RobotParams,
    truth: Mapping[str, tuple[float, float, float]],
    adaptive_d: float | None,
    lines: Mapping[str, tuple[float, float]],
) -> Estimate:
    """The estimate of one parameter from the fit: ``d`` by the delta method from ``c``,
    its interval the hull of the joint one and those of ``c`` fitted on each line alone."""
    index = {u: i for i, u in enumerate(unknowns)}
    grad = np.zeros(len(unknowns))
    if name == "d":
        m = float(fit.theta[index["m"]]) if "m" in index else held["m"]
        c = float(fit.theta[index["c"]])
        value = centre_of_mass_offset(c, m, robot.m_w)
        grad[index["c"]] = 1.0 / (m - 2.0 * robot.m_w)
        if "m" in index:
            grad[index["m"]] = -c / (m - 2.0 * robot.m_w) ** 2
        column = index["c"]
    else:
        column = index[name]
        value = float(fit.theta[column])
        grad[column] = 1.0
    involved = grad != 0
    if fit.singular[involved].any():
        value, v_hac, v_ols = math.nan, math.inf, math.inf
    else:
        v_hac, v_ols = float(grad @ fit.cov @ grad), float(grad @ fit.cov_ols @ grad)
    se, se_ols = math.sqrt(max(v_hac, 0.0)), math.sqrt(max(v_ols, 0.0))
    low, high = value - Z95 * se, value + Z95 * se
    by_line: dict[str, float] = {}
    if name == "d" and math.isfinite(se):
        m_c = 1.0 / grad[index["c"]]
        for line, (c_line, se_line) in lines.items():
            by_line[line] = c_line / m_c
            low = min(low, (c_line - Z95 * se_line) / m_c)
            high = max(high, (c_line + Z95 * se_line) / m_c)
    half = 0.5 * (high - low)
    spec = SPECS[name]
    resolution = spec.resolution * (abs(value) if spec.relative else 1.0)
    limit = f"{spec.resolution:.0%}" if spec.relative else f"{spec.resolution:g} {spec.unit}"
    excitation = float(fit.excitation[column])
    if not excitation >= MIN_EXCITATION:
        what = "the data do not excite it" if excitation < MIN_EXCITATION * 1e-3 else "weakly"
        reason = (f"not identifiable: {what} (excitation {excitation:.2g} < "
                  f"{MIN_EXCITATION:g}, condition number {fit.condition:.3g})")  # fmt: skip
        # Whatever the fit put there is rounding fitted to rounding: no estimate at all.
        value = low = high = math.nan
        se = se_ols = math.inf
        by_line = {}
    elif not math.isfinite(se):
        reason = "not identifiable: not determined by the data"
    elif half > resolution:
        reason = f"not identified: 95 % half-width {half:.3g} {spec.unit} exceeds {limit}"
    else:
        reason = ""
    tr = truth.get(name)
    if tr is None and truth and name in ("damping", "bias_right", "bias_left"):
        tr = (0.0, 0.0, 0.0)  # the plants have none: no hinge damping, no torque bias
    changes = ""
    if tr is not None and tr[2] - tr[1] > 1e-9 * max(1.0, abs(tr[0])):
        changes = f"the logged truth changes within the window ({tr[1]:.4g} to {tr[2]:.4g})"
    return Estimate(
        name, spec.unit, value, low, high, se, se_ols,
        None if tr is None else tr[0], None if tr is None else (tr[1], tr[2]),
        adaptive_d if name == "d" else None, not reason, "; ".join(filter(None, (reason, changes))),
        by_line,
    )  # fmt: skip


def identify(
    signals: Mapping[str, Array],
    robot: RobotParams,
    control_dt: float,
    *,
    params: Iterable[str] = DEFAULT_PARAMS,
    window: tuple[float | None, float | None] = (None, None),
    quadrature: Quadrature = "left",
) -> Identification:
    """Identify the plant of a run from its signals (module docstring).

    Args:
        signals: the run's signals (:class:`~wmr_mujoco.signals.Signals` or a mapping of the
            same arrays): ``t``, ``v``, ``tau``, ``tau_d``, ``wheel_speed``, and when present
            ``tau_motor``, ``truth`` and ``d_hat``.
        robot: the logged scenario's robot: its geometry ``b``, ``r``, ``m_w``, ``I_w`` is
            known, its ``m``, ``I``, ``d`` are held for the parameters not estimated.
        control_dt: the control period ``T`` (s) of the rows.
        params: names of :data:`PARAMETERS` to estimate.
        window: ``(t0, t1)`` in s, either ``None`` for the log's own end.
        quadrature: how the terms in ``v`` are taken over a period (:func:`quadrature_of`).

    Raises:
        IdentifyError: a window outside the log or of zero length, non-finite rows in it,
            an unknown parameter.
    """
    names = [p.name for p in PARAMETERS if p.name in set(params)]
    unknown = sorted(set(params) - set(SPECS))
    if unknown or not names:
        raise IdentifyError(f"parameters {unknown or list(params)}: expected some of "
                            f"{[p.name for p in PARAMETERS]}")  # fmt: skip
    t = np.asarray(signals["t"], dtype=float)
    rows, span = _window_rows(t, control_dt, window)
    data = _data(signals, robot, control_dt, rows, quadrature)
    x, y, unknowns, held, chars = _design(data, names, robot)
    truth = _truth(signals, rows)
    d_hat = signals.get("d_hat")
    adaptive_d = None
    if d_hat is not None and math.isfinite(float(d_hat[rows][-1])):
        adaptive_d = float(d_hat[rows][-1])
    n = len(data.t)
    if n < max(MIN_PERIODS, len(unknowns) + 1):
        return _too_short(names, held, truth, adaptive_d, span, n, data)
    fit = _fit(x, y, chars, robot.b)
    lines = _line_fits(x, y, chars, robot.b, unknowns) if "c" in unknowns else {}
    estimates = {name: _estimate(name, fit, unknowns, held, robot, truth, adaptive_d, lines)
                 for name in names}  # fmt: skip
    fitted = y - fit.residual
    return Identification(
        window=span,
        periods=n,
        slipping=data.slipping,
        estimates=estimates,
        held=held,
        condition_number=fit.condition,
        excitation_sufficient=fit.condition < MAX_CONDITION
        and all(e >= MIN_EXCITATION for e in fit.excitation),
        bandwidth=fit.lag,
        residual_rms=tuple(np.sqrt(np.mean(fit.residual**2, axis=0)).tolist()),
        response_rms=tuple(np.sqrt(np.mean(y**2, axis=0)).tolist()),
        coriolis_check={line: c for line, (c, _) in lines.items()} or None,
        series={"t": data.t, "measured": y, "fitted": fitted},
    )


def _too_short(
    names: Sequence[str],
    held: dict[str, float],
    truth: Mapping[str, tuple[float, float, float]],
    adaptive_d: float | None,
    span: tuple[float, float],
    n: int,
    data: _Data,
) -> Identification:
    note = (f"window too short: {n} rolling control period(s), at least {MIN_PERIODS} "
            "needed")  # fmt: skip
    nan = math.nan
    estimates = {}
    for name in names:
        tr = truth.get(name)
        estimates[name] = Estimate(name, SPECS[name].unit, nan, nan, nan, math.inf, math.inf,
                                   None if tr is None else tr[0],
                                   None if tr is None else (tr[1], tr[2]),
                                   adaptive_d if name == "d" else None, False, note)  # fmt: skip
    return Identification(span, n, data.slipping, estimates, held, math.inf, False, 0,
                          (nan, nan), (nan, nan), None,
                          {"t": data.t, "measured": data.y, "fitted": data.y * nan})  # fmt: skip


# --------------------------------------------------------------------------- batch rows
def batch_entries(
    signals: Mapping[str, Array] | None,
    robot: RobotParams,
    control_dt: float,
    *,
    params: Iterable[str] = DEFAULT_PARAMS,
    quadrature: Quadrature = "left",
) -> dict[str, object]:
    """The summary entries ``wmr batch --identify`` adds to a finished run's row: per
    estimated parameter ``identify_<name>_<unit>`` (estimate), ``..._ci95_<unit>`` (95 %
    half-width), ``..._error_<unit>`` (estimate minus truth), ``identify_<name>_covered``
    and ``identify_<name>_identified`` (0/1); and ``identify_condition_number``. Nothing for
    a run without signals or with fewer than two steps; a run whose rows cannot be used
    (NaN) gets ``identify_error``."""
    if signals is None or len(signals["t"]) < 2:
        return {}
    try:
        ident = identify(signals, robot, control_dt, params=params, quadrature=quadrature)
    except IdentifyError as exc:
        return {"identify_error": str(exc)}
    out: dict[str, Any] = {"identify_condition_number": ident.condition_number}
    for name, est in ident.estimates.items():
        unit = SPECS[name].column
        out[f"identify_{name}_{unit}"] = est.estimate
        out[f"identify_{name}_ci95_{unit}"] = Z95 * est.se
        out[f"identify_{name}_error_{unit}"] = est.error
        out[f"identify_{name}_covered"] = est.covered
        out[f"identify_{name}_identified"] = est.identified
    return out
