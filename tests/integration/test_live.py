"""`wmr run --live` serves the log's channels over Foxglove's WebSocket protocol, in
simulation time: the server advertises the ``time`` capability and broadcasts the
simulation time of every step, and each message carries it in ``header.stamp``.

The end-to-end test drives a real `wmr run --live` process with a real client from npm
(``@foxglove/ws-protocol`` 0.8, decoding with Foxglove's own ros2msg/CDR reader).
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import websockets

from wmr_mujoco.recording import CHANNELS, LiveOptions, LiveStreamer, McapRecorder, load
from wmr_mujoco.recording.live import SERVER_LOGGER

SDK_SUBPROTOCOL = "foxglove.sdk.v1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_wmr_run_live_with_a_ws_protocol_client(tmp_path: Path, node_modules: Path) -> None:
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmr_mujoco.cli", "run", "paper-nominal", "--live",
         "--set", f"output.live_port={port}", "--set", "sim.duration=3", "--no-plots",
         "--out", str(tmp_path / "live")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        # A viewer that offers only the old protocol name, as soon as the server is up.
        deadline = time.monotonic() + 120
        while True:
            try:
                refused = asyncio.run(_handshake(port, "foxglove.websocket.v1"))
                break
            except OSError:
                assert time.monotonic() < deadline, "the live server did not start"
                time.sleep(0.2)
        client = subprocess.run(
            ["node", str(node_modules.parent / "live-client.mjs"), f"ws://127.0.0.1:{port}",
             "100"],
            capture_output=True, text=True, timeout=180, check=False,
        )  # fmt: skip
    finally:
        _, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err
    assert refused is None
    # The console says why, in one line, instead of foxglove-sdk's "handshake failed".
    hints = [line for line in err.splitlines() if line.startswith("live: refused a viewer")]
    assert len(hints) == 1 and "foxglove.websocket.v1" in hints[0] and "run.mcap" in hints[0]
    assert "handshake failed" not in err
    assert client.returncode == 0, client.stderr[-3000:]
    got = json.loads(client.stdout)
    assert got["errors"] == []
    assert got["subprotocol"] == SDK_SUBPROTOCOL
    assert "time" in got["capabilities"]
    assert {"/tf", "/scene", *(c.topic for c in CHANNELS)} <= set(got["topics"])
    for c in CHANNELS:
        assert got["schemaNames"][c.topic] == c.schema_name
    # Decoding: every per-step message has its fields; its stamp is its log time.
    log = load(tmp_path / "live" / "run.mcap")  # the same run, also logged to disk
    stamps = np.round(log.signals().t * 1e9).astype(np.int64)
    times = [int(t) for t in got["times"]]
    assert times == sorted(times) and times
    # Decimated to output.live_rate_hz (50 Hz): one step in 20 goes out, and only its time.
    period = 20_000_000
    assert all(t % period == 0 for t in times)
    assert np.all(np.diff(times) == period)
    assert times[0] >= 0 and times[-1] <= stamps[-1]
    broadcast = set(times)
    # The recorder broadcasts a step's time before its messages, yet under load the client
    # has received the last messages before it stopped listening ahead of their time
    # broadcast: those past the last time received are not held to it.
    n = clocked = 0
    for c in CHANNELS:
        for m in got["messages"][c.topic]:
            stamp = int(m["stamp"])
            assert stamp == int(m["logTime"])
            if times[0] < stamp <= times[-1]:  # after the client heard its first time
                assert stamp in broadcast  # every step's time is broadcast, none skipped
                clocked += 1
            k = int(np.searchsorted(stamps, stamp))
            assert stamps[k] == stamp
            for field, col in zip(c.fields, c.columns, strict=True):
                value = m["message"]
                for part in field.split("."):
                    value = value[part]
                assert value == log.rows[k, col], (c.topic, field)  # the logged bits, live
            n += 1
    assert n >= 45 and clocked >= 40  # of the 100 messages asked for, half are /wmr/view
    assert all(int(m["stamp"]) % period == 0 for c in CHANNELS for m in got["messages"][c.topic])


async def _handshake(port: int, name: str) -> str | None:
    try:
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[name]) as ws:  # type: ignore[list-item]
            return ws.subprotocol
    except websockets.InvalidStatus:
        return None


def test_the_old_subprotocol_name_is_refused_with_a_hint(
    capfd: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    """What the docs say of older viewers: they offer ``foxglove.websocket.v1`` only, and
    the console tells the user so in one line."""
    with LiveStreamer(model_xml=_model_xml(), live=LiveOptions(port=0, speed=None)) as live:
        assert live.port is not None
        assert asyncio.run(_handshake(live.port, SDK_SUBPROTOCOL)) == SDK_SUBPROTOCOL
        assert asyncio.run(_handshake(live.port, "foxglove.websocket.v1")) is None
        deadline = time.monotonic() + 5  # the server logs from its own thread
        err = ""
        while time.monotonic() < deadline and "refused" not in err:
            time.sleep(0.05)
            err += capfd.readouterr().err
    hints = [line for line in err.splitlines() if line.startswith("live: refused a viewer")]
    assert len(hints) == 1, err
    assert hints[0].startswith("live: refused a viewer at 127.0.0.1:")
    assert not any(r.name == SERVER_LOGGER and "handshake" in r.getMessage()
                   for r in caplog.records)  # fmt: skip


def _model_xml() -> str:
    from wmr_mujoco import model
    from wmr_mujoco.params import RobotParams

    return model.to_xml(RobotParams())


def test_live_streamer_advertises_time_and_broadcasts_it(
    synthetic_rows: Callable[..., np.ndarray], model_xml: str
) -> None:
    async def client(
        port: int, streamer: LiveStreamer, rows: np.ndarray, n: int
    ) -> tuple[dict, list]:
        async with websockets.connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[SDK_SUBPROTOCOL],  # type: ignore[list-item]
        ) as ws:
            info = json.loads(await asyncio.wait_for(ws.recv(), timeout=5))
            streamer.record_rows(rows)
            times: list[int] = []
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and len(times) < n:
                msg = await asyncio.wait_for(ws.recv(), timeout=5)
                if isinstance(msg, bytes) and msg[0] == 0x02:  # time: opcode, u64 ns
                    times.append(struct.unpack_from("<Q", msg, 1)[0])
        return info, times

    rows = synthetic_rows(50)  # 1 kHz
    stamps = list(np.round(rows[:, 0] * 1e9).astype(np.int64))
    for rate, want in ((1000.0, stamps), (50.0, stamps[::20])):
        options = LiveOptions(port=0, speed=None, rate_hz=rate)
        with LiveStreamer(model_xml=model_xml, live=options) as live:
            assert live.port is not None
            info, times = asyncio.run(client(live.port, live, rows, len(want)))
        assert info["op"] == "serverInfo"
        assert "time" in info["capabilities"]
        assert times == want


def test_live_pacing_follows_sim_time(
    tmp_path: Path, synthetic_rows: Callable[..., np.ndarray], model_xml: str
) -> None:
    rows = synthetic_rows(201)  # 0.2 s of simulated time
    with McapRecorder(
        tmp_path / "run.mcap", model_xml=model_xml, live=LiveOptions(port=0, speed=1.0)
    ) as rec:
        start = time.perf_counter()
        for a in range(0, 201, 10):
            rec.record_rows(rows[a : a + 10])
        elapsed = time.perf_counter() - start
    # The pacing contract: the stream never runs ahead of simulated time (a lower bound set
    # by the recorder's own sleeps; how fast it could go is not asserted).
    assert elapsed >= 0.18
    assert len(load(tmp_path / "run.mcap").rows) == 201


@pytest.mark.parametrize("speed", [None])
def test_live_and_log_share_one_encoding(
    tmp_path: Path, synthetic_rows: Callable[..., np.ndarray], model_xml: str, speed: None
) -> None:
    """A recorder that also serves live writes the same log as one that does not."""
    rows = synthetic_rows(100)
    with McapRecorder(tmp_path / "a.mcap", model_xml=model_xml,
                      live=LiveOptions(port=0, speed=speed)) as rec:  # fmt: skip
        rec.record_rows(rows)
    with McapRecorder(tmp_path / "b.mcap", model_xml=model_xml) as rec:
        rec.record_rows(rows)
    a, b = load(tmp_path / "a.mcap"), load(tmp_path / "b.mcap")
    np.testing.assert_array_equal(a.rows.view(np.uint64), b.rows.view(np.uint64))
    assert a.message_counts == b.message_counts
