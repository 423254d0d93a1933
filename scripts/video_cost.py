"""What `wmr run --video` costs: milliseconds a frame, megabytes a minute, and the whole run's
time with and without it.

    python scripts/video_cost.py [--duration 60] [--scenario paper-disturbance]

- ms a frame: the camera alone (:class:`wmr_mujoco.recording.video.VideoRecorder`) on the
  rows of a run: posing the model, MuJoCo's offscreen render (EGL; Mesa's software renderer
  where there is no GPU), reading the pixels back, the JPEG for the log and the H.264 frame
  for the MP4; and each part alone;
- MB a minute of simulated time: the ``/camera`` messages in the log, and ``video.mp4``;
- the whole `wmr run` (a real process, as a user runs it, figures off) with and without
  ``--video``, wall-clock seconds. The camera runs in the log's writer process, beside the
  simulation: on a machine with a free core it adds little to the run.

Wall-clock numbers depend on the machine and on what else runs on it: the script prints the
load average next to them.
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _whole_run(scenario: str, duration: float, out: Path, video: bool) -> float:
    cmd = [sys.executable, "-m", "wmr_mujoco.cli", "run", scenario, "--no-plots",
           "--set", f"sim.duration={duration}", "--out", str(out)]  # fmt: skip
    if video:
        cmd.append("--video")
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - start


def _camera_bytes(log: Path) -> int:
    from mcap.reader import make_reader

    with open(log, "rb") as f:
        return sum(len(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/camera"]))


def _per_frame(scenario: str, duration: float, frames: int, tmp: Path) -> dict[str, float]:
    from PIL import Image

    from wmr_mujoco import config, runner
    from wmr_mujoco.recording.scene import RobotGeometry
    from wmr_mujoco.recording.video import VideoOptions, VideoRecorder

    scn = config.load(scenario, [f"sim.duration={min(duration, 20.0)}"])
    rows = runner.run(scn).result.signals.rows
    parts = runner.build(scn)
    model = parts.plant.model
    cam = VideoRecorder(model, RobotGeometry.from_model(model),
                        VideoOptions(mp4=str(tmp / "cost.mp4")),
                        reference_path=parts.reference.path(scn.sim.duration))  # fmt: skip
    picks = rows[np.linspace(0, len(rows) - 1, frames).astype(int)]
    cam.frame(picks[0], 0)  # warm up: the first frame compiles shaders
    t0 = time.perf_counter()
    for i, row in enumerate(picks):
        cam.frame(row, i)
    whole = (time.perf_counter() - t0) / frames
    t0 = time.perf_counter()
    images = [cam.render(row) for row in picks]
    render = (time.perf_counter() - t0) / frames
    t0 = time.perf_counter()
    for img in images:
        Image.fromarray(img).save(io.BytesIO(), format="JPEG", quality=cam.options.jpeg_quality)
    jpeg = (time.perf_counter() - t0) / frames
    cam.close()
    return {"frame": whole * 1e3, "render": render * 1e3, "jpeg": jpeg * 1e3,
            "h264 and the rest": (whole - render - jpeg) * 1e3}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="paper-disturbance")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    parser.add_argument("--frames", type=int, default=100, help="frames timed for ms a frame")
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        parts = _per_frame(args.scenario, args.duration, args.frames, tmp)
        print(f"ms a frame (640 x 360): {parts['frame']:.1f} = render {parts['render']:.1f}"
              f" + JPEG {parts['jpeg']:.1f} + H.264 and the rest "
              f"{parts['h264 and the rest']:.1f}")  # fmt: skip
        plain = _whole_run(args.scenario, args.duration, tmp / "plain", video=False)
        filmed = _whole_run(args.scenario, args.duration, tmp / "video", video=True)
        per_minute = 60.0 / args.duration / 1e6
        camera = _camera_bytes(tmp / "video" / "run.mcap") * per_minute
        mp4 = (tmp / "video" / "video.mp4").stat().st_size * per_minute
        log_plain = (tmp / "plain" / "run.mcap").stat().st_size * per_minute
        print(
            f"MB a minute of simulated time: /camera in the log {camera:.2f} "
            f"(the log without video: {log_plain:.2f}), video.mp4 {mp4:.2f}"
        )
        print(
            f"whole run, {args.scenario}, {args.duration:g} s simulated: "
            f"{plain:.1f} s without video, {filmed:.1f} s with --video "
            f"(+{filmed - plain:.1f} s, x{filmed / plain:.2f})"
        )
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
