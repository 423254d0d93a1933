"""The log of a fresh `wmr run --video`, opened in the real Foxglove Studio 1.48 web app (npm
``@foxglove/studio-base``'s prebuilt bundle) in headless Chromium with the shipped layout,
looks right to a person: no problems listed, every topic there, the robot and the reference
path drawn in the 3D panel, the camera's frames in the Image panel, and every plot of the
layout (the XY plot too) holding data across the run. The same Studio connected to a live
`wmr run --live` shows data in every plot 5 s after connecting.

The file test's screenshot is the README's picture: with ``WMR_UPDATE_PICTURE=1`` it is
copied to ``docs/foxglove.png`` and the layout's hash to ``docs/foxglove.json``
(``scripts/update_foxglove_picture.sh``); ``test_recording.py`` fails when the layout no
longer matches the picture.

Needs node, Debian's chromium, ``npm ci`` in tests/js and the unpacked studio-base package
(``WMR_STUDIO_ASSETS``: its ``assets`` folder); ``.ci/run`` installs all of them. The
screenshots stay in the test's temporary folder (printed) as the run's artefacts.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from wmr_mujoco.recording import CHANNELS, REFERENCE_RGBA, TRAVELLED_RGBA, layout_text, plot_paths

pytestmark = pytest.mark.foxglove

DURATION_S = 10.0
TAU_MAX_NM = 20.0  # a saturation the paper run stays below: the limit lines in the torque plots
DOCS = Path(__file__).parents[2] / "docs"
WMR = [sys.executable, "-m", "wmr_mujoco.cli"]


@pytest.fixture(scope="module")
def studio_assets() -> Path:
    folder = os.environ.get("WMR_STUDIO_ASSETS")
    if not folder or not (Path(folder) / "index.js").is_file():
        pytest.skip("WMR_STUDIO_ASSETS (studio-base 1.48.0's assets folder) is not set: "
                    ".ci/run unpacks it where npm is")  # fmt: skip
    return Path(folder)


@pytest.fixture(scope="module")
def chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        pytest.skip("Debian's chromium is not installed (.ci/run installs it where apt works)")
    return path


def _pixels_near(img: np.ndarray, rgba: tuple[float, ...], tol: float = 0.12) -> int:
    return int((np.abs(img[..., :3] - np.asarray(rgba[:3])).max(axis=-1) < tol).sum())


def _studio(
    node_modules: Path, assets: Path, chromium: str, layout: Path, shots: Path, *source: str
) -> dict[str, Any]:
    proc = subprocess.run(
        ["node", str(node_modules.parent / "studio-check.mjs"), "--assets", str(assets),
         "--layout", str(layout), "--chromium", chromium, "--out", str(shots), *source],
        capture_output=True, text=True, timeout=900, check=False,
    )  # fmt: skip
    print(f"Foxglove Studio screenshots: {shots}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return dict(json.loads(proc.stdout))


class _Screen:
    """The screenshot, cut into the report's panels (by title)."""

    def __init__(self, report: dict[str, Any], png: Path) -> None:
        from matplotlib.image import imread

        self.img = imread(png)[..., :3]  # floats in [0, 1]
        self.panels = {p["title"]: p for p in report["panels"]}

    def crop(self, title: str) -> np.ndarray:
        panel = self.panels[title]
        scale = self.img.shape[1] / 1600  # the screenshot is the 1600 x 1000 viewport
        x0, y0 = int(panel["x"] * scale), int((panel["y"] + 30) * scale)  # below the title
        x1 = int((panel["x"] + panel["width"]) * scale)
        y1 = int((panel["y"] + panel["height"]) * scale)
        return self.img[y0:y1, x0:x1]

    def plot_width_with_data(self, title: str) -> float:
        """Share of the panel's columns holding a coloured series (not grid or text)."""
        area = self.crop(title)
        coloured = area.max(axis=-1) - area.min(axis=-1) > 0.25
        return float(coloured.any(axis=0).mean())


def _configs(layout: Path) -> dict[str, Any]:
    return dict(json.loads(layout.read_text())["configById"])


