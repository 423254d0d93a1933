"""The shipped Foxglove layouts: one panel per question a control engineer asks of a run.

``wmr layout`` (kind ``paper``) answers the paper's questions side by side: where the robot
went against the reference (a 3D panel following the robot, the camera, an XY plot of the
path against the reference), how well it tracks (e1, e2, e3; u against u*, w against w*),
what the adaptation learns (d_hat against the true d; each wheel's disturbance, its estimate
and the estimate's error), what the torque loop does (each wheel's tau_eq, tau_fb, tau_comp
and the applied tau within the saturation limit) and the sliding surfaces. Kind ``realism``
plots the plant effects instead: slip, attitude, the payload, the motors and encoders.
Every title names its units.

Every plotted path comes from a table: the signal table (``/wmr/step.tau_d.right``) or
:data:`~wmr_mujoco.recording.views.VIEW_SIGNALS` (``/wmr/view.tau_d_error.right``). Plots
use each message's ``header.stamp`` (the simulation time), not the time it arrived, so a
live view plots like the file. ``wmr_mujoco/layouts/wmr.json`` is :func:`layout_text` written
out (a test keeps it so).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO, Any

from wmr_mujoco.recording.recorder import SCENE_TOPIC
from wmr_mujoco.recording.video import VIDEO_TOPIC
from wmr_mujoco.recording.views import VIEW, VIEW_SIGNALS
from wmr_mujoco.signals import SPECS

__all__ = ["KINDS", "PLOTS", "XY_PLOT", "layout", "layout_text", "plot_paths", "write_layout"]

PlotLine = tuple[str, str | None, str]
"""A plotted line: signal, component (None for a scalar), legend label."""


def _wheel(side: str) -> dict[str, tuple[str, tuple[PlotLine, ...]]]:
    s = side[0].upper() + side[1:]
    return {
        f"disturbance_{side}": (
            f"{s} wheel: tau_d, its estimate and the error (N m), eq. 23",
            (("tau_d", side, "tau_d"), ("tau_d_hat", side, "tau_d_hat"),
             ("tau_d_error", side, "tau_d_hat - tau_d")),
        ),
        f"torques_{side}": (
            f"{s} wheel torque parts, eqs. 15-21, and the limit (N m)",
            (("tau_eq", side, "tau_eq"), ("tau_fb", side, "tau_fb"),
             ("tau_comp", side, "tau_comp"), ("tau", side, "tau applied"),
             ("tau_limit", "upper", "+tau_max"), ("tau_limit", "lower", "-tau_max")),
        ),
    }  # fmt: skip


PAPER_PLOTS: dict[str, tuple[str, tuple[PlotLine, ...]]] = {
    "errors": ("Tracking errors e1, e2 (m), e3 (rad), eq. 5",
               (("e", "e1", "e1 (m)"), ("e", "e2", "e2 (m)"), ("e", "e3", "e3 (rad)"))),
    "u": ("Forward speed u vs u* (m/s), eq. 9", (("v", "u", "u"), ("v_star", "u", "u*"))),
    "w": ("Yaw rate w vs w* (rad/s), eq. 9", (("v", "w", "w"), ("v_star", "w", "w*"))),
    "d_hat": ("Estimate d_hat vs the true d (m), eq. 10",
              (("d_hat", None, "d_hat"), ("truth", "d", "d (true)"))),
    **_wheel("right"),
    **_wheel("left"),
    "sliding": ("Sliding surfaces s_u (m/s^2), s_w (rad/s^2), eq. 12",
                (("s", "u", "s_u (m/s^2)"), ("s", "w", "s_w (rad/s^2)"))),
}  # fmt: skip
"""The plot panels of the paper's questions: id -> (title, lines)."""

