"""Entry point of the MCAP writer process (see ``recording.BackgroundMcapRecorder``)."""

from __future__ import annotations

import contextlib
import os
import sys

from wmr_mujoco.recording.writer import background_writer_main

if __name__ == "__main__":
    code = background_writer_main(sys.stdin.buffer, sys.stdout.buffer)
    # The log is closed and its status sent: skip the interpreter's teardown (about 30 ms of
    # module finalisation that the simulation process would wait for).
    with contextlib.suppress(OSError, ValueError):  # the simulation process may be gone
        sys.stdout.flush()
    os._exit(code)
