"""Recorders: the MCAP log of a run, its writer process, and the live Foxglove view.

Every recorder takes the step loop's blocks of rows (:meth:`record_rows`, rows of shape
``(k, WIDTH)`` in the layout of :data:`~wmr_mujoco.signals.SIGNALS`) and publishes, on a
private foxglove-sdk context,

- the per-step channels of :mod:`wmr_mujoco.recording.channels` (one message per row and
  topic, CDR), every row;
- ``/tf`` (``foxglove.FrameTransforms``) and ``/wmr/view`` (:mod:`.views`: what the layout
  plots beyond the row) at ``display_rate_hz`` and ``/scene`` (``foxglove.SceneUpdate``) at
  ``scene_rate_hz`` of simulated time, from :mod:`wmr_mujoco.recording.scene`;
- with ``video``, ``/camera`` (``foxglove.CompressedImage``) at its rate, and an MP4
  (:mod:`.video`).

Every timestamp is simulation time in nanoseconds from t = 0 (``log_time = publish_time``;
the ``timestamp`` and ``header.stamp`` fields inside the messages equal it).

:class:`McapRecorder` writes the file in this process; :mod:`.writer`'s
``BackgroundMcapRecorder`` sends the rows down a pipe to a writer process that runs a
:class:`McapRecorder` (the encoding
and the compression then cost the step loop nothing but a copy); :class:`LiveStreamer`
serves the same channels on a Foxglove WebSocket server (:mod:`.live`: the per-step
channels decimated to the live rate, the simulation time broadcast, paced to wall-clock
time).
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from collections.abc import Mapping
from importlib import metadata as importlib_metadata
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wmr_mujoco.interrupts import deferred_interrupts
from wmr_mujoco.recording.channels import (
    CHANNELS,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    encode,
    encode_channel,
    stamps_ns,
)
from wmr_mujoco.recording.live import LiveOptions, LiveServer
from wmr_mujoco.recording.mcapfile import McapFile
from wmr_mujoco.recording.scene import RobotGeometry, Scene, compile_model
from wmr_mujoco.recording.video import VIDEO_TOPIC, VideoOptions, VideoRecorder
from wmr_mujoco.recording.views import VIEW, view_values
from wmr_mujoco.signals import SIGNALS, WIDTH, RecorderError

if TYPE_CHECKING:
    from foxglove import Schema

__all__ = [
    "FORMAT",
    "SCENE_TOPIC",
    "TF_TOPIC",
    "LiveOptions",
    "LiveStreamer",
    "LogWriterError",
    "McapRecorder",
]

FORMAT = "wmr-mcap/2"
"""Value of the ``format`` key of the ``wmr.recording`` metadata record of this writer."""
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
_NS = 1_000_000_000


class LogWriterError(RecorderError):
    """The log writer process ended before the log was closed (the message says how)."""


def _check_rows(rows: NDArray[np.float64]) -> NDArray[np.float64]:
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != WIDTH:
        raise ValueError(f"rows must have shape (k, {WIDTH}), got {rows.shape}")
    return rows


def _geometry(model: Any, model_xml: str, d: float | None) -> RobotGeometry:
    return RobotGeometry.from_model(model if model is not None else compile_model(model_xml), d=d)


def _visual_schemas(video: bool) -> dict[str, Schema]:
    """The protobuf schemas of the channels whose messages come encoded, by topic."""
    from foxglove import Schema
    from foxglove.messages import CompressedImage, FrameTransforms, SceneUpdate

    classes: dict[str, Any] = {TF_TOPIC: FrameTransforms, SCENE_TOPIC: SceneUpdate}
    if video:
        classes[VIDEO_TOPIC] = CompressedImage
    out = {}
    for topic, cls in classes.items():
        schema = cls.get_schema()
        out[topic] = Schema(name=schema.name, encoding="protobuf", data=bytes(schema.data))
    return out


class _Publisher:
    """Shared machinery: the scene, the camera, the encoding of a block, the sinks.

    A block of rows is encoded once (:func:`~wmr_mujoco.recording.channels.encode`); the
    file sink (:meth:`_write_block`, :meth:`_write_visual`: :class:`McapRecorder`) takes it
    whole, the live sink (:class:`~wmr_mujoco.recording.live.LiveServer`) the steps due at
    its rate, each after its time is broadcast, paced to wall-clock time.
    """

    def __init__(
        self,
        *,
        geometry: RobotGeometry,
        display_rate_hz: float,
        scene_rate_hz: float,
        reference_path: ArrayLike | None,
        max_path_points: int,
        live: LiveOptions | None,
        tau_max: float = 0.0,
        video: VideoOptions | None = None,
        model: Any = None,
        model_xml: str = "",
    ) -> None:
        for name, rate in (("display_rate_hz", display_rate_hz), ("scene_rate_hz", scene_rate_hz)):
            if not (math.isfinite(rate) and rate > 0):
                raise ValueError(f"{name} must be finite and > 0, got {rate!r}")
        self.geometry = geometry
        self._closed = False
        self._rows = 0
        self._tau_max = float(tau_max)
        self._scene = Scene(
            geometry, reference_path=reference_path, max_path_points=max_path_points
        )
        self._tf_period = max(1, round(_NS / display_rate_hz))
        self._scene_period = max(1, round(_NS / scene_rate_hz))
        self._next_tf = -1
        self._next_scene = -1
        self._next_frame = -1 if video is not None else 2**63 - 1
        self._camera: VideoRecorder | None = None
        self._server: LiveServer | None = None
        if video is not None:
            self._camera = VideoRecorder(
                model if model is not None else compile_model(model_xml), geometry, video,
                reference_path=reference_path,
            )  # fmt: skip
            self._frame_period = self._camera.period_ns
        if live is not None:
            try:
                self._server = LiveServer(
                    live, (*CHANNELS, VIEW), _visual_schemas(video is not None)
                )
            except BaseException:
                self._close_camera()
                raise

    @property
    def rows(self) -> int:
        """Rows recorded so far: exactly the steps the log holds."""
        return self._rows

    def record_rows(self, rows: NDArray[np.float64]) -> None:
        """Log a block of consecutive control steps, shape ``(k, WIDTH)``.

        Raises:
            RuntimeError: the recorder is closed.
            ValueError: wrong shape, or a time that is negative or not finite.
        """
        if self._closed:
            raise RuntimeError("record_rows() on a closed recorder")
        rows = _check_rows(rows)
        if not len(rows):
            return
        stamps = stamps_ns(rows[:, 0])
        blocks = encode(rows, stamps)
        self._write_block(stamps, blocks)
        st: list[int] = stamps.tolist()
        server = self._server
        if server is None:
            if st[-1] >= min(self._next_tf, self._next_scene, self._next_frame):
                for i, t_ns in enumerate(st):
                    if t_ns >= self._next_tf or t_ns >= self._next_scene or (
                            t_ns >= self._next_frame):  # fmt: skip
                        self._visuals(rows[i], t_ns)
        else:
            # Live: the steps due at the live rate, each after its time, so Foxglove's clock
            # moves with the messages; the visuals at their own rates.
            logs = [(server.logs[ch.topic], ch.message_size, data)
                    for ch, data in zip(CHANNELS, blocks, strict=True)]  # fmt: skip
            for i, t_ns in enumerate(st):
                if server.due(t_ns):
                    for log, size, data in logs:
                        log(data[i * size : (i + 1) * size], t_ns)
                    view = view_values(rows[i : i + 1], self._tau_max)
                    server.logs[VIEW.topic](encode_channel(VIEW, view, stamps[i : i + 1]), t_ns)
                self._visuals(rows[i], t_ns)
        self._rows += len(rows)

    def _write_block(self, stamps: NDArray[np.int64], blocks: list[bytes]) -> None:
        """The file sink's part of a block (none without a file)."""

    def _write_visual(self, topic: str, data: bytes, t_ns: int) -> None:
        """The file sink's part of a /tf, /wmr/view, /scene or /camera message (none
        without a file)."""

    def _visuals(self, row: NDArray[np.float64], t_ns: int) -> None:
        messages = []
        if t_ns >= self._next_tf:
            self._next_tf = (t_ns // self._tf_period + 1) * self._tf_period
            tf = self._scene.tf(row, t_ns)
            if tf is not None:
                messages.append((TF_TOPIC, tf))
            view = view_values(row.reshape(1, -1), self._tau_max)
            stamp = np.array([t_ns], np.int64)
            self._write_visual(VIEW.topic, encode_channel(VIEW, view, stamp), t_ns)
        if t_ns >= self._next_scene:
            self._next_scene = (t_ns // self._scene_period + 1) * self._scene_period
            messages.append((SCENE_TOPIC, self._scene.scene(t_ns)))
        if t_ns >= self._next_frame and self._camera is not None:
            self._next_frame = (t_ns // self._frame_period + 1) * self._frame_period
            frame = self._camera.frame(row, t_ns)
            if frame is not None:
                messages.append((VIDEO_TOPIC, frame))
        for topic, data in messages:
            self._write_visual(topic, data, t_ns)
            if self._server is not None:
                self._server.logs[topic](data, t_ns)

    def _close_camera(self) -> None:
        if self._camera is not None:
            camera, self._camera = self._camera, None
            camera.close()

    # The step loop of the plain Python path hands rows one at a time.
    def record_row(self, row: NDArray[np.float64]) -> None:
        """Log one control step given as its row (``WIDTH`` floats)."""
        self.record_rows(np.asarray(row, dtype=np.float64).reshape(1, -1))

    @property
    def port(self) -> int | None:
        """TCP port of the live WebSocket server, or None without one."""
        return None if self._server is None else self._server.port

    def _stop_server(self) -> None:
        if self._server is not None:
            server, self._server = self._server, None
            server.stop()

    def close(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def __enter__(self) -> _Publisher:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Always finalise, on a normal end, on an exception and on KeyboardInterrupt.
        self.close()


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("wmr-mujoco", "mujoco", "numpy", "foxglove-sdk", "mcap"):
        try:
            out[dist] = importlib_metadata.version(dist)
        except importlib_metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _metadata_records(
    metadata: Mapping[str, Mapping[str, Any]] | Mapping[str, Any] | None,
) -> dict[str, dict[str, str]]:
    """Normalise the caller's metadata to ``{record name: {key: str}}``."""

    def text(name: str, key: str, value: Any) -> str:
        if isinstance(value, str):
            return value
        if isinstance(value, (bool, int, float)):
            return json.dumps(value)  # repr-exact floats, true/false for booleans
        raise TypeError(
            f"metadata[{name!r}][{key!r}] must be a string or number, got {type(value)}"
        )

    if not metadata:
        return {}
    values = list(metadata.values())
    if all(isinstance(v, Mapping) for v in values):
        return {
            str(name): {str(k): text(str(name), str(k), v) for k, v in rec.items()}
            for name, rec in metadata.items()
        }
    if any(isinstance(v, Mapping) for v in values):
        raise TypeError("metadata must map names to records, or keys to strings, not a mix")
    return {"wmr": {str(k): text("wmr", str(k), v) for k, v in metadata.items()}}


_MEDIA_TYPES = {
    ".toml": "application/toml",
    ".xml": "application/xml",
    ".json": "application/json",
    ".txt": "text/plain",
    ".csv": "text/csv",
    ".py": "text/x-python",
}


def signal_table() -> str:
    """The signal table as JSON (name, components, unit, topic): the file's own layout."""
    return json.dumps(
        [
            {"name": s.name, "components": list(s.components), "unit": s.unit, "topic": s.topic}
            for s in SIGNALS
        ]
    )


class McapRecorder(_Publisher):
    """Record a run to an indexed MCAP file (optionally also streaming it live).

    Use as a context manager: the file is finalised (summary, chunk and message indexes)
    on a normal end, on an exception and on Ctrl-C. While recording, the chunk in progress
    is finished and flushed to disk every ``flush_interval_s`` of wall time, so after a hard
    kill :func:`~wmr_mujoco.recording.recover` rebuilds an indexed file from all but the
    last moments.

    Args:
        path: the ``.mcap`` file to create.
        model_xml: the MJCF of the plant; attached to the file as ``model.xml`` (and
            compiled for the robot's shapes when ``model`` is not given).
        model: the compiled ``mujoco.MjModel`` of ``model_xml`` (the plant's, when it has one).
        geometry: the robot's frames and shapes, already read from the model (the writer
            process gets these instead of a model).
        metadata: either ``{record name: {key: value}}`` or ``{key: value}`` (one record
            named ``wmr``); values are strings (numbers are accepted and written as JSON).
            A ``versions`` record and a ``wmr.recording`` record (format, rates, geometry,
            the signal table) are added.
        attachments: ``{file name: bytes}``, e.g. ``{"scenario.toml": ...}``.
        display_rate_hz: rate of ``/tf`` (simulated time); the first row always goes out.
        scene_rate_hz: rate of ``/scene``. Each scene message repeats the whole paths (so
            seeking works), which is why it has its own, lower rate.
        overwrite: replace an existing file instead of raising ``FileExistsError``.
        d: distance P0 -> Pc (m) used to place ``base_link``; default: the ``Pc`` site.
        reference_path: optional ``(N, 2)`` points of the whole reference path of Pc (m),
            drawn from the start; without it the path is drawn as the reference advances.
        max_path_points: bound on the points of each drawn path (older points are thinned).
        chunk_size: target uncompressed chunk size (bytes).
        flush_interval_s: wall-clock seconds between forced chunk flushes.
        live: also serve the same channels on a Foxglove WebSocket server, paced.
        tau_max: the controller's torque saturation (N m, 0: none), drawn from ``/wmr/view``.
        video: film the run (``/camera`` and an MP4, :mod:`.video`).

    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is false.
        ValueError: bad rates, or a model without ``chassis`` / ``Pc``.
        VideoError: ``video`` asked for where there is no OpenGL or encoder.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        model_xml: str,
        model: Any = None,
        geometry: RobotGeometry | None = None,
        metadata: Mapping[str, Mapping[str, Any]] | Mapping[str, Any] | None = None,
        attachments: Mapping[str, bytes] | None = None,
        display_rate_hz: float = 50.0,
        scene_rate_hz: float = 5.0,
        overwrite: bool = False,
        d: float | None = None,
        reference_path: ArrayLike | None = None,
        max_path_points: int = 1000,
        chunk_size: int = 1024 * 1024,
        flush_interval_s: float = 1.0,
        live: LiveOptions | None = None,
        tau_max: float = 0.0,
        video: VideoOptions | None = None,
    ) -> None:
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise FileExistsError(f"refusing to overwrite existing log {str(self.path)!r}")
        records = _metadata_records(metadata)  # validate before creating anything
        super().__init__(
            geometry=geometry or _geometry(model, model_xml, d),
            display_rate_hz=display_rate_hz,
            scene_rate_hz=scene_rate_hz,
            reference_path=reference_path,
            max_path_points=max_path_points,
            live=live,
            tau_max=tau_max,
            video=video,
            model=model,
            model_xml=model_xml,
        )
        try:
            self._file = McapFile(self.path, chunk_size=chunk_size, overwrite=overwrite)
        except BaseException:
            self._stop_server()
            self._close_camera()
            raise
        f = self._file
        self._ids = []
        for ch in CHANNELS:
            sid = f.add_schema(ch.schema_name, SCHEMA_ENCODING, ch.schema.encode())
            self._ids.append(f.add_channel(ch.topic, MESSAGE_ENCODING, sid))
        sid = f.add_schema(VIEW.schema_name, SCHEMA_ENCODING, VIEW.schema.encode())
        self._visual_ids = {VIEW.topic: f.add_channel(VIEW.topic, MESSAGE_ENCODING, sid)}
        for topic, schema in _visual_schemas(video is not None).items():
            sid = f.add_schema(schema.name, schema.encoding, bytes(schema.data))
            self._visual_ids[topic] = f.add_channel(topic, "protobuf", sid)
        g = self.geometry
        records["versions"] = {**records.get("versions", {}), **_versions()}
        records["wmr.recording"] = {
            "format": FORMAT,
            "display_rate_hz": json.dumps(float(display_rate_hz)),
            "scene_rate_hz": json.dumps(float(scene_rate_hz)),
            "d_m": json.dumps(g.d),
            "pc_local_m": json.dumps(list(g.pc_local)),
            "signals": signal_table(),
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        if video is not None:
            records["wmr.recording"]["video"] = json.dumps(
                {"topic": VIDEO_TOPIC, "rate_hz": video.rate_hz, "width": video.width,
                 "height": video.height, "format": "jpeg"}
            )  # fmt: skip
        for name, rec in records.items():
            f.add_metadata(name, rec)
        files = dict(attachments or {})
        files.setdefault("model.xml", model_xml.encode())
        for name, data in files.items():
            media = _MEDIA_TYPES.get(Path(name).suffix.lower(), "application/octet-stream")
            f.add_attachment(name, media, bytes(data))
        # Metadata and attachments reach the disk before the first message, so a killed
        # run still explains itself.
        f.flush()
        self._flush_interval = flush_interval_s
        self._next_flush = time.monotonic() + flush_interval_s

    def _write_block(self, stamps: NDArray[np.int64], blocks: list[bytes]) -> None:
        self._file.add_block(self._ids, stamps, blocks)

    def _write_visual(self, topic: str, data: bytes, t_ns: int) -> None:
        self._file.add_message(self._visual_ids[topic], t_ns, data)

    def record_rows(self, rows: NDArray[np.float64]) -> None:
        """Log a block of steps (see :meth:`_Publisher.record_rows`)."""
        super().record_rows(rows)
        now = time.monotonic()
        if now >= self._next_flush:
            self._file.flush()
            self._next_flush = now + self._flush_interval

    def flush(self) -> None:
        """Finish the current chunk and write it to disk."""
        if not self._closed:
            self._file.flush()

    def close(self) -> None:
        """Finalise the file (summary and indexes) and stop a live server; idempotent."""
        if self._closed:
            return
        self._closed = True
        with deferred_interrupts():
            try:
                self._file.close()
            finally:
                self._stop_server()
                self._close_camera()

    def __enter__(self) -> McapRecorder:
        return self


class LiveStreamer(_Publisher):
    """Stream a run to Foxglove over WebSocket, paced to ``live.speed`` (no file).

    Same channels and arguments as :class:`McapRecorder`; connect Foxglove to
    ``ws://HOST:PORT``. The server advertises the ``time`` capability and broadcasts the
    simulation time of every step. For a live run that is also recorded, pass ``live=`` to
    :class:`McapRecorder` instead: both sinks then share one context and one encoding.
    """

    def __init__(
        self,
        *,
        model_xml: str,
        model: Any = None,
        live: LiveOptions | None = None,
        display_rate_hz: float = 50.0,
        scene_rate_hz: float = 5.0,
        d: float | None = None,
        reference_path: ArrayLike | None = None,
        max_path_points: int = 1000,
        tau_max: float = 0.0,
        video: VideoOptions | None = None,
    ) -> None:
        super().__init__(
            geometry=_geometry(model, model_xml, d),
            display_rate_hz=display_rate_hz,
            scene_rate_hz=scene_rate_hz,
            reference_path=reference_path,
            max_path_points=max_path_points,
            live=live or LiveOptions(),
            tau_max=tau_max,
            video=video,
            model=model,
            model_xml=model_xml,
        )

    def close(self) -> None:
        """Stop the server; idempotent."""
        if not self._closed:
            self._closed = True
            self._stop_server()
            self._close_camera()

    def __enter__(self) -> LiveStreamer:
        return self
