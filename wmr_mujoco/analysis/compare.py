"""Compare a logged run with the three analytic models (``wmr compare RUN.mcap --out DIR``).

Everything is taken from the log alone: the plant's parameters and the rest of the
scenario come from the resolved scenario TOML in the log's ``scenario`` metadata record
(the ``robot`` record must agree with it), never from the current defaults, so a log of
a heavier robot is judged against that robot.

Three questions, for each dynamic model of ``docs/errata.md#inertia-matrix``
(``printed``, ``physical``, ``physical_wheels``):

(a) **One-step residual of eq. 2.** The measured acceleration is the forward difference
    ``(v[k+1] - v[k]) / T`` over one control period ``T`` (the torque is held over exactly
    that period); the prediction is eq. 2, ``v' = M^{-1} (B (tau + tau_d) - C(v) v)``, at the
    logged ``v[k]``, ``tau[k]``, ``tau_d[k]``. MuJoCo's ``implicitfast`` integrator is a
    one-step method with forces at the start of the step, so for a MuJoCo log at one physics
    step per control period the forward difference *is* that step's acceleration; for the
    RK4 analytic plant it is the mean over the period and differs from eq. 2 at the start
    by ``O(T |v''| / 2)`` (about 0.7% normalised at T = 2 ms on the paper scenario).
    Reported per channel ``(u', w')``: RMS, max, and the RMS normalised by the RMS of the
    measured acceleration.
    Statistics are given over all steps and over the *rolling* steps only: a step where a
    driven wheel slips lengthwise (``|r omega - (u +- b w)| > SLIP_THRESHOLD``, from the
    logged wheel speeds) violates the rolling constraint that all three models assume;
    with the paper's gains the start-up torque spins a wheel for a few tens of ms.
(b) **Open-loop drift.** From the logged state at the start of each window (windows of
    ``windows`` seconds tiling the log), each model is integrated with RK4 at the physics
    step, the logged torques held per control step and ``tau_d`` per physics step (the
    logged value when the control and physics steps coincide, else the scenario's
    disturbance re-evaluated). Reported: position (of Pc), heading and velocity errors at
    the window end, statistics over the windows.
(c) **Closed loop.** The logged scenario re-run on the analytic plant with that model
    (``sim.analytic_model``) against the logged trajectory: RMS and max distance between the
    two Pc paths at equal times, and the difference of the summary metrics (analytic minus
    logged).

(d) **Model validity** (the picture to look at before trusting the equations on a run of
    the physics beyond the paper, ``docs/physics.md#validity``): the plant's own analytic
    model (``sim.analytic_model``, with the payload's mass until its release) predicts each
    window of :data:`VALIDITY_WINDOW_S` open loop from the logged state; the first window
    whose prediction misses the logged Pc by more than :data:`VALIDITY_THRESHOLD_M` is when
    the analytic prediction starts to drift, and the fraction of such windows how often it
    does. Beside it, when the closed-loop analytic run first departs from the log by
    :data:`CLOSED_LOOP_THRESHOLDS_M`, and the intervals in which a wheel slipped.

The torques fed to the analytic models are those the wheels received: the motors'
``tau_motor`` when the log has it (the same as ``tau`` without motors), and a payload's mass
is part of the plant until its release (:func:`wmr_mujoco.plant.analytic.payload_coefficients`).

Plus eqs. 16-17: ``delta = Delta E1 (tau + tau_d)`` with ``Delta E1 = E1(plant) - E1(nominal)``
in the controller's dynamic model, and the lumped uncertainty the controller actually
faces, ``v'_measured - E1(nominal) (tau + tau_d)`` (it also holds the Coriolis term and any
model-structure error the eq. 16 form leaves out).

Outputs: ``DIR/compare.json`` (structure in :func:`compare_log`), ``DIR/residual_<model>.png``,
``DIR/drift.png``, ``DIR/closed_loop.png``, ``DIR/validity.png``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from wmr_mujoco.analysis.figures import stacked_figure
from wmr_mujoco.analysis.rolling import SLIP_THRESHOLD, wheel_slip
from wmr_mujoco.config import Scenario, ScenarioError, from_table, reference_for
from wmr_mujoco.laws.dynamics import Coefficients, acceleration, e1
from wmr_mujoco.laws.dynamics import uncertainty as eq17_uncertainty
from wmr_mujoco.laws.scalar import wrap_angle
from wmr_mujoco.model.payload import Payload
from wmr_mujoco.names import DYNAMIC_MODELS, DynamicModel
from wmr_mujoco.outputs import save_figure, write_json
from wmr_mujoco.params import FIELDS, RobotParams
from wmr_mujoco.plant.analytic import integrate, payload_coefficients
from wmr_mujoco.recording import Log, LogError, load
from wmr_mujoco.runner import build_disturbance, events_of
from wmr_mujoco.runner import run as run_scenario
from wmr_mujoco.signals import Signals
from wmr_mujoco.sim.kernel import fast
from wmr_mujoco.sim.metrics import RunMetrics, accumulate
from wmr_mujoco.sim.summary import RunSummary, showing

__all__ = [
    "SLIP_THRESHOLD",
    "SUMMARY_METRICS",
    "LoggedRun",
    "closed_loop",
    "compare_log",
    "logged_run",
    "one_step_residual",
    "open_loop_drift",
    "uncertainty",
    "validity",
    "wheel_slip",
]

Array = NDArray[np.float64]

VALIDITY_WINDOW_S = 1.0
"""Length (s) of the open-loop windows of the validity report."""

VALIDITY_THRESHOLD_M = 0.005
"""A 1 s open-loop prediction that misses the logged Pc by more than 5 mm has drifted: on
the flat floor the ``physical_wheels`` model misses by about 0.2 mm per second of the paper's
motion (``docs/mujoco.md``), 25 times less."""

CLOSED_LOOP_THRESHOLDS_M: tuple[float, ...] = (0.01, 0.1)
"""Distances (m) between the logged and the closed-loop analytic Pc whose first crossing
the validity report gives."""

MAX_INTERVALS = 50
"""Most slipping intervals listed in the validity report."""

SUMMARY_METRICS: tuple[str, ...] = tuple(m.name for m in showing("compare"))
"""Summary metrics (those that show in ``compare``, :mod:`wmr_mujoco.sim.summary`) whose
closed-loop difference is reported."""

_DPI = 120
_COLOURS: dict[str, str] = {
    "printed": "tab:red",
    "physical": "tab:orange",
    "physical_wheels": "tab:green",
}


def elementwise(law: Callable[..., tuple[float, float]], *args: Any) -> Array:
    """A pair-valued law of plain arithmetic (eq. 2, 3 or 17) on arrays of samples:
    ``(n, 2)``. The laws are written for floats; their arithmetic broadcasts unchanged."""
    return np.stack(cast(Any, law)(*args), axis=1)


# --------------------------------------------------------------------------- the log
@dataclass(frozen=True)
class LoggedRun:
    """A log with the scenario it was run from, as :func:`compare_log` needs it.

    Attributes:
        path: the ``.mcap`` file.
        scenario: the resolved scenario of the run (from the log's metadata).
        plant: the plant that produced the log (``mujoco`` or ``analytic``).
        signals: the logged signals (:mod:`wmr_mujoco.signals`), ``N`` steps each.
        complete: whether the log holds every planned control step (not diverged or cut).
    """

    path: Path
    scenario: Scenario
    plant: str
    signals: dict[str, Array]
    complete: bool

    @property
    def params(self) -> RobotParams:
        """The plant's parameters (the logged ``robot.*``)."""
        return self.scenario.robot

    @property
    def control_dt(self) -> float:
        """Control period ``T`` (s)."""
        return self.scenario.sim.control_dt

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return self.scenario.sim.substeps()

    def __len__(self) -> int:
        return len(self.signals["t"])


def logged_run(log_or_path: Log | str | os.PathLike[str]) -> LoggedRun:
    """Read a log and the resolved scenario stored in it.

    Raises:
        LogError: the log holds no resolved scenario, one that does not parse or is not
            valid, or its ``robot`` metadata record disagrees with the scenario (a log that
            does not explain itself); the message names the file.
    """
    log = log_or_path if isinstance(log_or_path, Log) else load(log_or_path)
    meta = log.metadata.get("scenario", {})
    text = meta.get("toml")
    where = "the scenario metadata record's toml"
    if text is None and "scenario.resolved.toml" in log.attachments:
        where = "the attachment scenario.resolved.toml"
        try:
            text = log.attachments["scenario.resolved.toml"].decode("utf-8")
        except UnicodeDecodeError:
            raise LogError(f"{log.path}: {where} is not UTF-8 text") from None
    if text is None:
        raise LogError(f"{log.path}: no resolved scenario in the log's metadata")
    try:
        scn = from_table(tomllib.loads(text), name=meta.get("name", log.path.stem))
    except tomllib.TOMLDecodeError as exc:
        raise LogError(f"{log.path}: {where} is not TOML ({exc})") from None
    except RecursionError:
        raise LogError(f"{log.path}: {where} nests tables too deep") from None
    except ScenarioError as exc:
        raise LogError(f"{log.path}: {where} is not a valid scenario: {exc}") from None
    robot_meta = log.metadata.get("robot", {})
    for key, value in robot_meta.items():
        if key not in FIELDS:
            raise LogError(f"{log.path}: robot metadata record: unknown parameter {key!r}")
        try:
            logged = float(value)
        except ValueError:
            raise LogError(
                f"{log.path}: robot metadata record: {key} = {value[:40]!r} is not a number"
            ) from None
        if not math.isclose(logged, getattr(scn.robot, key), rel_tol=1e-12, abs_tol=0.0):
            raise LogError(
                f"{log.path}: robot.{key} = {logged} in the metadata but "
                f"{getattr(scn.robot, key)} in the resolved scenario"
            )
    sig = log.signals()
    return LoggedRun(
        path=log.path,
        scenario=scn,
        plant=meta.get("plant", scn.plant),
        signals=dict(sig),
        complete=len(sig["t"]) >= scn.sim.n_steps(),
    )


# --------------------------------------------------------------------------- (a) residual
def _stats(residual: Array, measured: Array) -> dict[str, object]:
    """RMS, max |.| and normalised RMS per channel of ``(n, 2)`` arrays."""
    if len(residual) == 0:
        nan = [math.nan, math.nan]
        return {"n_steps": 0, "rms": nan, "max": nan, "normalised_rms": nan}
    rms = np.sqrt(np.mean(residual**2, axis=0))
    ref = np.sqrt(np.mean(measured**2, axis=0))
    return {
        "n_steps": len(residual),
        "rms": rms.tolist(),
        "max": np.max(np.abs(residual), axis=0).tolist(),
        "normalised_rms": (rms / ref).tolist(),
    }


def one_step_residual(
    sig: Mapping[str, Array],
    params: RobotParams,
    model: DynamicModel,
    control_dt: float,
    *,
    payload: Payload | None = None,
) -> tuple[Array, Array, Array]:
    """Measured and eq.-2-predicted accelerations of ``(u, w)`` over each control period.

    Args:
        sig: logged signals (``v`` ``(N, 2)`` m/s and rad/s, ``tau`` and ``tau_d`` ``(N, 2)`` N m).
        params: the plant parameters to predict with.
        model: the dynamic model of eq. 2.
        control_dt: control period ``T`` (s).
        payload: a payload carried until its release (the plant's mass then includes it).

    Returns:
        ``(measured, predicted, residual)``, each ``(N - 1, 2)`` in (m/s^2, rad/s^2):
        ``measured[k] = (v[k+1] - v[k]) / T``, ``predicted[k] = v'(v[k], tau[k] + tau_d[k])``
        by eq. 2, ``residual = measured - predicted``.
    """
    v = sig["v"]
    measured = np.diff(v, axis=0) / control_dt
    total = sig["tau"][:-1] + sig["tau_d"][:-1]
    args = (v[:-1, 0], v[:-1, 1], total[:, 0], total[:, 1])
    predicted = elementwise(acceleration, params.coefficients(model), *args)
    if payload is not None:
        carried = elementwise(acceleration, payload_coefficients(params, payload, model), *args)
        on = (sig["t"][:-1] < payload.release_time - 1e-9)[:, None]
        predicted = np.where(on, carried, predicted)
    return measured, predicted, measured - predicted


def _model_at(run: LoggedRun, model: DynamicModel, t: float) -> Coefficients:
    """The plant's analytic model at time ``t`` (s): with the payload until its release."""
    payload = run.scenario.physics.payload
    if payload is not None and t < payload.release_time - 1e-9:
        return payload_coefficients(run.params, payload, model)
    return run.params.coefficients(model)


def applied_torque(run: LoggedRun) -> LoggedRun:
    """``run`` with ``tau`` replaced by the torque the wheels received (``tau_motor``) when
    the log holds it: what the analytic models must be driven with."""
    delivered = run.signals.get("tau_motor")
    if delivered is None or not np.all(np.isfinite(delivered)):
        return run
    return dataclasses.replace(run, signals={**run.signals, "tau": delivered})


def _rolling_steps(run: LoggedRun) -> NDArray[np.bool_]:
    """Boolean ``(N - 1,)``: the control period k -> k+1 starts and ends rolling."""
    slipping = np.max(np.abs(wheel_slip(run.signals, run.params)), axis=1) > SLIP_THRESHOLD
    return np.asarray(~(slipping[:-1] | slipping[1:]), dtype=bool)


def _residual_section(run: LoggedRun) -> tuple[dict[str, Any], dict[str, tuple[Array, ...]]]:
    rolling = _rolling_steps(run)
    section: dict[str, Any] = {}
    series: dict[str, tuple[Array, ...]] = {}
    for model in DYNAMIC_MODELS:
        meas, pred, res = one_step_residual(run.signals, run.params, model, run.control_dt,
                                            payload=run.scenario.physics.payload)  # fmt: skip
        section[model] = {
            "all": _stats(res, meas),
            "rolling": _stats(res[rolling], meas[rolling]),
        }
        series[model] = (meas, pred, res)
    return section, series


def _best_model(one_step: Mapping[str, Any]) -> str:
    """The model with the smallest mean normalised RMS over the rolling steps."""

    def score(model: str) -> float:
        values = one_step[model]["rolling"]["normalised_rms"]
        mean = float(np.mean(values))
        return mean if math.isfinite(mean) else math.inf

    return min(DYNAMIC_MODELS, key=score)


# --------------------------------------------------------------------------- (b) drift
def _disturbance_per_substep(run: LoggedRun) -> Array:
    """``tau_d`` at every physics step, shape ``(N, substeps, 2)`` (N m).

    With one physics step per control period this is the logged ``tau_d``; otherwise the
    runner changed ``tau_d`` inside the period, so it is re-evaluated from the logged
    scenario (seeded like the run), and checked against the logged control-instant values.
    """
    sig = run.signals
    n, sub = len(run), run.substeps
    if sub == 1:
        return np.asarray(sig["tau_d"][:, None, :], dtype=float)
    disturbance = build_disturbance(run.scenario)
    dt = run.scenario.sim.dt
    out = np.empty((n, sub, 2))
    for k, t in enumerate(sig["t"]):
        for i in range(sub):
            out[k, i] = disturbance(float(t) + i * dt)
    if not np.allclose(out[:, 0], sig["tau_d"], rtol=0.0, atol=1e-9):
        raise ValueError(f"{run.path}: the scenario's disturbance does not reproduce tau_d")
    return out


def open_loop_drift(
    run: LoggedRun,
    model: DynamicModel,
    window: float,
    *,
    tau_d: Array | None = None,
) -> dict[str, Any]:
    """Errors of ``model`` integrated open loop over windows of ``window`` seconds.

    Windows start at ``0, window, 2 window, ...`` at the logged state ``(pose of Pc, v)``
    and end ``window`` seconds later at a logged state; the model carries a payload until
    its release (by the window's start).

    Returns:
        ``{"window_s", "n_windows", "t_start": [...], "position_m", "heading_rad",
        "u_m_s", "w_rad_s"}``; each error entry holds ``mean``, ``median``, ``rms``, ``max``
        over the windows and ``values`` (one per window): position is the distance between
        predicted and logged Pc, heading the wrapped difference, velocities signed
        differences (predicted minus logged).
    """
    sig = run.signals
    n_win_steps = round(window / run.control_dt)
    if n_win_steps < 1 or abs(n_win_steps * run.control_dt - window) > 1e-9 * window:
        raise ValueError(f"window {window} s is not a whole number of control periods")
    starts = np.arange(0, len(run) - n_win_steps, n_win_steps)
    result: dict[str, Any] = {"window_s": window, "n_windows": len(starts)}
    if len(starts) == 0:
        return result | {
            "t_start": [],
            "position_m": None,
            "heading_rad": None,
            "u_m_s": None,
            "w_rad_s": None,
        }
    td = _disturbance_per_substep(run) if tau_d is None else tau_d
    dt = run.scenario.sim.dt
    d = run.params.d
    sub = run.substeps
    # The logged torques held per control step, tau_d per physics step: one analytic run
    # of the window's physics steps from the logged state at its start.
    tau_steps = np.ascontiguousarray(np.repeat(sig["tau"], sub, axis=0))
    td_steps = np.ascontiguousarray(td.reshape(-1, 2))
    x = np.empty((len(starts), 5))
    for i, k0 in enumerate(starts):
        x0 = np.array([*sig["pose"][k0], *sig["v"][k0], 0.0, 0.0])
        lo, hi = k0 * sub, (k0 + n_win_steps) * sub
        coef = _model_at(run, model, float(sig["t"][k0]))
        x[i] = fast(integrate)(coef, d, dt, x0, tau_steps[lo:hi], td_steps[lo:hi])[-1, :5]
    end = starts + n_win_steps
    err = {
        "position_m": np.hypot(*(x[:, :2] - sig["pose"][end, :2]).T),
        "heading_rad": wrap_angle(x[:, 2] - sig["pose"][end, 2]),
        "u_m_s": x[:, 3] - sig["v"][end, 0],
        "w_rad_s": x[:, 4] - sig["v"][end, 1],
    }
    result["t_start"] = sig["t"][starts].tolist()
    for key, values in err.items():
        a = np.abs(values)
        result[key] = {
            "mean": float(np.mean(a)),
            "median": float(np.median(a)),
            "rms": float(np.sqrt(np.mean(values**2))),
            "max": float(np.max(a)),
            "values": values.tolist(),
        }
    return result


# --------------------------------------------------------------------------- (c) closed loop
def logged_summary(run: LoggedRun) -> RunSummary:
    """The summary of the logged run, recomputed from the log (no wall time)."""
    scn = run.scenario
    events = events_of(scn, reference_for(scn), build_disturbance(scn))
    metrics = RunMetrics(run.control_dt, events=events, accumulator=fast(accumulate))
    metrics.add(Signals.from_arrays(run.signals).rows)
    summary = metrics.summary(planned_duration=scn.sim.duration, complete=run.complete)
    return RunSummary(scn.name, run.plant, metrics.n * run.control_dt, not run.complete,
                      None if run.complete else "log shorter than the scenario", False,
                      summary)  # fmt: skip


def _difference(a: Any, b: Any) -> Any:
    """``a - b`` for numbers, lists and dicts of numbers (None where either is missing)."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return {k: _difference(a[k], b.get(k)) for k in a}
    if isinstance(a, Sequence) and isinstance(b, Sequence) and not isinstance(a, str):
        return [_difference(x, y) for x, y in zip(a, b, strict=True)]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(a) - float(b)
    return None


def closed_loop(run: LoggedRun, model: DynamicModel) -> dict[str, object]:
    """Re-run the logged scenario on the analytic plant with ``model`` and compare.

    The run covers as many control steps as the log (``sim.duration`` is set to the logged
    length); same controller, reference, disturbance and initial state.

    Returns:
        ``{"position_difference_rms_m", "position_difference_max_m",
        "heading_difference_rms_rad", "velocity_difference_rms" ({"u", "w"}),
        "summary" (the analytic run's), "summary_difference" (analytic minus logged, the
        metrics of SUMMARY_METRICS), "pose" (the analytic Pc path, for plotting)}``.
    """
    duration = len(run) * run.control_dt
    scn = run.scenario.with_overrides({"sim.analytic_model": model, "sim.duration": duration})
    outcome = run_scenario(scn, plant="analytic", log=False)
    res = outcome.result
    assert res.signals is not None
    n = min(len(res), len(run))
    logged = run.signals
    pose, v = res.signals.pose, res.signals.v
    dpos = np.hypot(*(pose[:n, :2] - logged["pose"][:n, :2]).T)
    dhead = wrap_angle(pose[:n, 2] - logged["pose"][:n, 2])
    dv = v[:n] - logged["v"][:n]
    summary = outcome.summary.as_json()
    mine = logged_summary(run).as_json()
    return {
        "n_steps": n,
        "analytic_diverged": bool(res.diverged),
        "position_difference_rms_m": float(np.sqrt(np.mean(dpos**2))),
        "position_difference_max_m": float(np.max(dpos)),
        "heading_difference_rms_rad": float(np.sqrt(np.mean(dhead**2))),
        "velocity_difference_rms": dict(
            zip(("u", "w"), np.sqrt(np.mean(dv**2, axis=0)).tolist(), strict=True)
        ),
        "summary": summary,
        "summary_difference": {
            k: _difference(summary.get(k), mine.get(k)) for k in SUMMARY_METRICS
        },
        "pose": pose[:n],
        "t": res.signals.t[:n],
    }


# --------------------------------------------------------------------------- (d) validity
def _intervals(flags: NDArray[np.bool_], t: Array) -> list[list[float]]:
    """``[start, end]`` times (s) of the runs of True in ``flags`` (sampled at ``t``)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(np.int8), [0]])))
    return [[float(t[a]), float(t[b - 1])] for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _first(t: Array, exceeded: NDArray[np.bool_]) -> float | None:
    return float(t[np.argmax(exceeded)]) if np.any(exceeded) else None


def validity(
    run: LoggedRun,
    loop: Mapping[str, Any],
    *,
    tau_d: Array | None = None,
    window: float = VALIDITY_WINDOW_S,
    threshold: float = VALIDITY_THRESHOLD_M,
) -> dict[str, object]:
    """How far the plant's analytic model drifts from the log, and from when (module
    docstring, (d)). ``run`` carries the torques the wheels received; ``loop`` is
    :func:`closed_loop` of the same model.

    Returns:
        ``{"model", "window_s", "threshold_m", "open_loop": {"t_start", "position_error_m",
        "first_exceeded_s", "exceeded_fraction", "median_m", "max_m"}, "closed_loop":
        {"first_exceeded_s": {"<threshold>": s or None}, "max_m", "final_m"},
        "slipping_intervals_s", "verdict"}``; a threshold never crossed gives ``None``.
    """
    model: DynamicModel = run.scenario.analytic_model  # type: ignore[assignment]
    drift = open_loop_drift(run, model, window, tau_d=tau_d)
    starts = np.asarray(drift["t_start"])
    errors = np.asarray(drift["position_m"]["values"]) if drift["position_m"] else np.zeros(0)
    over = errors > threshold
    sig = run.signals
    n = loop["n_steps"]
    dpos = np.hypot(*(loop["pose"][:n, :2] - sig["pose"][:n, :2]).T)
    t = sig["t"][:n]
    departs = {f"{x:g}": _first(t, dpos > x) for x in CLOSED_LOOP_THRESHOLDS_M}
    slipping = np.max(np.abs(wheel_slip(sig, run.params)), axis=1) > SLIP_THRESHOLD
    intervals = _intervals(slipping, sig["t"])
    first = _first(starts, over)
    if first is None:
        verdict = (f"the {model} prediction holds within {threshold * 1e3:g} mm per "
                   f"{window:g} s window throughout")  # fmt: skip
    else:
        verdict = (f"the {model} prediction drifts beyond {threshold * 1e3:g} mm per "
                   f"{window:g} s window from t = {first:g} s ({np.mean(over):.0%} of the "
                   "windows)")  # fmt: skip
    parts = [f"{float(k) * 100:g} cm at t = {v:.3g} s" for k, v in departs.items() if v is not None]
    verdict += (
        "; the closed loop departs by " + ", ".join(parts)
        if parts
        else (f"; the closed loop stays within {CLOSED_LOOP_THRESHOLDS_M[0] * 100:g} cm")
    )
    return {
        "model": model,
        "window_s": window,
        "threshold_m": threshold,
        "open_loop": {
            "t_start": starts.tolist(),
            "position_error_m": errors.tolist(),
            "first_exceeded_s": first,
            "exceeded_fraction": float(np.mean(over)) if len(over) else None,
            "median_m": float(np.median(errors)) if len(errors) else None,
            "max_m": float(np.max(errors)) if len(errors) else None,
        },
        "closed_loop": {
            "first_exceeded_s": departs,
            "max_m": float(np.max(dpos)) if n else None,
            "final_m": float(dpos[-1]) if n else None,
        },
        "slipping_intervals_s": intervals[:MAX_INTERVALS],
        "slipping_intervals_total": len(intervals),
        "verdict": verdict,
        "_closed_loop_distance": (t, dpos),
    }


# --------------------------------------------------------------------------- eqs. 16-17
def uncertainty(run: LoggedRun) -> dict[str, object]:
    """The uncertainty of eq. 17 for the controller's nominal model against the plant, and
    the lumped term.

    ``delta = (E1(plant) - E1(nominal)) (tau + tau_d)`` with ``E1`` of the controller's
    dynamic model (eq. 17); ``lumped = v'_measured - E1(nominal) (tau + tau_d)``, what eq. 16
    calls ``delta`` when the plant is taken as it is (Coriolis term, model structure,
    contact effects included). RMS and max per channel (m/s^2, rad/s^2), and the RMS of
    ``E1(nominal) tau_d`` for scale.
    """
    sig = run.signals
    spec = run.scenario.controller
    model: DynamicModel = spec.model
    nominal = spec.nominal
    plant_coef, nominal_coef = run.params.coefficients(model), nominal.coefficients(model)
    tau, tau_d = sig["tau"][:-1], sig["tau_d"][:-1]
    total = tau + tau_d
    delta = elementwise(
        eq17_uncertainty, plant_coef, nominal_coef, tau[:, 0], tau[:, 1], tau_d[:, 0], tau_d[:, 1]
    )
    measured = np.diff(sig["v"], axis=0) / run.control_dt
    lumped = measured - elementwise(e1, nominal_coef, total[:, 0], total[:, 1])
    rolling = _rolling_steps(run)
    scale = elementwise(e1, nominal_coef, tau_d[:, 0], tau_d[:, 1])

    def rms(a: Array) -> list[float]:
        return np.sqrt(np.mean(a**2, axis=0)).tolist() if len(a) else [math.nan, math.nan]

    return {
        "controller_model": model,
        "nominal": nominal.as_dict(),
        "delta_E1": (_e1_matrix(plant_coef) - _e1_matrix(nominal_coef)).tolist(),
        "delta_eq17_rms": rms(delta),
        "delta_eq17_max": np.max(np.abs(delta), axis=0).tolist() if len(delta) else None,
        "lumped_rms_rolling": rms(lumped[rolling]),
        "E1_tau_d_rms": rms(scale),
    }


def _e1_matrix(coef: Coefficients) -> Array:
    """``E1 = M^{-1} B`` of eq. 3 as a ``(2, 2)`` matrix (its columns: E1 of unit torques)."""
    return np.array([e1(coef, 1.0, 0.0), e1(coef, 0.0, 1.0)]).T


# --------------------------------------------------------------------------- figures
def _figure(rows: int, title: str, height: float) -> tuple[Figure, list[Any]]:
    # Residual panels mix u' and w' and the drift panels windows, not one time axis each.
    return stacked_figure(rows, title, height, sharex=False)


def _plot_residual(path: Path, t: Array, series: tuple[Array, ...], model: str, name: str) -> Path:
    meas, pred, res = series
    fig, axes = _figure(4, f"{name}: one-step residual of eq. 2, {model}", 9.0)
    labels = (("u'", "m/s$^2$"), ("w'", "rad/s$^2$"))
    for i, (sym, unit) in enumerate(labels):
        ax = axes[2 * i]
        ax.plot(t, meas[:, i], color="k", lw=0.8, label=f"measured {sym} (forward difference)")
        ax.plot(t, pred[:, i], "--", color=_COLOURS[model], lw=0.8, label=f"eq. 2 {sym}")
        ax.set_ylabel(f"{sym} ({unit})")
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[2 * i + 1]
        ax.plot(t, res[:, i], color=_COLOURS[model], lw=0.8)
        ax.set_ylabel(f"residual {sym}")
        ax.set_yscale("symlog", linthresh=1e-4)
    axes[-1].set_xlabel("time (s)")
    return save_figure(fig, path)


def _plot_drift(path: Path, drift: Mapping[str, Any], name: str) -> Path:
    fig, axes = _figure(2, f"{name}: open-loop drift at the window end", 6.5)
    keys = (("position_m", "position error (m)"), ("heading_rad", "|heading error| (rad)"))
    for ax, (key, label) in zip(axes, keys, strict=True):
        for model in DYNAMIC_MODELS:
            w, med, mx = [], [], []
            for entry in drift[model].values():
                if entry[key] is None:
                    continue
                w.append(entry["window_s"])
                med.append(entry[key]["median"])
                mx.append(entry[key]["max"])
            ax.plot(w, med, "o-", color=_COLOURS[model], label=f"{model} median")
            ax.plot(w, mx, "v:", color=_COLOURS[model], label=f"{model} max")
        ax.set_yscale("log")
        ax.set_ylabel(label)
    axes[0].legend(loc="best", fontsize=7, ncol=3)
    axes[-1].set_xlabel("window length (s)")
    return save_figure(fig, path)


def _plot_closed_loop(
    path: Path, run: LoggedRun, loops: Mapping[str, Mapping[str, Any]], name: str
) -> Path:
    fig = Figure(figsize=(8.0, 8.0), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    sig = run.signals
    ax.plot(sig["q_r"][:, 0], sig["q_r"][:, 1], ":", color="grey", label="reference")
    ax.plot(sig["pose"][:, 0], sig["pose"][:, 1], color="k", lw=1.5, label=f"{run.plant} (log)")
    for model, loop in loops.items():
        pose = loop["pose"]
        ax.plot(
            pose[:, 0], pose[:, 1], "--", color=_COLOURS[model], lw=1.0, label=f"analytic {model}"
        )
        dpos = np.hypot(*(pose[:, :2] - sig["pose"][: len(pose), :2]).T)
        ax2.plot(loop["t"], np.maximum(dpos, 1e-12), color=_COLOURS[model], label=model)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(xlabel="x (m)", ylabel="y (m)", title="path of Pc")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    ax2.set_yscale("log")
    ax2.set(xlabel="time (s)", ylabel="distance to the logged Pc (m)")
    ax2.legend(loc="best", fontsize=8)
    ax2.grid(True, alpha=0.3)
    fig.suptitle(f"{name}: analytic plant against the log")
    return save_figure(fig, path)


def _plot_validity(path: Path, report: Mapping[str, Any], name: str) -> Path:
    fig, axes = stacked_figure(2, f"{name}: is the analytic model valid? ({report['model']})",
                               6.5, sharex=True)  # fmt: skip
    ol, thr = report["open_loop"], report["threshold_m"]
    win = report["window_s"]
    for ax in axes:
        for a, b in report["slipping_intervals_s"]:
            ax.axvspan(a, b + 1e-3, color="tab:red", alpha=0.15, lw=0)
    ax = axes[0]
    if ol["t_start"]:
        ax.step(ol["t_start"], np.maximum(ol["position_error_m"], 1e-9), where="post",
                color="k", lw=1.0, label=f"error of a {win:g} s open-loop prediction")  # fmt: skip
    ax.axhline(thr, color="tab:orange", ls="--", lw=1.0, label=f"{thr * 1e3:g} mm")
    if ol["first_exceeded_s"] is not None:
        ax.axvline(ol["first_exceeded_s"], color="tab:orange", lw=1.0)
    ax.set_yscale("log")
    ax.set_ylabel("Pc error (m)")
    ax.legend(loc="upper left", fontsize=8)
    ax = axes[1]
    t, dpos = report["_closed_loop_distance"]
    ax.plot(t, np.maximum(dpos, 1e-9), color="tab:green", lw=1.0,
            label="closed loop: analytic plant against the log")  # fmt: skip
    for x in CLOSED_LOOP_THRESHOLDS_M:
        ax.axhline(x, color="grey", ls=":", lw=0.8)
    ax.set_yscale("log")
    ax.set_ylabel("Pc distance (m)")
    ax.set_xlabel("time (s); shaded: a wheel slips")
    ax.legend(loc="upper left", fontsize=8)
    return save_figure(fig, path)


# --------------------------------------------------------------------------- entry point
def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, (list, tuple)):
        return "/".join(_fmt(v) for v in x)
    return f"{x:.3g}"


def _table(report: Mapping[str, Any], windows: Iterable[float]) -> str:
    windows = list(windows)
    head = ["model", "1-step RMS u'/w'", "normalised", "normalised (all steps)"]
    head += [f"drift {w:g}s median/max (m)" for w in windows]
    head += ["closed-loop dpos RMS (m)"]
    rows = [head]
    for model in DYNAMIC_MODELS:
        one = report["one_step"][model]
        row = [
            model + (" *" if model == report["best_model"] else ""),
            _fmt(one["rolling"]["rms"]),
            _fmt(one["rolling"]["normalised_rms"]),
            _fmt(one["all"]["normalised_rms"]),
        ]
        for w in windows:
            entry = report["drift"][model][f"{w:g}"]["position_m"]
            row.append("-" if entry is None else _fmt([entry["median"], entry["max"]]))
        row.append(_fmt(report["closed_loop"][model]["position_difference_rms_m"]))
        rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.append(
        f"(* best model; one-step statistics over {report['rolling_steps']} rolling steps of "
        f"{report['rolling_steps'] + report['slipping_steps']})"
    )
    return "\n".join(lines)


def compare_log(
    path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    echo: bool = False,
    windows: Sequence[float] = (1.0, 5.0),
) -> dict[str, object]:
    """Compare a logged run with the three analytic models; write ``compare.json`` and PNGs.

    Args:
        path: the ``run.mcap`` of a run (MuJoCo or analytic plant).
        out_dir: output folder (created if missing; files in it are replaced).
        echo: print a table of the main numbers.
        windows: open-loop window lengths (s), whole numbers of control periods.

    Returns:
        The content of ``compare.json``: ``log``, ``scenario``, ``plant``, ``duration_s``,
        ``control_dt_s``, ``dt_s``, ``robot`` (the logged plant parameters),
        ``slip_threshold_m_s``, ``rolling_steps``, ``slipping_steps``,
        ``one_step`` (``{model: {"all"|"rolling": {"n_steps", "rms", "max",
        "normalised_rms"}}}``, per channel ``[u', w']``), ``best_model``,
        ``drift`` (``{model: {"<window>": see open_loop_drift}}``), ``logged_summary``,
        ``closed_loop`` (``{model: see closed_loop, without the path}``), ``uncertainty``
        (see :func:`uncertainty`), ``validity`` (see :func:`validity`), ``figures`` (file
        names).
    """
    run = logged_run(path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = run.scenario.name
    driven = applied_torque(run)  # the analytic models take the torques the wheels got
    one_step, series = _residual_section(driven)
    rolling = _rolling_steps(run)
    tau_d = _disturbance_per_substep(run)
    drift: dict[str, dict[str, Any]] = {
        model: {f"{w:g}": open_loop_drift(driven, model, w, tau_d=tau_d) for w in windows}
        for model in DYNAMIC_MODELS
    }
    loops: dict[str, dict[str, Any]] = {m: closed_loop(run, m) for m in DYNAMIC_MODELS}
    valid = validity(driven, loops[run.scenario.analytic_model], tau_d=tau_d)
    t = run.signals["t"][:-1]
    figures = [
        _plot_residual(out / f"residual_{m}.png", t, series[m], m, name) for m in DYNAMIC_MODELS
    ]
    figures.append(_plot_drift(out / "drift.png", drift, name))
    figures.append(_plot_closed_loop(out / "closed_loop.png", run, loops, name))
    figures.append(_plot_validity(out / "validity.png", valid, name))
    report: dict[str, Any] = {
        "log": str(run.path),
        "scenario": name,
        "plant": run.plant,
        "duration_s": len(run) * run.control_dt,
        "control_dt_s": run.control_dt,
        "dt_s": run.scenario.sim.dt,
        "robot": run.params.as_dict(),
        "slip_threshold_m_s": SLIP_THRESHOLD,
        "rolling_steps": int(np.sum(rolling)),
        "slipping_steps": int(np.sum(~rolling)),
        "one_step": one_step,
        "best_model": _best_model(one_step),
        "drift": drift,
        "logged_summary": logged_summary(run).as_json(),
        "closed_loop": {
            m: {k: v for k, v in loop.items() if k not in ("pose", "t")}
            for m, loop in loops.items()
        },
        "uncertainty": uncertainty(driven),
        "validity": {k: v for k, v in valid.items() if not k.startswith("_")},
        "figures": [f.name for f in figures],
    }
    write_json(out / "compare.json", report)
    if echo:
        print(
            f"{run.path}: {name} on {run.plant}, {report['duration_s']:g} s, "
            f"plant m_c = {run.params.m_c:g} kg, I_c = {run.params.I_c:g} kg m^2"
        )
        print(_table(report, windows))
        unc = report["uncertainty"]
        print(
            f"eq. 17 delta RMS (u', w'): {_fmt(unc['delta_eq17_rms'])}; lumped "
            f"{_fmt(unc['lumped_rms_rolling'])}; E1 tau_d RMS {_fmt(unc['E1_tau_d_rms'])}"
        )
        print(f"model validity: {valid['verdict']}")
        print(f"outputs in {out}/")
    return report