REALISM_PLOTS: dict[str, tuple[str, tuple[PlotLine, ...]]] = {
    "slip": ("Lateral slip of P0 (m/s)", (("slip", None, "slip"),)),
    "slip_velocity": ("Slip velocity at the contacts (m/s)",
                      (("slip_velocity", "right", "right"), ("slip_velocity", "left", "left"),
                       ("slip_velocity", "lateral", "lateral"))),
    "slip_ratio": ("Longitudinal slip ratio (1)",
                   (("slip_ratio", "right", "right"), ("slip_ratio", "left", "left"))),
    "attitude": ("Chassis roll and pitch (rad)",
                 (("attitude", "roll", "roll"), ("attitude", "pitch", "pitch"))),
    "payload": ("Payload centre (m)",
                (("payload_pose", "x", "x"), ("payload_pose", "y", "y"),
                 ("payload_pose", "z", "z"))),
    "motor_current": ("Motor current (A)",
                      (("motor_current", "right", "right"), ("motor_current", "left", "left"))),
    "motor_voltage": ("Motor voltage (V)",
                      (("motor_voltage", "right", "right"), ("motor_voltage", "left", "left"))),
    "tau_motor": ("Torque commanded vs delivered by the motors (N m)",
                  (("tau", "right", "tau right"), ("tau_motor", "right", "motor right"),
                   ("tau", "left", "tau left"), ("tau_motor", "left", "motor left"))),
    "wheel_speed": ("Wheel speed, true vs as the drive sees it (rad/s)",
                    (("wheel_speed", "right", "right"), ("wheel_speed_est", "right", "right seen"),
                     ("wheel_speed", "left", "left"), ("wheel_speed_est", "left", "left seen"))),
}  # fmt: skip
"""The plot panels of the plant effects: id -> (title, lines)."""

KINDS: dict[str, dict[str, tuple[str, tuple[PlotLine, ...]]]] = {
    "paper": PAPER_PLOTS,
    "realism": REALISM_PLOTS,
}
"""The layouts ``wmr layout --kind`` writes: kind -> its plots (beside the 3D, camera and
XY panels)."""

PLOTS = PAPER_PLOTS
"""The plots of the shipped layout."""

XY_PLOT = ("Path vs reference, XY (m)", "xy_x", (("xy_y_reference", "reference"),
                                               ("xy_y_robot", "robot (Pc)")))  # fmt: skip
"""The XY panel: title, the x field, and the (y field, label) of each line, on /wmr/view."""

_SPECS = {**SPECS, **{s.name: s for s in VIEW_SIGNALS}}


def _path(signal: str, component: str | None) -> str:
    spec = _SPECS[signal]
    field = signal if component is None else f"{signal}.{component}"
    if field not in spec.fields:
        raise KeyError(f"signal {signal!r} has no component {component!r}: {spec.fields}")
    return f"{spec.topic}.{field}"


def plot_paths(kind: str = "paper") -> dict[str, list[str]]:
    """The message paths of each plot panel of a layout kind, the XY panel's (``xy``) with
    its x path first: ``{"torques_right": ["/wmr/step.tau_eq.right", ..], ..}``."""
    out = {pid: [_path(s, c) for s, c, _ in lines] for pid, (_, lines) in KINDS[kind].items()}
    _, x, ys = XY_PLOT
    out["xy"] = [f"{VIEW.topic}.{f}[:]" for f in (x, *(y for y, _ in ys))]
    return out


