"""The live view: a Foxglove WebSocket server (foxglove-sdk) that serves a run's channels as
it runs, in simulation time, decimated to a display rate.

The server advertises the ``time`` capability and broadcasts the simulation time before the
messages of that time, so Foxglove's clock is the simulation's. The per-step channels go out
at :attr:`LiveOptions.rate_hz` of simulated time (one step in every ``control rate /
rate_hz``; the file keeps every step): a viewer that receives a thousand messages and a
thousand time broadcasts a second falls behind and shows empty plots until the run ends.
Pacing holds simulated time to wall-clock time times :attr:`LiveOptions.speed`.

foxglove-sdk speaks the protocol under its current name, ``foxglove.sdk.v1``. A viewer that
offers only the old name ``foxglove.websocket.v1`` (Foxglove Studio 1.x, older Lichtblick) is
refused at the handshake; instead of the server's log line for it ("handshake failed"), the
console gets a one-line hint (:data:`REFUSED_HINT`) that says so and what to do.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from wmr_mujoco.recording.channels import MESSAGE_ENCODING, SCHEMA_ENCODING, ChannelSpec

__all__ = ["REFUSED_HINT", "SERVER_LOGGER", "LiveOptions", "LiveServer"]

_NS = 1_000_000_000
SERVER_LOGGER = "foxglove.websocket.server"
"""The Python logger foxglove-sdk's WebSocket server logs to."""
REFUSED_HINT = (
    "live: refused a viewer at {client}: this server speaks the Foxglove WebSocket protocol as "
    "foxglove.sdk.v1, and viewers that offer only foxglove.websocket.v1 (Foxglove Studio 1.x, "
    "older Lichtblick) cannot connect: use the current Foxglove app, or open run.mcap"
)
"""What the console says when a viewer's handshake is refused (``{client}``: its address)."""


@dataclass(frozen=True)
class LiveOptions:
    """Options of the Foxglove WebSocket server of a live run.

    Attributes:
        host: interface to bind.
        port: TCP port; 0 picks a free one (read it back from ``.port``).
        speed: pacing, simulated seconds per wall-clock second (1.0 = real time); ``None``
            streams as fast as the simulation runs.
        name: server name shown in Foxglove.
        rate_hz: rate (of simulated time) of the per-step channels and time broadcasts.
    """

    host: str = "127.0.0.1"
    port: int = 8765
    speed: float | None = 1.0
    name: str = "wmr-mujoco"
    rate_hz: float = 50.0


class _RefusedHint(logging.Filter):
    """Says :data:`REFUSED_HINT` on stderr instead of the server's "handshake failed"."""

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        if "handshake failed" not in text:
            return True
        # foxglove-sdk: "Dropping client 127.0.0.1:55092: handshake failed"
        client = text.removesuffix(": handshake failed").rsplit("Dropping client ", 1)[-1]
        print(REFUSED_HINT.format(client=client), file=sys.stderr, flush=True)
        return False


def _install_hint() -> None:
    logger = logging.getLogger(SERVER_LOGGER)
    if not any(isinstance(f, _RefusedHint) for f in logger.filters):
        logger.addFilter(_RefusedHint())


class LiveServer:
    """A Foxglove WebSocket server on a private foxglove-sdk context.

    Args:
        options: address, pacing and rate.
        channels: the CDR channels it serves (the per-step ones first).
        visuals: ``{topic: protobuf schema}`` of the channels whose messages come encoded
            (``/tf``, ``/scene``, the camera), as foxglove-sdk's ``Schema``.
    """

    def __init__(
        self, options: LiveOptions, channels: Sequence[ChannelSpec], visuals: dict[str, Any]
    ) -> None:
        import foxglove
        from foxglove import Capability, Schema

        if not (math.isfinite(options.rate_hz) and options.rate_hz > 0):
            raise ValueError(f"live rate_hz must be finite and > 0, got {options.rate_hz!r}")
        self.options = options
        self._period = max(1, round(_NS / options.rate_hz))
        self._next = -1
        self._sim0: int | None = None
        self._wall0 = 0.0
        # Kept on self: channels and server only live as long as their context.
        self._context = context = foxglove.Context()
        self.logs: dict[str, Any] = {}
        for ch in channels:
            schema = Schema(name=ch.schema_name, encoding=SCHEMA_ENCODING, data=ch.schema.encode())
            self.logs[ch.topic] = foxglove.Channel(
                ch.topic, schema=schema, message_encoding=MESSAGE_ENCODING, context=context
            ).base.log
        for topic, schema in visuals.items():
            self.logs[topic] = foxglove.Channel(
                topic, schema=schema, message_encoding="protobuf", context=context
            ).base.log
        _install_hint()
        # The time capability: Foxglove's clock is the simulation time we broadcast, not the
        # arrival time of the messages.
        self._server = foxglove.start_server(
            name=options.name, host=options.host, port=options.port, context=context,
            capabilities=[Capability.Time],
        )  # fmt: skip

    @property
    def port(self) -> int:
        """The TCP port it listens on."""
        return int(self._server.port)

    def due(self, t_ns: int) -> bool:
        """Whether the step at ``t_ns`` goes out (the first, then one per display period);
        if so, its time is broadcast and the stream paced to it."""
        if t_ns < self._next:
            return False
        self._next = (t_ns // self._period + 1) * self._period
        self._server.broadcast_time(t_ns)
        if self.options.speed is not None:
            self._pace(t_ns)
        return True

    def _pace(self, t_ns: int) -> None:
        assert self.options.speed is not None
        now = time.perf_counter()
        if self._sim0 is None:
            self._sim0, self._wall0 = t_ns, now
            return
        # Pace so that simulated time tracks wall time; never try to catch up.
        ahead = self._wall0 + (t_ns - self._sim0) / _NS / self.options.speed - now
        if ahead > 0.002:
            time.sleep(ahead)

    def stop(self) -> None:
        """Stop the server (its clients are disconnected)."""
        self._server.stop()
