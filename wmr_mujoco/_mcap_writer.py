"""Entry point of the MCAP writer process (see ``recording.BackgroundMcapRecorder``)."""

from __future__ import annotations

import sys

from wmr_mujoco.recording import background_writer_main

if __name__ == "__main__":
    sys.exit(background_writer_main(sys.stdin.buffer, sys.stdout.buffer))
