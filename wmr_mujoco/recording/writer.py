"""The log writer process: :class:`BackgroundMcapRecorder` runs a
:class:`~wmr_mujoco.recording.recorder.McapRecorder` in a separate Python process fed with
the rows through a pipe, so the encoding, the compression (and the camera) cost the step
loop nothing but a copy.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.interrupts import deferred_interrupts
from wmr_mujoco.recording.recorder import LogWriterError, McapRecorder, _check_rows, _geometry
from wmr_mujoco.recording.video import VideoError
from wmr_mujoco.signals import WIDTH

__all__ = ["BackgroundMcapRecorder", "background_writer_main", "end_writer",
           "start_writer_process"]  # fmt: skip


def _widen_pipe(stream: Any) -> None:
    """Grow a pipe's kernel buffer to the system's maximum (Linux), else leave it.

    With the default 64 KiB only a few hundred rows fit, and the writer process and this
    one take turns instead of working side by side.
    """
    fcntl_mod: Any
    try:
        import fcntl as fcntl_mod
    except ImportError:  # not POSIX
        return
    setpipe = getattr(fcntl_mod, "F_SETPIPE_SZ", 1031)  # Linux's value
    try:
        with open("/proc/sys/fs/pipe-max-size") as f:
            size = int(f.read())
        fcntl_mod.fcntl(stream.fileno(), setpipe, min(size, 1 << 20))
    except (OSError, ValueError):
        pass


def start_writer_process() -> Any:
    """Start a log writer process (``python -m wmr_mujoco._mcap_writer``) for a
    :class:`BackgroundMcapRecorder` to adopt (``process=``).

    Its interpreter start and imports take a few tenths of a second; started before the
    run's model and reference are built, they happen meanwhile on the other core.
    """
    import subprocess
    import sys

    return subprocess.Popen(
        [sys.executable, "-m", "wmr_mujoco._mcap_writer"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
    )


def end_writer(process: Any, *, at_once: bool = False) -> None:
    """End a writer process that was never given a log (it exits at end of input; killed
    ``at_once`` rather than waited for while it may still be importing)."""
    if at_once:
        process.kill()
    with contextlib.suppress(OSError):
        process.stdin.close()
    try:
        process.wait(10)
    except Exception:
        process.kill()
        process.wait()
    with contextlib.suppress(OSError):
        process.stdout.close()


class BackgroundMcapRecorder:
    """A :class:`McapRecorder` running in a writer process: the step loop only copies rows.

    Publishing six channels a step through foxglove-sdk costs about one ``mj_step`` per
    control step (measured by ``scripts/bench.py``); here the simulation process sends each
    block of rows down a pipe to a separate Python process (``python -m
    wmr_mujoco._mcap_writer``, on another core), which runs a :class:`McapRecorder` built
    from the same arguments. The file is the same (with ``video``, the writer films the run
    too, on its core). A plain subprocess, not ``multiprocessing``: user scripts need no
    ``if __name__ == "__main__"`` guard and nothing is forked.

    The writer ignores SIGINT, SIGTERM and SIGHUP (a terminal's Ctrl-C reaches the whole
    process group): the simulation process decides when the log ends and :meth:`close`
    flushes every row it was given, so an interrupted run's log holds exactly the recorded
    steps (:attr:`rows`). If the simulation process dies, the writer sees the pipe close
    and finalises the file with what it received. If the writer dies, the next
    :meth:`record_rows` or :meth:`close` raises :class:`LogWriterError`.

    Args:
        path: the ``.mcap`` file to create.
        model: the compiled ``mujoco.MjModel`` (its geometry is read here and sent along).
        process: a writer started by :func:`start_writer_process` to adopt.
        **kwargs: the other keyword arguments of :class:`McapRecorder` (not ``live``).

    Raises:
        FileExistsError, ValueError: as :class:`McapRecorder`, before anything is written.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        model: Any = None,
        process: Any = None,
        **kwargs: Any,
    ):
        import pickle

        if kwargs.get("live") is not None:
            raise ValueError("BackgroundMcapRecorder does not stream live; use McapRecorder")
        self.path = Path(path)
        try:
            if self.path.exists() and not kwargs.get("overwrite", False):
                raise FileExistsError(f"refusing to overwrite existing log {str(self.path)!r}")
            if "geometry" not in kwargs:
                kwargs["geometry"] = _geometry(model, kwargs["model_xml"], kwargs.get("d"))
        except BaseException:
            if process is not None:
                end_writer(process)
            raise
        self._proc = process if process is not None else start_writer_process()
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._in, self._out = self._proc.stdin, self._proc.stdout
        _widen_pipe(self._in)
        self._closed = False
        self._sent = 0
        self.messages_written: int | None = None
        try:
            self._send(pickle.dumps((str(self.path), kwargs)))
            status = self._receive("start")
            if status["status"] == "error":
                raise _rebuild_error(status)
        except BaseException:
            self._end_process()
            raise

    @property
    def rows(self) -> int:
        """Rows accepted so far: exactly the steps the log will hold."""
        return self._sent

    def _send(self, data: bytes) -> None:
        try:
            self._in.write(len(data).to_bytes(8, "little"))
            self._in.write(data)
            self._in.flush()
        except (BrokenPipeError, ValueError) as exc:
            raise LogWriterError(
                f"the log writer process ended ({self._writer_said()}); {self._sent} rows "
                f"went to {self.path}, which `wmr recover` can index"
            ) from exc

    def _writer_said(self) -> str:
        """Why the writer ended: its last status line (a full disk, say), or its exit code."""
        try:
            code = self._proc.wait(10)
            line = self._out.readline()
            status = json.loads(line) if line else {}
        except Exception:  # the writer's last words are a courtesy; the error stands anyway
            return f"exit code {self._proc.poll()}"
        if status.get("status") == "error":
            return f"{status.get('kind')}: {status.get('message')}"
        return f"exit code {code}"

    def _receive(self, what: str) -> dict[str, Any]:
        line = self._out.readline()
        if not line:
            code = self._proc.wait(30)
            raise LogWriterError(f"the log writer process ended during {what}, exit code {code}")
        return dict(json.loads(line))

    def record_rows(self, rows: NDArray[np.float64]) -> None:
        """Record consecutive control steps, shape ``(k, WIDTH)``."""
        if self._closed:
            raise RuntimeError("record_rows() on a closed recorder")
        rows = np.ascontiguousarray(_check_rows(rows))
        if not len(rows):
            return
        # A signal in the middle of a write would leave half a frame in the pipe and the
        # rows counted twice: the block goes whole or not at all.
        with deferred_interrupts():
            self._send(rows.tobytes())
            self._sent += len(rows)

    def record_row(self, row: NDArray[np.float64]) -> None:
        """Record one control step given as its row (the plain step loop's path)."""
        self.record_rows(np.asarray(row, dtype=np.float64).reshape(1, -1))

    def close(self) -> None:
        """Let the writer finalise the file and wait for it; idempotent."""
        if self._closed:
            return
        self._closed = True
        with deferred_interrupts():
            try:
                self._send(b"")  # end of log
                status = self._receive("close")
                if status["status"] == "error":
                    raise _rebuild_error(status)
                self.messages_written = int(status["rows"])
            finally:
                self._end_process()

    def _end_process(self) -> None:
        for stream in (self._in, self._out):
            with contextlib.suppress(OSError):
                stream.close()
        try:
            self._proc.wait(60)
        except Exception:
            self._proc.kill()
            self._proc.wait()
            raise

    def __enter__(self) -> BackgroundMcapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_REBUILDABLE: dict[str, type[Exception]] = {
    "VideoError": VideoError,
    "FileExistsError": FileExistsError,
    "ValueError": ValueError,
    "OSError": OSError,
}


