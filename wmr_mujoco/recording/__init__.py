"""The MCAP log of a run, its live view in Foxglove, crash recovery and reading logs back.

- :mod:`~wmr_mujoco.recording.channels`: the per-step channels, derived from the signal
  table (CDR, one message per control step and topic);
- :mod:`~wmr_mujoco.recording.scene`: the robot from its compiled ``MjModel``, ``/tf`` and
  ``/scene``;
- :mod:`~wmr_mujoco.recording.recorder`: :class:`McapRecorder` and :class:`LiveStreamer`;
  :mod:`~wmr_mujoco.recording.writer`: its writer process (:class:`BackgroundMcapRecorder`);
  :mod:`~wmr_mujoco.recording.live`: the live server;
- :mod:`~wmr_mujoco.recording.views`: ``/wmr/view``, what the layout plots beyond the row;
- :mod:`~wmr_mujoco.recording.video`: the camera (``/camera``, ``video.mp4``);
- :mod:`~wmr_mujoco.recording.reader`: :func:`load`;
- :mod:`~wmr_mujoco.recording.recover`: :func:`recover` of a cut file;
- :mod:`~wmr_mujoco.recording.layout`: the shipped Foxglove layout.
"""

from __future__ import annotations

from wmr_mujoco.recording.channels import CHANNELS, ChannelSpec
from wmr_mujoco.recording.layout import layout_text, plot_paths, write_layout
from wmr_mujoco.recording.live import LiveOptions
from wmr_mujoco.recording.reader import ChannelData, Log, LogError, load
from wmr_mujoco.recording.recorder import (
    FORMAT,
    SCENE_TOPIC,
    TF_TOPIC,
    LiveStreamer,
    LogWriterError,
    McapRecorder,
)
from wmr_mujoco.recording.recover import recover
from wmr_mujoco.recording.scene import REFERENCE_RGBA, TRAVELLED_RGBA, RobotGeometry
from wmr_mujoco.recording.video import VideoError, VideoOptions, check_video
from wmr_mujoco.recording.views import VIEW_TOPIC
from wmr_mujoco.recording.writer import BackgroundMcapRecorder, end_writer, start_writer_process

__all__ = [
    "CHANNELS",
    "FORMAT",
    "REFERENCE_RGBA",
    "SCENE_TOPIC",
    "TF_TOPIC",
    "TRAVELLED_RGBA",
    "VIEW_TOPIC",
    "BackgroundMcapRecorder",
    "ChannelData",
    "ChannelSpec",
    "LiveOptions",
    "LiveStreamer",
    "Log",
    "LogError",
    "LogWriterError",
    "McapRecorder",
    "RobotGeometry",
    "VideoError",
    "VideoOptions",
    "check_video",
    "end_writer",
    "layout_text",
    "load",
    "plot_paths",
    "recover",
    "start_writer_process",
    "write_layout",
]
