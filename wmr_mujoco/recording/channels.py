"""The log's per-step channels, derived from the signal table ``SIGNALS``.

Every topic named in the table becomes one channel; its message holds, in table order, the
signals on that topic. A signal ``tau`` with components ``right, left`` is the nested field
``tau`` of type ``wmr_mujoco/RightLeft`` (fields ``tau.right``, ``tau.left``); a scalar is a
``float64`` field of its own name. Adding a signal to the table adds it to the log, the
reader and the layout's field paths with no edit here.

Encoding: ROS 2 ``ros2msg`` schemas and CDR messages (little-endian), which Foxglove decodes
natively. Every value is a ``float64`` written byte for byte, so NaN and infinities keep
every bit. Each message starts with ``header.stamp`` (``sec``, ``nsec``: the simulation
time of the step, equal to the message's log time) so that Foxglove's plots can use the
message's own time ("header stamp") live as well as from a file.

One message of a channel is therefore a fixed-size record::

    4 bytes   CDR encapsulation header, little-endian (00 01 00 00)
    4 bytes   header.stamp.sec   (int32)
    4 bytes   header.stamp.nsec  (uint32)
    8 bytes   each component of each signal of the topic, table order (float64)

which :func:`encode` writes for a whole block of rows at once and :func:`decode` reads back
for a whole channel at once (numpy, no per-message Python).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from wmr_mujoco.signals import SIGNALS, SignalSpec

__all__ = [
    "CDR_LE",
    "CHANNELS",
    "MESSAGE_ENCODING",
    "PACKAGE",
    "SCHEMA_ENCODING",
    "ChannelSpec",
    "channel_for",
    "decode",
    "encode",
    "encode_channel",
    "stamps_ns",
]

Array = NDArray[np.float64]

NS = 1_000_000_000
PACKAGE = "wmr_mujoco"
"""ROS package name of the schemas (``wmr_mujoco/msg/Control``, ``wmr_mujoco/RightLeft``)."""
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
CDR_LE = b"\x00\x01\x00\x00"
"""CDR encapsulation header: plain CDR, little-endian."""
_SEPARATOR = "=" * 80


def _type_name(components: Sequence[str]) -> str:
    """A ROS type name for a tuple of components: ``("right", "left")`` -> ``RightLeft``."""
    return "".join(c[:1].upper() + c[1:] for c in components)


@dataclass(frozen=True)
class ChannelSpec:
    """One per-step channel of the log.

    Attributes:
        topic: e.g. ``/wmr/step``.
        signals: the signals it carries, in table order.
        column_tuple: their columns in a row, in message order.
        arrays: the signals written as fixed-size arrays (``float64[2] xy_x``, read in
            Foxglove as ``xy_x[:]``, one value per component) instead of nested messages;
            the bytes are the same.
    """

    topic: str
    signals: tuple[SignalSpec, ...]
    column_tuple: tuple[int, ...]
    arrays: tuple[str, ...] = ()

    @property
    def schema_name(self) -> str:
        """ROS 2 type name from the topic: ``/wmr/step`` -> ``wmr_mujoco/msg/Step``."""
        return f"{PACKAGE}/msg/{_type_name(self.topic.rstrip('/').rsplit('/', 1)[-1].split('_'))}"

    @cached_property
    def columns(self) -> NDArray[np.intp]:
        """Columns of a row that the message holds, in message order."""
        return np.array(self.column_tuple, dtype=np.intp)

    @property
    def fields(self) -> tuple[str, ...]:
        """Dotted field paths of the numbers, in message order (``tau.right``, ``d_hat``)."""
        return tuple(
            f
            for s in self.signals
            for f in (
                tuple(f"{s.name}[{i}]" for i in range(s.width)) if s.name in self.arrays
                else s.fields
            )
        )  # fmt: skip

    @cached_property
    def dtype(self) -> np.dtype[np.void]:
        """numpy dtype of one encoded message (the record of the module docstring)."""
        return np.dtype(
            [
                ("cdr", "V4"),
                ("sec", "<i4"),
                ("nsec", "<u4"),
                ("values", "<f8", (len(self.columns),)),
            ]
        )

    @property
    def message_size(self) -> int:
        """Bytes of one message."""
        return int(self.dtype.itemsize)

    @cached_property
    def schema(self) -> str:
        """The ``ros2msg`` schema text: fields with their units and meaning as comments."""
        lines = [
            f"# {self.topic}: one message per control step (wmr-mujoco)",
            "",
            f"{PACKAGE}/Header header",
        ]
        nested: dict[str, tuple[str, ...]] = {}
        for s in self.signals:
            if s.name in self.arrays:
                lines.append(f"float64[{s.width}] {s.name}  # {s.doc} ({s.unit})")
            elif s.components:
                name = _type_name(s.components)
                nested.setdefault(name, s.components)
                lines.append(f"{PACKAGE}/{name} {s.name}  # {s.doc} ({s.unit})")
            else:
                lines.append(f"float64 {s.name}  # {s.doc} ({s.unit})")
        header = [
            f"MSG: {PACKAGE}/Header",
            "# simulation time of the step (equal to the message's log time)",
            f"{PACKAGE}/Stamp stamp",
        ]
        stamp = [f"MSG: {PACKAGE}/Stamp", "int32 sec", "uint32 nsec"]
        parts = ["\n".join(lines), "\n".join(header), "\n".join(stamp)]
        for name, components in nested.items():
            parts.append(
                "\n".join([f"MSG: {PACKAGE}/{name}", *(f"float64 {c}" for c in components)])
            )
        return f"\n{_SEPARATOR}\n".join(parts) + "\n"


def _channels(signals: Sequence[SignalSpec]) -> tuple[ChannelSpec, ...]:
    """The channels of a signal table: one per topic, first-use order; columns as the
    table lays out a row (each signal after the previous one)."""
    start, cols = 0, {}
    for spec in signals:
        cols[spec.name] = tuple(range(start, start + spec.width))
        start += spec.width
    topics = dict.fromkeys(s.topic for s in signals)
    out = []
    for topic in topics:
        members = tuple(s for s in signals if s.topic == topic)
        out.append(ChannelSpec(topic, members, tuple(c for s in members for c in cols[s.name])))
    return tuple(out)


CHANNELS: tuple[ChannelSpec, ...] = _channels(SIGNALS)
"""The per-step channels, in first-use order of their topics in the signal table."""

_BY_TOPIC = {c.topic: c for c in CHANNELS}


def channel_for(topic: str) -> ChannelSpec:
    """The spec of a per-step channel by topic (``KeyError`` naming the topics otherwise)."""
    try:
        return _BY_TOPIC[topic]
    except KeyError:
        raise KeyError(f"no per-step channel {topic!r}; channels: {list(_BY_TOPIC)}") from None


def stamps_ns(t: Array) -> NDArray[np.int64]:
    """Simulation times (s) to integer nanoseconds, ``round(t * 1e9)`` (half to even).

    Raises:
        ValueError: a time is negative or not finite (naming the first one).
    """
    t = np.asarray(t, dtype=np.float64)
    bad = ~(np.isfinite(t) & (t >= 0.0))
    if bad.any():
        raise ValueError(f"simulation time must be finite and >= 0, got {t[bad][0]!r}")
    return np.rint(t * NS).astype(np.int64)


def encode(rows: Array, stamps: NDArray[np.int64]) -> list[bytes]:
    """Encode a block of rows, shape ``(k, WIDTH)``: per channel of :data:`CHANNELS`, the
    ``k`` messages concatenated (message ``i`` is ``data[i * size:(i + 1) * size]``)."""
    return [encode_channel(ch, rows[:, ch.columns], stamps) for ch in CHANNELS]


def encode_channel(channel: ChannelSpec, values: Array, stamps: NDArray[np.int64]) -> bytes:
    """The ``k`` messages of ``channel`` concatenated, from its numbers ``(k, len(columns))``
    in message order and their stamps ``(k,)`` (ns)."""
    sec, nsec = np.divmod(stamps, NS)
    msgs = np.empty(len(values), dtype=channel.dtype)
    msgs["cdr"] = np.void(CDR_LE)
    msgs["sec"] = sec
    msgs["nsec"] = nsec
    msgs["values"] = values
    return msgs.tobytes()


def decode(channel: ChannelSpec, data: bytes, n: int) -> tuple[NDArray[np.int64], Array]:
    """Read back ``n`` concatenated messages of ``channel``.

    Returns:
        ``(stamp_ns, values)``: the header stamps ``(n,)`` and the numbers ``(n, len(columns))``
        in the order of :attr:`ChannelSpec.columns`.

    Raises:
        ValueError: the bytes are not ``n`` messages of this channel's layout.
    """
    if len(data) != n * channel.message_size:
        raise ValueError(
            f"{channel.topic}: {len(data)} bytes are not {n} messages of {channel.message_size}"
        )
    msgs = np.frombuffer(data, dtype=channel.dtype, count=n)
    if n and not (msgs["cdr"] == np.void(CDR_LE)).all():
        raise ValueError(f"{channel.topic}: a message is not little-endian plain CDR")
    stamps = msgs["sec"].astype(np.int64) * NS + msgs["nsec"]
    return stamps, msgs["values"]