def _rebuild_error(status: Mapping[str, Any]) -> Exception:
    return _REBUILDABLE.get(status["kind"], LogWriterError)(status["message"])


def background_writer_main(stdin: IO[bytes], stdout: IO[bytes]) -> int:
    """Body of the writer process of :class:`BackgroundMcapRecorder`.

    Protocol on stdin: frames of an 8-byte little-endian length and that many bytes; the
    first frame is the pickled ``(path, McapRecorder kwargs)``, then blocks of rows
    (float64, ``WIDTH`` per row), then an empty frame. Status lines (JSON) go to stdout.
    """
    import pickle

    # Signals meant for the run (a terminal's Ctrl-C or hang-up reaches the whole process
    # group, a service manager's SIGTERM too): the simulating process ends the log, and if
    # it dies the pipe closes and the file is finalised below.
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)

    def frame() -> bytes | None:
        head = stdin.read(8)
        if len(head) < 8:
            return None  # the simulation process is gone
        n = int.from_bytes(head, "little")
        data = stdin.read(n)
        return data if len(data) == n else None

    def say(**status: Any) -> None:
        with contextlib.suppress(OSError):
            stdout.write(json.dumps(status).encode() + b"\n")
            stdout.flush()

    first = frame()
    if first is None:
        return 1
    path, kwargs = pickle.loads(first)
    try:
        rec = McapRecorder(path, **kwargs)
    except Exception as exc:
        say(status="error", kind=type(exc).__name__, message=str(exc))
        return 1
    say(status="ready")
    try:
        with rec:
            while (data := frame()) is not None and data:
                rec.record_rows(np.frombuffer(data, dtype=np.float64).reshape(-1, WIDTH))
    except Exception as exc:
        say(status="error", kind=type(exc).__name__, message=str(exc))
        return 1
    say(status="done", rows=rec.rows)
    return 0
