"""The linear fit refined on the MuJoCo model itself, with ``mujoco.sysid`` (an optional
extra: ``pip install 'wmr-mujoco[sysid]'``).

Eq. 2 is a model of the MuJoCo robot, not the robot: its soft contacts let it depart from
eq. 2 by a few parts in 10^4 of the Coriolis term (``docs/identify.md#known-truth``). The
refinement asks the robot's own MJCF (the log's ``model.xml`` attachment) instead:
``mujoco.sysid`` rolls the model out open loop from the logged state at the start of
short segments of the window, driven by the logged wheel torques (``ctrl = tau + tau_d``:
the motors have gear 1 and no limit, so the disturbance enters as it did), and adjusts the
chassis's mass, centre of mass and yaw inertia (written as ``m``, ``I`` and ``d`` of eq. 2)
by box-constrained Gauss-Newton until the rolled-out wheel speeds match the logged ones.
It starts from the linear estimates, so it needs them identified.

The segments compare joint velocities of the rolled-out *state* (``wheel_*_qvel``), not
sensors: a rollout's sensor values are those of the state before each step, one step
behind its state. The 95 % intervals are ``mujoco.sysid``'s own (``calculate_intervals``:
the Gauss-Newton covariance, residuals taken as white); the residuals of an exact model
are rounding, so they state the optimiser's resolution, not a statistical spread.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from wmr_mujoco.analysis.compare import LoggedRun
from wmr_mujoco.analysis.identify import Identification
from wmr_mujoco.analysis.rolling import SLIP_THRESHOLD, wheel_slip

SYSID: Any = None
"""``mujoco.sysid``, or None without the optional extra. (Imported by name: the toolbox is
typed and MuJoCo's bindings are not, so a type checker that followed it would lose MuJoCo.)"""
try:  # without its dependencies the module is there but empty
    _toolbox = importlib.import_module("mujoco.sysid")
    SYSID = _toolbox if hasattr(_toolbox, "optimize") else None
except ImportError:  # a MuJoCo older than its toolbox
    pass

__all__ = ["REFINED", "SEGMENTS", "SEGMENT_S", "SYSID", "UNAVAILABLE", "Refinement", "refine"]

REFINED: tuple[str, ...] = ("m", "I", "d")
"""What the refinement adjusts (the chassis's mass, yaw inertia and centre of mass)."""

SEGMENTS = 8
"""Open-loop segments spread over the window."""

SEGMENT_S = 1.0
"""Length (s) of each segment: long enough for the parameters to move the wheel speeds
well above rounding, short enough that the open-loop rollout stays near the log."""

UNAVAILABLE = (
    "refinement with mujoco.sysid: not run (the optional extra is not installed: "
    "pip install 'wmr-mujoco[sysid]'); the linear fit of eq. 2 alone"
)
"""The one line of the report when ``mujoco[sysid]`` is missing."""

ROBOT_BODIES = ("world", "chassis", "wheel_right", "wheel_left")

SPRUNG = (
    "sprung casters: the log holds no state of their springs, and rollouts started from "
    "one estimated from the chassis depart from the log more than eq. 2 does; "
    "robot.suspension = 'rigid' runs it"
)
"""Why the refinement does not run on sprung casters (``docs/identify.md#refinement``)."""


@dataclass(frozen=True)
class Refinement:
    """What the refinement found, or why it did not run.

    Attributes:
        line: one line for the report.
        estimates: ``{name: {"estimate", "ci95", "truth", "error", "covered"}}`` (empty when
            it did not run).
        segments_s: the start times (s) of the segments it fitted.
        residual_rms: RMS of the normalised wheel-speed residual at the optimum.
    """

    line: str
    estimates: dict[str, dict[str, Any]]
    segments_s: tuple[float, ...] = ()
    residual_rms: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "ran": bool(self.estimates),
            "line": self.line,
            "estimates": self.estimates,
            "segments_s": list(self.segments_s),
            "segment_length_s": SEGMENT_S,
            "residual_rms": self.residual_rms,
        }


def _not_run(why: str) -> Refinement:
    return Refinement(f"refinement with mujoco.sysid: not run ({why}); the linear fit alone", {})


def refine(run: LoggedRun, ident: Identification, model_xml: str | None) -> Refinement:
    """Refine ``ident`` (the linear fit of ``run``) on the MuJoCo model (module docstring)."""
    if SYSID is None:
        return Refinement(UNAVAILABLE, {})
    if run.plant != "mujoco":
        return _not_run("the log is of the analytic plant, which is eq. 2 itself")
    if model_xml is None:
        return _not_run("the log holds no model.xml")
    if run.substeps != 1:
        return _not_run("the disturbance changes within a control period of several steps")
    spec = mujoco.MjSpec.from_string(model_xml)
    model = spec.compile()
    if any(model.joint(j).name.endswith("_suspension") for j in range(model.njnt)):
        return _not_run(SPRUNG)
    bodies = tuple(model.body(i).name for i in range(model.nbody))
    if bodies != ROBOT_BODIES:
        extra = ", ".join(b for b in bodies if b not in ROBOT_BODIES)
        return _not_run(f"the model has bodies beyond the robot's: {extra}")
    if set(ident.estimates) != set(REFINED):
        return _not_run("it adjusts m, I and d together, no other parameter")
    if not all(e.identified for e in ident.estimates.values()):
        return _not_run("the linear fit did not identify every parameter to start from")
    starts = _segments(run, ident)
    if not starts:
        return _not_run(f"no {SEGMENT_S:g} s of the window rolls without slip")
    try:
        return _optimise(run, ident, spec, model, starts)
    except (ValueError, RuntimeError) as exc:  # a candidate MuJoCo cannot build or step
        return _not_run(f"mujoco.sysid stopped: {exc}")