def _plot(title: str, lines: tuple[PlotLine, ...]) -> dict[str, object]:
    return {
        "foxglovePanelTitle": title,
        "paths": [
            {"value": _path(s, c), "enabled": True, "timestampMethod": "headerStamp",
             "label": label}
            for s, c, label in lines
        ],
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": False,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    }  # fmt: skip


def _xy_plot() -> dict[str, object]:
    title, x, ys = XY_PLOT
    config = _plot(title, ())
    # One x path for every line: each message holds (reference, robot) in each array,
    # NaN where a line has no point, so each line is drawn against its own x.
    config["paths"] = [
        {
            "value": f"{VIEW.topic}.{y}[:]",
            "enabled": True,
            "timestampMethod": "headerStamp",
            "label": label,
        }
        for y, label in ys
    ]
    config["xAxisVal"] = "custom"
    config["xAxisPath"] = {"value": f"{VIEW.topic}.{x}[:]", "enabled": True}
    return config  # fmt: skip


def _camera() -> dict[str, object]:
    return {"foxglovePanelTitle": "Camera following the robot (wmr run --video)",
            "cameraTopic": VIDEO_TOPIC, "enabledMarkerTopics": [], "synchronize": False,
            "mode": "fit", "smooth": True, "transformMarkers": False}  # fmt: skip


def _three_d() -> dict[str, object]:
    return {
        "foxglovePanelTitle": "Robot (follows base_link)",
        "cameraState": {
            "perspective": True, "distance": 7, "phi": 55, "thetaOffset": 45, "fovy": 45,
            "near": 0.01, "far": 5000, "target": [0, 0, 0], "targetOffset": [0, 0, 0],
            "targetOrientation": [0, 0, 0, 1],
        },
        "followMode": "follow-position",
        "followTf": "base_link",
        # Frame-to-frame links and axes thin and grey: the robot and the paths stand out.
        "scene": {"transforms": {"showLabel": False, "axisScale": 0.4, "lineWidth": 0.5,
                                 "lineColor": "#80808060"}},
        "transforms": {},
        "topics": {SCENE_TOPIC: {"visible": True}},
        # No grid layer: the log's /scene draws the floor under both whole paths.
        "layers": {},
        "publish": {"type": "point", "poseTopic": "/move_base_simple/goal",
                    "pointTopic": "/clicked_point", "poseEstimateTopic": "/initialpose",
                    "poseEstimateXDeviation": 0.5, "poseEstimateYDeviation": 0.5,
                    "poseEstimateThetaDeviation": 0.26179939},
        "imageMode": {},
    }  # fmt: skip


def _column(ids: list[str]) -> Any:
    """Panels stacked top to bottom in equal shares (a mosaic tree)."""
    if len(ids) == 1:
        return ids[0]
    return {"first": ids[0], "second": _column(ids[1:]), "direction": "column",
            "splitPercentage": 100 / len(ids)}  # fmt: skip


def _row(nodes: list[Any]) -> Any:
    if len(nodes) == 1:
        return nodes[0]
    return {"first": nodes[0], "second": _row(nodes[1:]), "direction": "row",
            "splitPercentage": 100 / len(nodes)}  # fmt: skip


def layout(kind: str = "paper") -> dict[str, object]:
    """The layout as a dict (Foxglove's layout JSON): on the left the 3D panel, the camera
    and the XY plot; on the right the kind's plots, three to a column."""
    if kind not in KINDS:
        raise ValueError(f"layout kind {kind!r}: expected one of {sorted(KINDS)}")
    plots = KINDS[kind]
    configs: dict[str, Any] = {"3D!wmr": _three_d(), "ImageViewPanel!camera": _camera(),
                               "Plot!xy": _xy_plot()}  # fmt: skip
    configs.update({f"Plot!{pid}": _plot(title, lines) for pid, (title, lines) in plots.items()})
    ids = [f"Plot!{pid}" for pid in plots]
    columns = [_column(ids[i : i + 3]) for i in range(0, len(ids), 3)]
    left = {"first": "3D!wmr", "second": _column(["ImageViewPanel!camera", "Plot!xy"]),
            "direction": "column", "splitPercentage": 40}  # fmt: skip
    tree = {"first": left, "second": _row(columns), "direction": "row", "splitPercentage": 32}
    return {
        "configById": configs,
        "globalVariables": {},
        "userNodes": {},
        "linkedGlobalVariables": [],
        "playbackConfig": {"speed": 1.0},
        "layout": tree,
    }


def layout_text(kind: str = "paper") -> str:
    """The layout as JSON text (what ``wmr layout`` writes)."""
    return json.dumps(layout(kind), indent=2) + "\n"


def write_layout(
    path: str | os.PathLike[str] | IO[str], *, overwrite: bool = False, kind: str = "paper"
) -> None:
    """Write a Foxglove layout of ``kind`` (:data:`KINDS`).

    Import it in Foxglove with Layouts > Import from file.

    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is false.
    """
    text = layout_text(kind)
    if not isinstance(path, (str, os.PathLike)):
        path.write(text)
        return
    target = Path(path)
    if target.exists() and not overwrite:
        raise FileExistsError(f"refusing to overwrite existing file {str(target)!r}")
    target.write_text(text, encoding="utf-8")
