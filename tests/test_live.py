"""`wmr run --live` streams the log's channels over Foxglove's WebSocket protocol.

A real client (the `websockets` package) connects to the server started by a real
`wmr run` process on 127.0.0.1, subscribes to /wmr/state and decodes the messages.
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import websockets


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def receive_states(port: int, want: int) -> tuple[set[str], list[dict[str, float]]]:
    deadline = time.monotonic() + 120
    while True:  # the server starts once the run has built its model
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}",
                subprotocols=["foxglove.sdk.v1"],  # type: ignore[list-item]
            )
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)
    topics: set[str] = set()
    states: list[dict[str, float]] = []
    async with ws:
        while len(states) < want:
            msg = await asyncio.wait_for(ws.recv(), timeout=30)
            if isinstance(msg, str):
                obj = json.loads(msg)
                if obj.get("op") == "advertise":
                    for ch in obj["channels"]:
                        topics.add(ch["topic"])
                        if ch["topic"] == "/wmr/state":
                            sub = {"id": 7, "channelId": ch["id"]}
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
            elif msg[0] == 0x01:  # message data: opcode, subscription id, timestamp, payload
                sub_id, _stamp = struct.unpack_from("<IQ", msg, 1)
                assert sub_id == 7
                states.append(json.loads(msg[13:]))
    return topics, states


def test_wmr_run_live_streams_the_channels(tmp_path: Path):
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmr_mujoco.cli", "run", "paper-nominal", "--live",
         "--set", f"output.live_port={port}", "--set", "sim.duration=4", "--no-plots",
         "--out", str(tmp_path / "live")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        topics, states = asyncio.run(receive_states(port, want=20))
    finally:
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert {"/tf", "/scene", "/wmr/state", "/wmr/control", "/wmr/disturbance"} <= topics
    times = [s["t"] for s in states]
    assert times == sorted(times) and len(set(times)) == len(times)
    assert all({"x", "y", "phi", "u", "w"} <= set(s) for s in states)
    # The same run is also logged to disk.
    assert (tmp_path / "live" / "run.mcap").stat().st_size > 0