def _segments(run: LoggedRun, ident: Identification) -> list[int]:
    """Rows at which up to :data:`SEGMENTS` rolling segments of :data:`SEGMENT_S` start."""
    t = run.signals["t"]
    steps = round(SEGMENT_S / run.control_dt)
    k0 = int(np.searchsorted(t, ident.window[0] - 1e-9))
    k1 = int(np.searchsorted(t, ident.window[1] + 1e-9))
    if k1 - k0 <= steps:
        return []
    slipping = np.max(np.abs(wheel_slip(run.signals, run.params)), axis=1) > SLIP_THRESHOLD
    starts = []
    for k in np.linspace(k0, k1 - steps - 1, SEGMENTS).astype(int):
        if not slipping[k : k + steps + 1].any():
            starts.append(int(k))
    return sorted(set(starts))


def _initial_state(run: LoggedRun, model: Any, k: int) -> Any:
    """The full physics state of row ``k``: the body frame at P0, the logged attitude and
    velocities (P0's lateral slip included), the wheels' angles and speeds."""
    sig, d = run.signals, run.params.d
    x, y, phi = sig["pose"][k]
    z, roll, pitch = sig["attitude"][k]
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.array([roll, pitch, phi]), "xyz")
    qpos = np.array([x - d * math.cos(phi), y - d * math.sin(phi), z, *quat,
                     *sig["wheel_angle"][k]])  # fmt: skip
    u, w = sig["v"][k]
    lateral = sig["slip"][k] if np.isfinite(sig["slip"][k]) else 0.0
    c, s = math.cos(phi), math.sin(phi)
    qvel = np.array([u * c - lateral * s, u * s + lateral * c, 0.0, 0.0, 0.0, w,
                     *sig["wheel_speed"][k]])  # fmt: skip
    return SYSID.create_initial_state(model, qpos, qvel)


def _optimise(
    run: LoggedRun, ident: Identification, spec: Any, model: Any, starts: list[int]
) -> Refinement:
    p, sig = run.params, run.signals
    steps = round(SEGMENT_S / run.control_dt)
    start = np.array([ident.estimates[n].estimate for n in REFINED])

    def modifier(sp: Any, par: Any) -> None:
        m, inertia, d = (float(v) for v in par.value)
        m_c = m - 2.0 * p.m_w
        body = sp.body("chassis")
        body.mass = m_c
        body.ipos = [d, 0.0, 0.0]
        diag = np.array(body.inertia, dtype=float)
        diag[2] = inertia - m_c * d * d - 2.0 * p.m_w * p.b**2 - 2.0 * p.I_m  # I_c about Pc
        body.inertia = diag

    params = SYSID.ParameterDict()
    params.add(SYSID.Parameter(
        "plant", nominal=start, modifier=modifier,
        min_value=start * np.array([0.8, 0.8, 0.0]) + np.array([0.0, 0.0, start[2] - 0.1]),
        max_value=start * np.array([1.2, 1.2, 0.0]) + np.array([0.0, 0.0, start[2] + 0.1]),
    ))  # fmt: skip
    t, ctrl = sig["t"], sig["tau"] + sig["tau_d"]
    delivered = sig.get("tau_motor")
    if delivered is not None and np.isfinite(delivered).all():
        ctrl = delivered + sig["tau_d"]
    names = ["wheel_right_qvel", "wheel_left_qvel"]
    inits, controls, measured = [], [], []
    for k in starts:
        rows = slice(k, k + steps + 1)
        rel = t[rows] - t[k]
        inits.append(_initial_state(run, model, k))
        controls.append(SYSID.TimeSeries(rel, ctrl[rows]))
        measured.append(SYSID.TimeSeries.from_names(rel, sig["wheel_speed"][rows], model,
                                                    names=names))  # fmt: skip
    with _quiet():  # the model has no sensors: the residual is on states (module docstring)
        seqs = SYSID.ModelSequences("wmr", spec, [f"t{t[k]:g}" for k in starts], inits,
                                    controls, measured, allow_missing_sensors=True)  # fmt: skip
        residual_fn = SYSID.build_residual_fn(models_sequences=[seqs])
        opt, result = SYSID.optimize(
            initial_params=params, residual_fn=residual_fn, optimizer="mujoco",
            verbose=False, output=io.StringIO(),
        )  # fmt: skip
        residuals, _, _ = residual_fn(opt.as_vector(), opt)
        _, half = SYSID.calculate_intervals(residuals, result.jac)
    value = np.asarray(opt["plant"].value, dtype=float)
    estimates = {}
    for i, name in enumerate(REFINED):
        truth = ident.estimates[name].truth
        lo, hi = float(value[i] - half[i]), float(value[i] + half[i])
        estimates[name] = {
            "estimate": float(value[i]),
            "ci95": [lo, hi],
            "truth": truth,
            "error": None if truth is None else float(value[i]) - truth,
            "covered": None if truth is None else bool(lo <= truth <= hi),
        }
    rms = float(np.sqrt(np.mean(np.concatenate([np.ravel(r) for r in residuals]) ** 2)))
    line = (f"refinement with mujoco.sysid: {len(starts)} open-loop segments of {SEGMENT_S:g} s "
            "on the log's MuJoCo model, from the linear estimates")  # fmt: skip
    return Refinement(line, estimates, tuple(float(t[k]) for k in starts), rms)


@contextlib.contextmanager
def _quiet() -> Any:
    """``mujoco.sysid`` reports through absl logging: warnings only while it runs."""
    from absl import logging as absl_logging

    level = absl_logging.get_verbosity()
    absl_logging.set_verbosity(absl_logging.ERROR)
    try:
        yield
    finally:
        absl_logging.set_verbosity(level)
