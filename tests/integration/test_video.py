"""`wmr run --video` films the run with MuJoCo's renderer: JPEG frames on ``/camera`` in the
log at the stated rate and size, stamped in simulation time, and the same frames as H.264 in
``video.mp4`` beside it; without OpenGL the run is refused in one line, exit 2.

Real processes, a real EGL context (Mesa's software renderer here), the real encoders; the
frames are read back with Pillow and PyAV.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

av = pytest.importorskip("av", reason="PyAV (the `video` extra; `test` installs it)")

DURATION_S = 2.0
RATE_HZ = 10.0
WMR = [sys.executable, "-m", "wmr_mujoco.cli"]


@pytest.fixture(scope="module")
def filmed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("video") / "run"
    run = subprocess.run(
        [*WMR, "run", "paper-disturbance", "--video", "--no-plots", "--out", str(out),
         "--set", f"sim.duration={DURATION_S}", "--set", f"output.video_rate_hz={RATE_HZ}"],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    if run.returncode == 2 and "no OpenGL" in run.stderr:
        pytest.skip(f"no OpenGL for MuJoCo here: {run.stderr.strip()}")
    assert run.returncode == 0, run.stderr
    return out


def _frames(log: Path) -> list[tuple[int, object]]:
    from foxglove.messages import CompressedImage  # noqa: F401  (the schema's name)
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    out = []
    with open(log, "rb") as f:
        for schema, _, msg in make_reader(f).iter_messages(topics=["/camera"]):
            assert schema is not None and schema.name == "foxglove.CompressedImage"
            pool = descriptor_pool.DescriptorPool()
            for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                pool.Add(fd)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            out.append((msg.log_time, cls.FromString(msg.data)))
    return out


def test_the_log_holds_jpeg_frames_at_the_stated_rate_and_size(filmed: Path) -> None:
    from PIL import Image

    frames = _frames(filmed / "run.mcap")
    n = round(DURATION_S * RATE_HZ)
    assert len(frames) == n
    period = round(1e9 / RATE_HZ)
    assert [t for t, _ in frames] == [k * period for k in range(n)]  # simulation time
    images = []
    for t, m in frames:
        assert m.format == "jpeg" and m.frame_id == "camera"  # type: ignore[attr-defined]
        assert m.timestamp.seconds * 10**9 + m.timestamp.nanos == t  # type: ignore[attr-defined]
        img = Image.open(io.BytesIO(m.data))  # type: ignore[attr-defined]
        assert img.format == "JPEG" and img.size == (640, 360)
        images.append(np.asarray(img.convert("RGB"), dtype=float) / 255)
    # The camera follows the robot: the chassis (its blue material) fills the middle of
    # every frame, and the frames change as the robot moves and its wheels turn.
    for img in images:
        middle = img[120:240, 220:420]
        blue = (middle[..., 2] - middle[..., 0] > 0.15).mean()
        assert blue > 0.2, f"the chassis covers {blue:.0%} of the middle of a frame"
    assert np.abs(images[0] - images[-1]).mean() > 0.005


def test_the_mp4_beside_the_log_holds_the_same_frames_as_h264(filmed: Path) -> None:
    mp4 = filmed / "video.mp4"
    assert mp4.is_file() and not list(filmed.glob(".*.part"))  # renamed into place
    with av.open(str(mp4)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264"
        assert (stream.width, stream.height) == (640, 360)
        assert float(stream.average_rate) == pytest.approx(RATE_HZ)
        decoded = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
    assert len(decoded) == round(DURATION_S * RATE_HZ)
    # Frame k of the MP4 is frame k of the log, up to the two codecs' losses.
    from PIL import Image

    _, last = _frames(filmed / "run.mcap")[-1]
    jpeg = np.asarray(Image.open(io.BytesIO(last.data)).convert("RGB"), float)  # type: ignore[attr-defined]
    assert np.abs(decoded[-1].astype(float) - jpeg).mean() < 8.0  # of 255


def test_without_opengl_the_run_is_refused_in_one_line(tmp_path: Path) -> None:
    """No EGL vendor library: MuJoCo's renderer cannot start, the run does not either."""
    # MUJOCO_GL unset: the package's default, the renderer picks EGL (dm_control, which
    # probes MUJOCO_GL at import, is left alone).
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    env["__EGL_VENDOR_LIBRARY_FILENAMES"] = str(tmp_path / "none.json")
    out = tmp_path / "run"
    run = subprocess.run(
        [*WMR, "run", "paper-nominal", "--video", "--out", str(out)],
        capture_output=True, text=True, timeout=300, env=env, check=False,
    )  # fmt: skip
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wmr run: error: --video:"), run.stderr
    assert "OpenGL" in lines[0] and "Traceback" not in run.stderr
    assert not out.exists()  # refused before anything was written
