"""The run on camera: MuJoCo's own renderer draws the robot in its world from the logged rows,
offscreen, into the log (``/camera``) and into an MP4 beside it.

A frame is drawn from a row, not from the running simulation: a private ``MjData`` of the
plant's model is posed as the row says (the chassis from the logged pose of Pc, its height,
roll and pitch; the wheel angles; the payload's centre and yaw), then ``mj_kinematics`` and
the renderer. So the step loop is untouched, the writer process can render while the
simulation runs on the other core, and the analytic plant's run is filmed the same way.
What the row does not hold keeps the model's pose: the caster swivels and the payload's roll
and pitch. The reference path (orange) and the travelled path (red) are drawn into the
scene as lines, as in the 3D panel.

The camera follows the robot (it looks at P0 from a fixed direction and distance, like the
layout's 3D panel). Shadows and reflections are off: with Mesa's software OpenGL they cost
three times the rest of a frame.

Frames go into the log as ``foxglove.CompressedImage`` (JPEG), which Foxglove's Image panel
shows (Foxglove Studio 1.48 too; it has no decoder for ``foxglove.CompressedVideo``), and
into ``video.mp4`` (H.264, PyAV's bundled libx264), written under a temporary name and
renamed when the log closes.

The OpenGL backend is MuJoCo's: ``MUJOCO_GL`` if set to one (``egl``, ``osmesa``, ``glfw``),
else EGL (headless; Mesa's software renderer where there is no GPU). Without one,
:class:`VideoError` says so in one line.
"""

from __future__ import annotations

import io
import itertools
import math
import os
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wmr_mujoco.recording.scene import (
    REFERENCE_RGBA,
    TRAVELLED_RGBA,
    RobotGeometry,
    base_pose,
    payload_pose,
)
from wmr_mujoco.signals import COLUMNS, SPECS

__all__ = ["VIDEO_TOPIC", "VideoError", "VideoOptions", "VideoRecorder", "check_video"]

VIDEO_TOPIC = "/camera"
CAMERA_FRAME = "camera"
_PATH_SEGMENTS = 400  # most line segments drawn for each path
_NS = 1_000_000_000
_DISABLED = ("", "disable", "disabled", "off", "false", "0")


class VideoError(RuntimeError):
    """The video cannot be made here (no OpenGL for MuJoCo, no H.264 encoder): one line."""


@dataclass(frozen=True)
class VideoOptions:
    """What the camera records.

    Attributes:
        rate_hz: frames per second of simulated time.
        width, height: frame size (px), even (H.264), within the model's offscreen buffer.
        mp4: the MP4 file to write, or None for the log's frames only.
        distance_m, azimuth_deg, elevation_deg: where the camera sits relative to P0.
        jpeg_quality: JPEG quality of the log's frames (1-95).
    """

    rate_hz: float = 10.0
    width: int = 640
    height: int = 360
    mp4: str | None = None
    distance_m: float = 4.5
    azimuth_deg: float = 135.0
    elevation_deg: float = -30.0
    jpeg_quality: int = 85

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"video rate_hz must be finite and > 0, got {self.rate_hz!r}")
        for name, v in (("width", self.width), ("height", self.height)):
            if v < 16 or v % 2:
                raise ValueError(f"video {name} must be an even number of pixels >= 16, got {v}")


def _gl_context(width: int, height: int) -> Any:
    """A current OpenGL context of MuJoCo's backend for ``MUJOCO_GL`` (EGL unless it names
    another), or :class:`VideoError`."""
    backend = os.environ.get("MUJOCO_GL", "").strip().lower()
    backend = "egl" if backend in _DISABLED else backend
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        elif backend == "glfw":
            from mujoco.glfw import GLContext
        else:
            raise VideoError(f"--video: MUJOCO_GL={backend!r}: expected egl, osmesa or glfw")
        context = GLContext(width, height)
        context.make_current()
    except VideoError:
        raise
    except Exception as exc:
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise VideoError(
            f"--video: MuJoCo's offscreen renderer has no OpenGL (MUJOCO_GL={backend}: "
            f"{reason}); install Mesa's EGL (Debian: libegl1 libgl1-mesa-dri) or run "
            "without --video"
        ) from None
    return context


