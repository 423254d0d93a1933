"""plot_run: the paper's figures as PNG files, drawn from a recorded log alone."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest

from wmr_mujoco.analysis.figures import FIGURE_FILES, plot_run
from wmr_mujoco.recording import McapRecorder, load
from wmr_mujoco.signals import SIGNALS, Signals


def smooth_step(k: int, dt: float = 0.01) -> dict[str, object]:
    """A plausible, smooth run: the robot converges onto a sinusoidal reference."""
    t = k * dt
    decay = math.exp(-t)
    q_r = np.array([0.3 + t, 0.5 + math.sin(t), math.atan(math.cos(t))])
    e = np.array([0.3, 0.5, 0.4]) * decay
    pose = q_r - e
    v_star = np.array([1.0 + 0.2 * math.cos(t), -0.5 * math.sin(t)])
    tau_d = 10.0 * math.sin(3 * t) * np.ones(2)
    return {
        "t": t,
        "pose": pose,
        "v": v_star * (1 - 0.5 * decay),
        "pose_meas": pose,
        "v_meas": v_star * (1 - 0.5 * decay),
        "wheel_angle": np.array([t, 1.1 * t]),
        "wheel_speed": np.array([1.0, 1.1]),
        "q_r": q_r,
        "v_r": v_star,
        "e": e,
        "v_star": v_star,
        "v_star_dot": np.zeros(2),
        "d_hat": 0.3 * (1 - decay),
        "s": np.array([0.1, -0.1]) * decay,
        "tau": np.array([5.0, -5.0]) * decay + tau_d,
        "tau_eq": np.zeros(2),
        "tau_fb": np.zeros(2),
        "tau_comp": np.zeros(2),
        "tau_d": tau_d,
        "tau_d_hat": 0.8 * 10.0 * math.sin(3 * t - 0.3) * np.ones(2),
        "slip": 0.0,
    }


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory, model_xml: str) -> Path:
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    steps = [smooth_step(k) for k in range(1001)]  # 10 s at 100 Hz
    arrays = {name: np.array([s[name] for s in steps], dtype=float) for name in steps[0]}
    for spec in SIGNALS:  # the plant-effect signals, off in this run: zero, as the loop logs
        shape = (len(steps), spec.width) if spec.components else (len(steps),)
        arrays.setdefault(spec.name, np.zeros(shape))
    rows = Signals.from_arrays(arrays).rows
    with McapRecorder(
        path, model_xml=model_xml, metadata={"scenario": {"name": "synthetic case"}}
    ) as rec:
        rec.record_rows(rows)
    return path


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def test_plot_run_writes_every_figure(run_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "plots"
    paths = plot_run(run_log, out)
    assert [p.name for p in paths] == list(FIGURE_FILES)
    for p in paths:
        assert p.parent == out
        width, height = png_size(p)
        assert 600 <= width <= 2000, p.name
        assert 300 <= height <= 2000, p.name
        assert p.stat().st_size > 15_000, p.name  # an empty canvas is a few kB


def test_plot_run_accepts_a_loaded_log(run_log: Path, tmp_path: Path) -> None:
    paths = plot_run(load(run_log), tmp_path, title="case (ii)")
    assert len(paths) == len(FIGURE_FILES)
    assert all(p.exists() for p in paths)


def test_figures_are_drawn_on_forked_processes_in_order() -> None:
    """``map_forked`` (what ``plot_run`` and a batch's figures use) gives ``fn``'s results
    in the items' order, computed in other processes; one item is computed here."""
    import os

    from sweep_helpers import square_and_pid

    from wmr_mujoco.plotter import map_forked

    out = map_forked(square_and_pid, list(range(7)), processes=2)
    assert [v for v, _ in out] == [x * x for x in range(7)]
    pids = {pid for _, pid in out}
    assert os.getpid() not in pids and len(pids) <= 2  # (how the two share them is theirs)
    assert map_forked(square_and_pid, [3], processes=2) == [(9, os.getpid())]