def _assert_camera_frames(screen: _Screen, configs: dict[str, Any]) -> None:
    area = screen.crop(configs["ImageViewPanel!camera"]["foxglovePanelTitle"])
    # A rendered frame: the checker floor's greys and the blue chassis, not an empty panel.
    blue = (area[..., 2] - area[..., 0] > 0.15) & (area[..., 2] > 0.25)
    assert blue.sum() > 500, "no camera frame (the blue chassis) in the Image panel"
    assert area.std() > 0.08, "the Image panel is blank"


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_foxglove_studio_shows_the_log_with_the_layout(
    tmp_path_factory: pytest.TempPathFactory,
    node_modules: Path,
    studio_assets: Path,
    chromium: str,
) -> None:
    tmp = tmp_path_factory.mktemp("foxglove")
    run = subprocess.run([*WMR, "run", "paper-disturbance", "--video", "--no-plots",
                          "--set", f"sim.duration={DURATION_S}",
                          "--set", f"controller.torque.tau_max={TAU_MAX_NM}",
                          "--out", str(tmp / "run")],
                         capture_output=True, text=True, timeout=600, check=False)  # fmt: skip
    assert run.returncode == 0, run.stderr
    layout = tmp / "layout.json"
    assert subprocess.run([*WMR, "layout", "-o", str(layout)], check=False).returncode == 0
    shots = tmp / "screenshots"
    report = _studio(node_modules, studio_assets, chromium, layout, shots,
                     "--log", str(tmp / "run" / "run.mcap"),
                     "--time", "1970-01-01T00:00:08.000000000Z")  # fmt: skip
    assert report["bootError"] is None
    assert report["pageErrors"] == []
    assert report["problemsTabFound"]
    assert "No problems found" in report["problemsText"]
    for topic in ("/tf", "/scene", "/camera", "/wmr/view", *(c.topic for c in CHANNELS)):
        assert topic in report["topicsText"], topic
    configs = _configs(layout)
    titles = {c["foxglovePanelTitle"] for c in configs.values()}
    screen = _Screen(report, shots / "studio.png")
    assert set(screen.panels) == titles

    three_d = screen.crop(configs["3D!wmr"]["foxglovePanelTitle"])
    assert _pixels_near(three_d, REFERENCE_RGBA) > 300, "no reference path in the 3D panel"
    assert _pixels_near(three_d, TRAVELLED_RGBA) > 100, "no travelled path in the 3D panel"
    bluish = (three_d[..., 2] - three_d[..., 0] > 0.15) & (three_d[..., 2] > 0.6)
    assert bluish.sum() > 2000, "no (semi-transparent blue) chassis in the 3D panel"
    dark = three_d.max(axis=-1) < 0.25
    assert dark.sum() > 300, "no (dark) wheels in the 3D panel"
    _assert_camera_frames(screen, configs)

    for pid in plot_paths():
        title = configs[f"Plot!{pid}"]["foxglovePanelTitle"]
        # Data across the run: coloured pixels in most columns of the panel.
        share = screen.plot_width_with_data(title)
        assert share > 0.6, f"plot {pid}: data in {share:.0%} of the width"

    if os.environ.get("WMR_UPDATE_PICTURE") == "1":  # scripts/update_foxglove_picture.sh
        shutil.copyfile(shots / "studio.png", DOCS / "foxglove.png")
        picture = {"layout_sha256": hashlib.sha256(layout_text().encode()).hexdigest(),
                   "panels": sorted(titles), "scenario": "paper-disturbance",
                   "duration_s": DURATION_S, "time_s": 8.0}  # fmt: skip
        (DOCS / "foxglove.json").write_text(json.dumps(picture, indent=2) + "\n")


def test_foxglove_studio_live_shows_every_plot_within_5_s(
    tmp_path_factory: pytest.TempPathFactory,
    node_modules: Path,
    studio_assets: Path,
    chromium: str,
) -> None:
    """`wmr run --live` at the live rate: Studio connected over WebSocket has data in every
    plot, and the camera's frames, 5 s after it connected."""
    tmp = tmp_path_factory.mktemp("foxglove-live")
    port = _free_port()
    proc = subprocess.Popen(
        [*WMR, "run", "paper-disturbance", "--live", "--video", "--no-plots",
         "--set", f"output.live_port={port}", "--set", "sim.duration=60",
         "--set", f"controller.torque.tau_max={TAU_MAX_NM}", "--out", str(tmp / "run")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        layout = tmp / "layout.json"
        assert subprocess.run([*WMR, "layout", "-o", str(layout)], check=False).returncode == 0
        shots = tmp / "screenshots"
        report = _studio(node_modules, studio_assets, chromium, layout, shots,
                         "--ws", f"ws://127.0.0.1:{port}", "--shot-after", "5000")  # fmt: skip
    finally:
        proc.send_signal(signal.SIGINT)  # the run stops, its log closed
        _, err = proc.communicate(timeout=120)
    assert proc.returncode in (0, 130), err
    assert report["bootError"] is None and report["pageErrors"] == []
    configs = _configs(layout)
    screen = _Screen(report, shots / "studio.png")
    for pid in plot_paths():
        title = configs[f"Plot!{pid}"]["foxglovePanelTitle"]
        share = screen.plot_width_with_data(title)
        assert share > 0.3, f"live plot {pid}: data in {share:.0%} of the width after 5 s"
    _assert_camera_frames(screen, configs)