def _encoder() -> Any:
    try:
        import av
    except ImportError:
        raise VideoError("--video: the MP4 needs PyAV (pip install 'wmr-mujoco[video]')") from None
    return av


def check_video(model: Any, options: VideoOptions) -> None:
    """Raise :class:`VideoError` (one line) if this process cannot film ``model``:
    no OpenGL, no H.264 encoder, or a frame larger than the model's offscreen buffer."""
    _encoder()
    buf_w, buf_h = model.vis.global_.offwidth, model.vis.global_.offheight
    if options.width > buf_w or options.height > buf_h:
        raise VideoError(
            f"--video: a {options.width} x {options.height} frame exceeds the model's "
            f"offscreen buffer ({buf_w} x {buf_h})"
        )
    _gl_context(16, 16).free()


_WHEEL_ANGLE = {c: COLUMNS["wheel_angle"].start + i
                for i, c in enumerate(SPECS["wheel_angle"].components)}  # fmt: skip
_POSE = COLUMNS["pose"]


class VideoRecorder:
    """Renders frames of rows and encodes them (JPEG for the log, H.264 for the MP4).

    Args:
        model: the compiled ``mujoco.MjModel`` of the plant.
        geometry: the robot as the scene reads it (Pc in ``base_link``, base height).
        options: rate, size, camera, MP4 path.
        reference_path: ``(N, 2)`` points of the reference path of Pc, drawn from the start.

    Raises:
        VideoError: no OpenGL or no encoder.
    """

    def __init__(
        self,
        model: Any,
        geometry: RobotGeometry,
        options: VideoOptions,
        *,
        reference_path: ArrayLike | None = None,
    ) -> None:
        import mujoco

        check_video(model, options)
        self.options = options
        self.period_ns = max(1, round(_NS / options.rate_hz))
        self.frames = 0
        self._geometry = geometry
        self._model = model
        self._data = mujoco.MjData(model)
        # MuJoCo's renderer, as mujoco.Renderer sets it up, on a context of our choosing.
        self._context: Any = _gl_context(options.width, options.height)
        self._scene = mujoco.MjvScene(model, maxgeom=10_000)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._mjr: Any = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._rect = mujoco.MjrRect(0, 0, options.width, options.height)
        self._pixels = np.empty((options.height, options.width, 3), np.uint8)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.distance = options.distance_m
        self._camera.azimuth = options.azimuth_deg
        self._camera.elevation = options.elevation_deg
        self._root = int(model.joint("root").qposadr[0])
        self._wheels = {c: int(model.joint(f"wheel_{c}").qposadr[0]) for c in _WHEEL_ANGLE}
        has_payload = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "payload") >= 0
        self._payload = int(model.joint("payload").qposadr[0]) if has_payload else None
        pts = np.empty((0, 2)) if reference_path is None else np.asarray(reference_path, float)
        pts = pts[np.all(np.isfinite(pts[:, :2]), axis=1), :2] if len(pts) else pts
        self._reference = pts[:: max(1, math.ceil(len(pts) / _PATH_SEGMENTS))]
        self._travelled: list[tuple[float, float]] = []
        self._mp4: Any = None
        if options.mp4 is not None:
            self._open_mp4(Path(options.mp4))

    def _open_mp4(self, path: Path) -> None:
        av = _encoder()
        self._mp4_path = path
        self._mp4_tmp = path.with_name(f".{path.name}.part")
        self._mp4 = av.open(str(self._mp4_tmp), "w", format="mp4")
        rate = Fraction(self.options.rate_hz).limit_denominator(1000)
        stream = self._mp4.add_stream("libx264", rate=rate)
        stream.width, stream.height = self.options.width, self.options.height
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": "23", "preset": "veryfast"}
        self._stream = stream

    def render(self, row: NDArray[np.float64]) -> NDArray[np.uint8] | None:
        """The frame of one row, ``(height, width, 3)`` RGB, or None if its pose is not
        finite."""
        import mujoco

        pose = base_pose(row, self._geometry)
        if pose is None:
            return None
        qpos = self._data.qpos
        (x0, y0, z), q = pose
        qpos[self._root : self._root + 7] = (x0, y0, z, *q)
        for c, col in _WHEEL_ANGLE.items():
            if math.isfinite(row[col]):
                qpos[self._wheels[c]] = row[col]
        if self._payload is not None and (payload := payload_pose(row)) is not None:
            qpos[self._payload : self._payload + 7] = (*payload[0], *payload[1])
        mujoco.mj_kinematics(self._model, self._data)
        self._camera.lookat[:] = (x0, y0, z)
        mujoco.mjv_updateScene(self._model, self._data, self._option, self._perturb,
                               self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene)  # fmt: skip
        x, y = float(row[_POSE][0]), float(row[_POSE][1])
        if math.isfinite(x) and math.isfinite(y):
            self._travelled.append((x, y))
            if len(self._travelled) > 2 * _PATH_SEGMENTS:
                del self._travelled[1::2]
        self._draw_path(self._reference, REFERENCE_RGBA, 5.0)
        self._draw_path(self._travelled, TRAVELLED_RGBA, 3.0)
        mujoco.mjr_render(self._rect, self._scene, self._mjr)
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._mjr)
        return np.flipud(self._pixels).copy()  # OpenGL's rows run bottom-up

    def _draw_path(self, points: Any, rgba: tuple[float, ...], width_px: float) -> None:
        """The path as line segments just above the floor, in the renderer's scene."""
        import mujoco

        scene = self._scene
        color = np.asarray(rgba, np.float32)
        a = np.zeros(3)
        b = np.zeros(3)
        for (x1, y1), (x2, y2) in itertools.pairwise(points):
            if scene.ngeom >= scene.maxgeom:
                return
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3),
                                np.zeros(9), color)  # fmt: skip
            a[:] = x1, y1, 0.02
            b[:] = x2, y2, 0.02
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width_px, a, b)
            scene.ngeom += 1

    def frame(self, row: NDArray[np.float64], t_ns: int) -> bytes | None:
        """Render one row: its frame goes into the MP4, and the encoded
        ``foxglove.CompressedImage`` (JPEG) is returned for the log (None: no pose)."""
        from foxglove.messages import CompressedImage, Timestamp
        from PIL import Image

        img = self.render(row)
        if img is None:
            return None
        if self._mp4 is not None:
            import av

            video_frame = av.VideoFrame.from_ndarray(img, format="rgb24")
            video_frame.pts = self.frames
            self._mp4.mux(self._stream.encode(video_frame))
        self.frames += 1
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="JPEG", quality=self.options.jpeg_quality)
        sec, nsec = divmod(t_ns, _NS)
        return bytes(
            CompressedImage(timestamp=Timestamp(sec, nsec), frame_id=CAMERA_FRAME,
                            data=buf.getvalue(), format="jpeg").encode()
        )  # fmt: skip

    def close(self) -> None:
        """Finish the MP4 (renamed into place if it holds a frame) and free the renderer;
        idempotent."""
        if self._mp4 is not None:
            mp4, self._mp4 = self._mp4, None
            try:
                mp4.mux(self._stream.encode(None))
            finally:
                mp4.close()
            if self.frames:
                os.replace(self._mp4_tmp, self._mp4_path)
            else:
                self._mp4_tmp.unlink(missing_ok=True)
        if self._mjr is not None:
            self._mjr.free()
            self._mjr = None
        if self._context is not None:
            self._context.free()
            self._context = None
