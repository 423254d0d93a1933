"""The paper's three claims about its simulations, measured and judged by stated rules.

Each claim is measured on a :class:`CaseRun` (a run's signals and summary) by a function,
and judged by a verdict function applying a rule stated here in words (:data:`RULE_1`-
:data:`RULE_3`) to the MuJoCo runs; ``wmr reproduce`` (:mod:`.report`) prints the rules with
the measurements, and ``wmr tune`` re-judges them for tuned gains.

1. Tracking errors converge to zero (:func:`claim_tracking`, :func:`verdict_tracking`).
2. The estimated disturbance is almost equal to the actual one (:func:`claim_estimate`,
   :func:`verdict_estimate`).
3. The torques of case ii resemble those of case i (:func:`claim_torques`,
   :func:`verdict_torques`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.laws.scalar import wrap_angle

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Case:
    """One simulated case of the paper.

    Attributes:
        label: short name used in file names and tables.
        scenario: bundled scenario name.
        sets: dotted-key overrides (plant parameters of a case ii corner).
        title: what the case is, for the report.
    """

    label: str
    scenario: str
    sets: Mapping[str, float] = field(default_factory=dict)
    title: str = ""


def _corner(m_c: float, I_c: float) -> Case:
    return Case(
        f"ii-m{m_c:g}-I{I_c:g}",
        "paper-uncertain",
        {"robot.m_c": m_c, "robot.I_c": I_c},
        f"case ii, plant m_c = {m_c:g} kg, I_c = {I_c:g} kg m^2",
    )


CASES: tuple[Case, ...] = (
    Case("i", "paper-disturbance", {}, "case i, nominal plant (m_c = 30 kg, I_c = 15.625 kg m^2)"),
    _corner(15.0, 5.625),
    _corner(15.0, 25.625),
    _corner(45.0, 5.625),
    _corner(45.0, 25.625),
)
"""Case i and the four corners of case ii (controller nominal 30 kg, 15.625 kg m^2)."""

# Settling windows: "first" and "last" 10 s as in the last10s metrics of the summary
# (docs/interfaces.md#summary-metrics).
WINDOW = 10.0
# Start-up transient excluded from the torque comparison (s): the t = 0 spike of the
# algebraic loop (docs/modelling.md#eq-22-realisation) and the MuJoCo wheel spin that
# follows it (docs/mujoco.md#start-up-wheel-spin).
SKIP = 1.0


@dataclass
class CaseRun:
    """One run of a case: what the claims are measured on (signals as arrays by name)."""

    case: Case
    plant: str
    out_dir: Path
    summary: dict[str, Any]
    signals: dict[str, Array]
    figures: list[Path]
    omega: tuple[float, float]
    d: float


# --------------------------------------------------------------------------- analysis
def disturbance_omega(terms: Sequence[Mapping[str, Any]]) -> tuple[float, float]:
    """The angular frequency (rad/s) per wheel at which claim 2 is measured: that of the
    last sinusoid among a scenario's disturbance ``terms`` (3 rad/s, the paper's, if none)."""
    omega = (3.0, 3.0)
    for term in terms:
        if term["kind"] == "sinusoid":
            omega = (float(term["omega"][0]), float(term["omega"][1]))
    return omega


def fit_sinusoid(t: Array, y: Array, omega: float) -> tuple[float, float, float]:
    """Least-squares ``y ~ A sin(omega t + phi) + c``: returns ``(A, phi, c)``.

    Args:
        t: ``(n,)`` times (s).
        y: ``(n,)`` samples.
        omega: angular frequency (rad/s).

    Returns:
        Amplitude ``A >= 0`` (units of ``y``), phase ``phi`` (rad, in ``(-pi, pi]``),
        offset ``c``.
    """
    X = np.stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t)], axis=1)
    (a, b, c), *_ = np.linalg.lstsq(X, y, rcond=None)
    return float(math.hypot(a, b)), float(math.atan2(b, a)), float(c)


def _rms(x: Array) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan


def position_error(sig: Mapping[str, Array]) -> Array:
    """Distance between Pc and the reference point, ``(n,)`` (m)."""
    return np.asarray(np.hypot(*(sig["pose"][:, :2] - sig["q_r"][:, :2]).T))


def _window(t: Array, lo: float, hi: float) -> NDArray[np.bool_]:
    return np.asarray((t >= lo - 1e-9) & (t < hi - 1e-9), dtype=bool)


def claim_tracking(run: CaseRun, duration: float) -> dict[str, object]:
    """Tracking errors: first vs last 10 s, trend of the last window, 3 rad/s share."""
    sig = run.signals
    t = sig["t"]
    pos = position_error(sig)
    last = _window(t, duration - WINDOW, duration + 1.0)
    first = _window(t, 0.0, WINDOW)
    # Trend: the last 10 s against the 10 s before (one period of the reference path);
    # with less than 20 s, the last 5 s against the 5 s before.
    span = WINDOW if duration >= 2 * WINDOW else duration / 4.0
    tail = _window(t, duration - span, duration + 1.0)
    before = _window(t, duration - 2 * span, duration - span)
    e = sig["e"]
    omega = run.omega[0]
    share, amp_last, amp_before = [], [], []
    previous = _window(t, duration - 2 * WINDOW, duration - WINDOW)
    for i in range(3):
        y = e[last, i]
        amp, _, _ = fit_sinusoid(t[last], y, omega)
        var = float(np.var(y))
        share.append(0.5 * amp**2 / var if var > 0 else math.nan)
        amp_last.append(amp)
        if duration >= 2 * WINDOW:
            amp_before.append(fit_sinusoid(t[previous], e[previous, i], omega)[0])
    n_windows = int(duration // WINDOW + 1e-9)
    return {
        "window_rms_m": [
            _rms(pos[_window(t, i * WINDOW, (i + 1) * WINDOW)]) for i in range(n_windows)
        ],
        "e_amplitude_at_omega_last10s": amp_last,
        "e_amplitude_at_omega_previous10s": amp_before or None,
        "position_rms_first10s_m": _rms(pos[first]),
        "position_rms_last10s_m": _rms(pos[last]),
        "position_max_last10s_m": float(np.max(pos[last])),
        "ratio_last_to_first": _rms(pos[last]) / _rms(pos[first]),
        "trend_window_s": span,
        "trend_ratio": _rms(pos[tail]) / _rms(pos[before]),
        "e_rms_last10s": [_rms(e[last, i]) for i in range(3)],
        "e_mean_last10s": [float(np.mean(e[last, i])) for i in range(3)],
        "e_variance_share_at_omega": share,
        "omega_rad_s": omega,
    }


def claim_estimate(run: CaseRun, duration: float) -> dict[str, Any]:
    """Estimate vs disturbance over the last 10 s: error RMS, gain and lag at omega."""
    sig = run.signals
    t = sig["t"]
    last = _window(t, duration - WINDOW, duration + 1.0)
    out: dict[str, Any] = {"relative_error_rms": [], "gain": [], "lag_rad": [], "offset_Nm": []}
    for j in range(2):
        td, th = sig["tau_d"][last, j], sig["tau_d_hat"][last, j]
        a_true, p_true, _ = fit_sinusoid(t[last], td, run.omega[j])
        a_hat, p_hat, c_hat = fit_sinusoid(t[last], th, run.omega[j])
        out["relative_error_rms"].append(_rms(td - th) / _rms(td))
        out["gain"].append(a_hat / a_true)
        out["lag_rad"].append(wrap_angle(p_true - p_hat))  # > 0: the estimate lags
        out["offset_Nm"].append(c_hat)
    return out


def claim_torques(
    runs: Sequence[CaseRun], plant: str, *, base_label: str = "i"
) -> dict[str, object]:
    """Torques of each case ii corner against case i (t >= SKIP), total and net of tau_d.

    ``base_label`` names the run that plays case i's part (``wmr tune``: the first plant of
    its set); the ``case_i_...`` entries describe that run.
    """
    mine = [r for r in runs if r.plant == plant]
    base = next(r for r in mine if r.case.label == base_label)
    out: dict[str, Any] = {}
    tb = base.signals["t"]
    for r in mine:
        if r is base:
            continue
        n = min(len(tb), len(r.signals["t"]))
        keep = tb[:n] >= SKIP
        entry: dict[str, list[float]] = {
            "correlation": [],
            "relative_rms_difference": [],
            "net_correlation": [],
            "net_relative_rms_difference": [],
        }
        for j in range(2):
            a = base.signals["tau"][:n][keep, j]
            b = r.signals["tau"][:n][keep, j]
            entry["correlation"].append(float(np.corrcoef(a, b)[0, 1]))
            entry["relative_rms_difference"].append(_rms(b - a) / _rms(a))
            # The part of the torque that is not cancelling the (shared) disturbance.
            na = a + base.signals["tau_d"][:n][keep, j]
            nb = b + r.signals["tau_d"][:n][keep, j]
            entry["net_correlation"].append(float(np.corrcoef(na, nb)[0, 1]))
            entry["net_relative_rms_difference"].append(_rms(nb - na) / _rms(na))
        out[r.case.label] = entry
    # How much of case i's torque is just -tau_d.
    keep = tb >= SKIP
    tau, tau_d = base.signals["tau"][keep], base.signals["tau_d"][keep]
    out["case_i_correlation_with_minus_tau_d"] = [
        float(np.corrcoef(tau[:, j], -tau_d[:, j])[0, 1]) for j in range(2)
    ]
    out["case_i_net_rms_over_total_rms"] = [
        _rms(tau[:, j] + tau_d[:, j]) / _rms(tau[:, j]) for j in range(2)
    ]
    return out


def cancellation(run: CaseRun) -> dict[str, list[float]]:
    """Which part of the control law cancels tau_d (t >= SKIP), per wheel.

    For each part P of ``tau = tau_eq + tau_fb + tau_comp`` (eqs. 15, 21, 20), the
    projection ``<P, -tau_d> / <tau_d, tau_d>``: 1 means P alone cancels the disturbance.
    """
    sig = run.signals
    keep = sig["t"] >= SKIP
    td = sig["tau_d"][keep]
    norm = np.sum(td**2, axis=0)
    return {
        name: (np.sum(sig[name][keep] * -td, axis=0) / norm).tolist()
        for name in ("tau_eq", "tau_fb", "tau_comp", "tau")
    }


def d_hat_summary(run: CaseRun, duration: float) -> dict[str, float]:
    sig = run.signals
    last = _window(sig["t"], duration - WINDOW, duration + 1.0)
    dh = sig["d_hat"]
    return {
        "d_m": run.d,
        "final_m": float(dh[-1]),
        "min_last10s_m": float(np.min(dh[last])),
        "max_last10s_m": float(np.max(dh[last])),
        "change_last10s_m": float(dh[-1] - dh[last][0]),
    }


# --------------------------------------------------------------------------- verdicts
# The rules are stated here, printed in the report and applied to the MuJoCo runs (the
# analytic runs are shown alongside).
RULE_1 = (
    "supported if, on every MuJoCo run, the last-10 s position error RMS is below 1 mm and "
    "still falling (trend ratio < 0.7); partly if it fell at least tenfold from the first "
    "10 s without meeting that (small and bounded, convergence to zero not shown); "
    "otherwise not supported"
)
RULE_2 = (
    "supported if, on every MuJoCo run and wheel, the last-10 s error RMS is below 10% of the "
    "tau_d RMS, the gain at omega within 10% of 1 and the lag below 0.1 rad; partly if "
    "the error RMS is below 50% of the tau_d RMS; otherwise not supported"
)
RULE_3 = (
    "supported if, for every corner and wheel on MuJoCo, the correlation with case i is above 0.95 "
    "and the RMS difference below 20% of case i's RMS; partly if the correlation is "
    "above 0.8; otherwise not supported"
)


def verdict_tracking(c: Sequence[Mapping[str, Any]]) -> str:
    """RULE_1 over the given runs (the MuJoCo ones in the report)."""
    if all(x["position_rms_last10s_m"] < 1e-3 and x["trend_ratio"] < 0.7 for x in c):
        return "supported"
    if all(x["ratio_last_to_first"] < 0.1 for x in c):
        return "partly supported"
    return "not supported"


def verdict_estimate(c: Sequence[Mapping[str, Any]]) -> str:
    """RULE_2 over the given runs (the MuJoCo ones in the report)."""
    if all(
        max(x["relative_error_rms"]) < 0.1
        and max(abs(g - 1) for g in x["gain"]) < 0.1
        and max(abs(p) for p in x["lag_rad"]) < 0.1
        for x in c
    ):
        return "supported"
    if all(max(x["relative_error_rms"]) < 0.5 for x in c):
        return "partly supported"
    return "not supported"


def verdict_torques(c: Mapping[str, Any]) -> str:
    corners = [v for k, v in c.items() if not k.startswith("case_i")]
    if all(
        min(v["correlation"]) > 0.95 and max(v["relative_rms_difference"]) < 0.2 for v in corners
    ):
        return "supported"
    if all(min(v["correlation"]) > 0.8 for v in corners):
        return "partly supported"
    return "not supported"
