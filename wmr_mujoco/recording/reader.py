"""Reading a log back: :func:`load` returns a :class:`Log` whose :meth:`Log.signals` are the
recorded rows as a :class:`~wmr_mujoco.signals.Signals`, bit for bit.

Two formats are read, told apart by the ``format`` key of the ``wmr.recording`` metadata
record:

``wmr-mcap/2`` (this version)
    Per-step channels in CDR (:mod:`wmr_mujoco.recording.channels`). The file carries its
    own signal table (``wmr.recording`` key ``signals``), so a log written before a signal
    was added still loads: the signals it lacks are NaN.
``wmr-mcap/1`` (JSON channels, written before the binary encoding)
    Read through the field names of that format (:data:`LEGACY_FIELDS`); NaN and
    infinities come back from the ``nonfinite`` lists that format wrote in their place.

Anything else is refused with a :class:`LogError` that names the file and says why.
"""

from __future__ import annotations

import json
import os
from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from wmr_mujoco.recording.channels import CDR_LE, MESSAGE_ENCODING, NS
from wmr_mujoco.recording.recorder import FORMAT
from wmr_mujoco.signals import COLUMNS, SIGNALS, SPECS, WIDTH, Signals

__all__ = [
    "LEGACY_FIELDS",
    "MAX_CHUNK_BYTES",
    "ChannelData",
    "Log",
    "LogError",
    "chunk_bytes",
    "chunk_records",
    "iter_messages",
    "load",
]

Array = NDArray[np.float64]
MCAP_MAGIC = b"\x89MCAP0\r\n"
LEGACY_FORMAT = "wmr-mcap/1"

MAX_CHUNK_BYTES = 64 * 1024 * 1024
"""The most bytes one chunk of a log may decompress to. This project's logs write chunks
of about 1 MiB (so do the mcap package's and Foxglove's writers); a chunk that claims more,
or decompresses to more than it claims, is refused before its bytes are allocated: a
254 kB file can otherwise hold a chunk that decompresses to gigabytes."""


class LogError(ValueError):
    """A file that is not a readable, finalised log of this project; the message says what to do."""


class ChannelData(Mapping[str, Array]):
    """The numbers of one channel as columns, one row per message (log-time order).

    ``data["tau.right"]`` (or ``data.field("tau.right")``) is a float64 array; ``data.time``
    is the log time in seconds and ``data.log_time`` in integer nanoseconds.
    """

    def __init__(
        self,
        topic: str,
        schema_name: str,
        log_time: NDArray[np.int64],
        columns: dict[str, Array],
    ) -> None:
        self.topic = topic
        self.schema_name = schema_name
        self.log_time = log_time
        self._columns = columns

    @property
    def time(self) -> Array:
        """Log time (s)."""
        return self.log_time.astype(np.float64) / NS

    def field(self, path: str) -> Array:
        """The column of a dotted field path, e.g. ``"tau.right"``."""
        try:
            return self._columns[path]
        except KeyError:
            raise KeyError(
                f"{self.topic} has no field {path!r}; fields: {list(self._columns)}"
            ) from None

    def __getitem__(self, path: str) -> Array:
        return self.field(path)

    def __iter__(self) -> Iterator[str]:
        return iter(self._columns)

    def __len__(self) -> int:
        return len(self._columns)

    def __repr__(self) -> str:
        n = len(self.log_time)
        return f"ChannelData({self.topic!r}, {n} messages, fields={list(self._columns)})"


@dataclass
class Log:
    """A recorded run read back from MCAP (see :func:`load`).

    Attributes:
        path: the file.
        format: the file's format (``wmr-mcap/2``, or ``wmr-mcap/1`` for the JSON logs).
        rows: ``(n, WIDTH)`` the recorded control steps in the current signal layout (NaN
            for signals the file does not hold).
        channels: the per-step channels by topic, as :class:`ChannelData`.
        metadata: metadata records, ``{name: {key: value}}``.
        attachments: attachments, ``{name: bytes}``.
        message_counts: messages per topic, all channels (including ``/tf``, ``/scene``).
        missing: signals of the current table that the file does not hold.
    """

    path: Path
    format: str
    rows: Array
    channels: dict[str, ChannelData]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    message_counts: dict[str, int] = field(default_factory=dict)
    missing: tuple[str, ...] = ()

    def __getitem__(self, topic: str) -> ChannelData:
        return self.channel(topic)

    def __contains__(self, topic: object) -> bool:
        return topic in self.channels

    def channel(self, topic: str) -> ChannelData:
        """The data of a per-step channel, e.g. ``log.channel("/wmr/control")["tau.right"]``."""
        try:
            return self.channels[topic]
        except KeyError:
            raise KeyError(
                f"{self.path} has no per-step channel {topic!r}; has {list(self.channels)}"
            ) from None

    @property
    def topics(self) -> list[str]:
        """Every topic in the file."""
        return list(self.message_counts)

    def signals(self) -> Signals:
        """The recorded control steps as :class:`~wmr_mujoco.signals.Signals`
        (``signals["tau"]`` is ``(n, 2)``), views of :attr:`rows`."""
        return Signals(self.rows)


# The JSON format's field paths (topic, path) -> the signal table's field paths, for the
# fields whose names changed; every other field kept its name. Fields whose new name is
# not in the current table (the JSON format's derived e_u, e_w) are read into the channel
# data only.
LEGACY_FIELDS: dict[tuple[str, str], str] = {
    ("/wmr/state", "x"): "pose.x",
    ("/wmr/state", "y"): "pose.y",
    ("/wmr/state", "phi"): "pose.phi",
    ("/wmr/state", "u"): "v.u",
    ("/wmr/state", "w"): "v.w",
    ("/wmr/state", "meas.x"): "pose_meas.x",
    ("/wmr/state", "meas.y"): "pose_meas.y",
    ("/wmr/state", "meas.phi"): "pose_meas.phi",
    ("/wmr/state", "meas.u"): "v_meas.u",
    ("/wmr/state", "meas.w"): "v_meas.w",
    ("/wmr/reference", "x_r"): "q_r.x",
    ("/wmr/reference", "y_r"): "q_r.y",
    ("/wmr/reference", "phi_r"): "q_r.phi",
    ("/wmr/reference", "u_r"): "v_r.u",
    ("/wmr/reference", "w_r"): "v_r.w",
    ("/wmr/errors", "e1"): "e.e1",
    ("/wmr/errors", "e2"): "e.e2",
    ("/wmr/errors", "e3"): "e.e3",
    ("/wmr/errors", "e_u"): "e_v.u",
    ("/wmr/errors", "e_w"): "e_v.w",
    ("/wmr/adaptation", "s1"): "s.u",
    ("/wmr/adaptation", "s2"): "s.w",
}

# The column of every field path of the current table: "tau.right" -> 30, "d_hat" -> 27.
_FIELD_COLUMN: dict[str, int] = {
    f: COLUMNS[s.name].start + i for s in SIGNALS for i, f in enumerate(s.fields)
}


def load(path: str | os.PathLike[str]) -> Log:
    """Read a recorded run with the ``mcap`` package.

    Example::

        log = load("out/run.mcap")
        sig = log.signals()              # Signals: sig["tau"] (n, 2), sig.t (n,)
        tau_r = log["/wmr/control"]["tau.right"]

    A log recovered from a killed run may end in the middle of a step (some channels one
    message short): only the steps present on every channel are kept.

    Raises:
        LogError: not an MCAP file, not finalised (try ``wmr recover``), not a log of this
            project, or of a format this version does not read.
    """
    from mcap.reader import make_reader

    path = Path(path)
    hint = f"rebuild an indexed copy with `wmr recover {path} -o FIXED.mcap`"
    try:
        f = open(path, "rb")  # noqa: SIM115 (closed below, after the reader is done)
    except OSError as exc:
        raise LogError(f"{path}: cannot open: {exc.strerror}") from None
    with f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise LogError(f"{path}: not an MCAP file (no MCAP magic bytes at the start)")
        f.seek(0)
        reader = make_reader(f)
        try:
            summary = reader.get_summary()
        except Exception as exc:  # the mcap package raises several kinds on a cut file
            raise LogError(f"{path}: not a finalised MCAP log ({exc}); {hint}") from None
        if summary is None:
            raise LogError(f"{path} has no summary section (truncated?); {hint}")
        try:
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            attachments = {a.name: bytes(a.data) for a in reader.iter_attachments()}
        except Exception as exc:
            raise LogError(f"{path}: unreadable metadata or attachments ({exc}); {hint}") from None
        fmt = metadata.get("wmr.recording", {}).get("format")
        if fmt is None:
            raise LogError(f"{path}: an MCAP file, but not a wmr-mujoco log (no wmr.recording "
                           "metadata record)")  # fmt: skip
        if fmt not in (FORMAT, LEGACY_FORMAT):
            raise LogError(f"{path}: log format {fmt!r}; this wmr-mujoco reads {FORMAT!r} "
                           f"and {LEGACY_FORMAT!r} (a newer wmr-mujoco wrote it?)")  # fmt: skip
        counts: dict[str, int] = {}
        stats = summary.statistics
        for cid, ch in summary.channels.items():
            n = stats.channel_message_counts.get(cid, 0) if stats else 0
            counts[ch.topic] = counts.get(ch.topic, 0) + n
        try:
            if fmt == FORMAT:
                layout = _file_layout(metadata)
                _check_encodings(summary, layout)
                channels = _cdr_channels(f, summary, layout)
            else:
                messages = _json_messages(f, summary)
                channels = {t: _json_channel(t, *messages[t]) for t in messages}
        except LogError as exc:  # what is wrong with the file, said without its name
            raise LogError(f"{path}: {exc}") from None
        except Exception as exc:
            raise LogError(f"{path}: unreadable messages ({type(exc).__name__}: {exc}); "
                           f"{hint}") from None  # fmt: skip
    rows, missing = _rows(path, channels, legacy=fmt == LEGACY_FORMAT)
    return Log(path, fmt, rows, channels, metadata, attachments, counts, missing)


def _file_layout(metadata: Mapping[str, Mapping[str, str]]) -> dict[str, list[str]]:
    """The field paths of each per-step topic of the file, from its own signal table."""
    text = metadata.get("wmr.recording", {}).get("signals")
    bad = "the signal table of its wmr.recording metadata record"
    if text is None:
        raise LogError("no signal table in the wmr.recording metadata record")
    try:
        table = json.loads(text)
    except ValueError as exc:
        raise LogError(f"{bad} is not JSON ({exc})") from None
    if not isinstance(table, list) or not table:
        raise LogError(f"{bad} is not a list of signals")
    layout: dict[str, list[str]] = {}
    for i, s in enumerate(table):
        name = s.get("name") if isinstance(s, dict) else None
        comps = s.get("components") if isinstance(s, dict) else None
        topic = s.get("topic") if isinstance(s, dict) else None
        if not (
            isinstance(name, str)
            and isinstance(topic, str)
            and isinstance(comps, list)
            and all(isinstance(c, str) for c in comps)
        ):
            raise LogError(
                f"{bad}: entry {i} is not {{name, components, topic}} of strings: {str(s)[:80]}"
            )
        paths = [f"{name}.{c}" for c in comps] if comps else [name]
        layout.setdefault(topic, []).extend(paths)
    return layout


def _check_encodings(summary: Any, layout: Mapping[str, list[str]]) -> None:
    """Every per-step channel the file's signal table names is in this format's encoding,
    and there is one: a channel in another encoding would read as no steps at all."""
    found = {ch.topic: ch.message_encoding for ch in summary.channels.values()}
    for topic in layout:
        if topic in found and found[topic] != MESSAGE_ENCODING:
            raise LogError(
                f"{topic}: message encoding {found[topic]!r}, but a {FORMAT} log writes its "
                f"per-step channels as {MESSAGE_ENCODING!r}"
            )
    if not any(topic in found for topic in layout):
        raise LogError("none of the per-step channels of its signal table is in the file")


def _json_messages(f: Any, summary: Any) -> dict[str, tuple[str, list[int], list[bytes]]]:
    """Every message of the JSON format's channels: ``{topic: (schema, log times, data)}``."""
    out: dict[str, tuple[str, list[int], list[bytes]]] = {}
    topic_of: dict[int, str] = {}
    for cid, ch in summary.channels.items():
        if ch.message_encoding == "json":
            schema = summary.schemas.get(ch.schema_id)
            out.setdefault(ch.topic, (schema.name if schema else "", [], []))
            topic_of[cid] = ch.topic
    for cid, log_time, data in iter_messages(f, summary, topic_of):
        out[topic_of[cid]][1].append(log_time)
        out[topic_of[cid]][2].append(data)
    return out


_MESSAGE_OPCODE = 0x05
_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel id, sequence, two times
_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])


def _cdr_dtype(n_fields: int) -> np.dtype[np.void]:
    """One message of a per-step channel (see :mod:`wmr_mujoco.recording.channels`)."""
    return np.dtype(
        [("cdr", "V4"), ("sec", "<i4"), ("nsec", "<u4"), ("values", "<f8", (n_fields,))]
    )


def _record_dtype(size: int) -> np.dtype[np.void]:
    """One message record of ``size`` data bytes (MCAP's layout, packed)."""
    return np.dtype(
        [("op", "u1"), ("len", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
         ("log_time", "<u8"), ("publish_time", "<u8"), ("data", f"V{size}")]
    )  # fmt: skip


def chunk_bytes(chunk: Any, *, where: str = "a chunk", limit: int = MAX_CHUNK_BYTES) -> bytes:
    """The uncompressed bytes of an MCAP ``Chunk`` record, CRC checked, decompressed in
    bounded memory.

    Raises:
        LogError: the chunk claims more than ``limit`` bytes (:data:`MAX_CHUNK_BYTES`),
            decompresses to another size than it claims, fails its CRC, or uses a
            compression this reader does not know. ``where`` names the chunk.
    """
    import io
    import zlib

    claim = _claim(chunk.uncompressed_size, where, limit)
    compression = chunk.compression
    if compression == "":
        data = bytes(chunk.data)
    elif compression == "zstd":
        import zstandard

        try:
            with zstandard.ZstdDecompressor().stream_reader(
                io.BytesIO(chunk.data), read_across_frames=True
            ) as stream:
                data = stream.read(claim + 1)
        except zstandard.ZstdError as exc:
            raise LogError(f"{where}: its zstd data do not decompress ({exc})") from None
    elif compression == "lz4":
        import lz4.frame

        try:
            data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=claim + 1)
        except RuntimeError as exc:
            raise LogError(f"{where}: its lz4 data do not decompress ({exc})") from None
    else:
        raise LogError(f"{where}: unknown chunk compression {compression!r}")
    if len(data) != claim:
        more = "more" if len(data) > claim else f"{len(data):,} bytes, fewer"
        raise LogError(f"{where} decompresses to {more} than the {claim:,} bytes it claims")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise LogError(f"{where} fails its CRC")
    return data


def _claim(size: int, where: str, limit: int = MAX_CHUNK_BYTES) -> int:
    """``size``, the uncompressed size a chunk (or its index) claims, unless beyond ``limit``."""
    if size > limit:
        raise LogError(
            f"{where} claims {size:,} bytes uncompressed, more than the {limit:,} bytes a "
            "chunk may hold (refused unread)"
        )
    return int(size)


def chunk_records(chunk: Any, *, where: str = "a chunk") -> list[Any]:
    """The records inside a ``Chunk`` (schemas, channels, messages), decompressed by
    :func:`chunk_bytes`, parsed by the mcap package."""
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk

    data = chunk_bytes(chunk, where=where)
    plain = Chunk(
        message_start_time=chunk.message_start_time,
        message_end_time=chunk.message_end_time,
        uncompressed_size=len(data),
        uncompressed_crc=0,
        compression="",
        data=data,
    )
    return list(breakup_chunk(plain))


def read_chunk(f: Any, offset: int) -> Any:
    """The ``Chunk`` record at byte ``offset`` of ``f`` (from a chunk index)."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk

    f.seek(offset)
    head = f.read(1 + 8)
    if len(head) < 9 or head[0] != _CHUNK_OPCODE:
        raise LogError(f"the chunk index points at byte {offset}, where no chunk starts")
    return Chunk.read(ReadDataStream(f))


_CHUNK_OPCODE = 0x06


def iter_messages(
    f: Any, summary: Any, channel_ids: Collection[int]
) -> Iterator[tuple[int, int, bytes]]:
    """``(channel id, log time, data)`` of every message of ``channel_ids`` in the MCAP
    file ``f`` (file order), its chunks decompressed by :func:`chunk_bytes` (bounded, CRC
    checked): through the chunk indexes of ``summary``, or reading the file front to back
    when it has none."""
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader

    def inside(chunk: Any, where: str) -> Iterator[tuple[int, int, bytes]]:
        for rec in chunk_records(chunk, where=where):
            if isinstance(rec, Message) and rec.channel_id in channel_ids:
                yield rec.channel_id, rec.log_time, rec.data

    if summary.chunk_indexes:
        for ci in summary.chunk_indexes:
            offsets = ci.message_index_offsets
            if offsets and not any(c in offsets for c in channel_ids):
                continue
            where = f"the chunk at byte {ci.chunk_start_offset}"
            _claim(ci.uncompressed_size, where)
            yield from inside(read_chunk(f, ci.chunk_start_offset), where)
        return
    f.seek(0)
    for rec in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
        if isinstance(rec, Chunk):
            yield from inside(rec, "a chunk")
        elif isinstance(rec, Message) and rec.channel_id in channel_ids:
            yield rec.channel_id, rec.log_time, rec.data


def _cdr_channels(f: Any, summary: Any, layout: Mapping[str, list[str]]) -> dict[str, ChannelData]:
    """The per-step channels, read a whole chunk at a time.

    Every message of a per-step channel has the same size, so a chunk's message index
    (MCAP's list of each channel's message offsets in the chunk) locates all of them and
    numpy gathers their bytes at once: no Python per message. That is what keeps
    :func:`load` of a 60 s log well under a second.
    """
    wanted = {cid: ch for cid, ch in summary.channels.items()
              if ch.topic in layout and ch.message_encoding == MESSAGE_ENCODING}  # fmt: skip
    dtypes = {cid: _cdr_dtype(len(layout[ch.topic])) for cid, ch in wanted.items()}
    parts: dict[int, list[Any]] = {cid: [] for cid in wanted}
    times: dict[int, list[NDArray[np.uint64]]] = {cid: [] for cid in wanted}
    for ci in summary.chunk_indexes:
        ids = [cid for cid in ci.message_index_offsets if cid in wanted]
        if not ids:
            continue
        where = f"the chunk at byte {ci.chunk_start_offset}"
        _claim(ci.uncompressed_size, where)  # refused before the chunk is read
        data = chunk_bytes(read_chunk(f, ci.chunk_start_offset), where=where)
        buf = np.frombuffer(data, dtype=np.uint8)
        for cid in ids:
            topic, size = wanted[cid].topic, dtypes[cid].itemsize
            f.seek(ci.message_index_offsets[cid])
            head = f.read(1 + 8 + 2 + 4)  # opcode, length, channel id, entries length
            count = int.from_bytes(head[11:15], "little") // _INDEX_ENTRY.itemsize
            entries = np.frombuffer(f.read(count * _INDEX_ENTRY.itemsize), dtype=_INDEX_ENTRY)
            offsets = entries["offset"].astype(np.int64)
            if len(offsets) and offsets.max() + _MESSAGE_HEAD + size > len(buf):
                raise LogError(f"{topic}: a message index points outside its chunk")
            # Row i of a sliding window view is buf[i:i + k]: gathering the rows at the
            # offsets copies each whole record once, with no index array per byte.
            window = sliding_window_view(buf, _MESSAGE_HEAD + size)[offsets]
            records: Any = np.ascontiguousarray(window).view(_record_dtype(size)).ravel()
            if (records["op"] != _MESSAGE_OPCODE).any() or (
                records["len"] != _MESSAGE_HEAD - 9 + size
            ).any():
                n_fields = len(layout[topic])
                raise LogError(f"{topic}: messages are not {size} bytes each as its "
                               f"{n_fields} fields need")  # fmt: skip
            parts[cid].append(records["data"])
            times[cid].append(entries["log_time"])
    out: dict[str, ChannelData] = {}
    for cid, ch in wanted.items():
        fields, dtype = layout[ch.topic], dtypes[cid]
        raw = np.concatenate(parts[cid]) if parts[cid] else np.empty(0, f"V{dtype.itemsize}")
        msgs = raw.view(dtype)
        if len(msgs) and not (msgs["cdr"] == np.void(CDR_LE)).all():
            raise LogError(f"{ch.topic}: a message is not little-endian plain CDR")
        stamps = np.concatenate(times[cid]) if times[cid] else np.empty(0, np.uint64)
        log_time = stamps.astype(np.int64)
        values = msgs["values"]
        if len(log_time) > 1 and (np.diff(log_time) < 0).any():  # file order is time order
            order = np.argsort(log_time, kind="stable")
            values, log_time = values[order], log_time[order]
        schema = summary.schemas.get(ch.schema_id)
        out[ch.topic] = ChannelData(
            ch.topic, schema.name if schema else "", log_time,
            {name: values[:, i] for i, name in enumerate(fields)},
        )  # fmt: skip
    return out


def _json_channel(topic: str, schema_name: str, times: list[int], data: list[bytes]) -> ChannelData:
    """A channel of the JSON format: numeric leaves by dotted path, ``nonfinite`` restored."""
    import orjson

    paths: dict[str, None] = {}
    rows: list[dict[str, float]] = []
    for raw in data:
        flat: dict[str, float] = {}
        obj = orjson.loads(raw)
        _flatten(obj, "", flat)
        for item in obj.get("nonfinite", ()):
            key, _, value = str(item).partition("=")
            flat[key] = float(value)
        paths.update(dict.fromkeys(flat))
        rows.append(flat)
    names = list(paths)
    index = {k: i for i, k in enumerate(names)}
    table = np.full((len(rows), len(names)), np.nan)
    for i, r in enumerate(rows):
        for k, v in r.items():
            table[i, index[k]] = v
    log_time = np.array(times, dtype=np.int64)
    order = np.argsort(log_time, kind="stable")
    table = table[order]
    return ChannelData(topic, schema_name, log_time[order],
                       {k: table[:, i] for i, k in enumerate(names)})  # fmt: skip


def _flatten(obj: Mapping[str, Any], prefix: str, out: dict[str, float]) -> None:
    for key, value in obj.items():
        path = prefix + key
        if isinstance(value, Mapping):
            _flatten(value, path + ".", out)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[path] = float(value)


def _rows(
    path: Path, channels: Mapping[str, ChannelData], *, legacy: bool
) -> tuple[Array, tuple[str, ...]]:
    """The ``(n, WIDTH)`` rows of the current table from the channels' fields."""
    if not channels:
        return np.empty((0, WIDTH)), tuple(SPECS)
    lengths = {t: len(c.log_time) for t, c in channels.items()}
    n = min(lengths.values())
    stamps = [c.log_time[:n] for c in channels.values()]
    if max(lengths.values()) - n > 1 or any(not np.array_equal(s, stamps[0]) for s in stamps[1:]):
        raise LogError(f"{path}: the per-step channels do not hold one message per step "
                       f"(messages per channel: {lengths})")  # fmt: skip
    rows = np.full((n, WIDTH), np.nan)
    filled = np.zeros(WIDTH, dtype=bool)
    for topic, data in channels.items():
        pairs = [(_FIELD_COLUMN.get(LEGACY_FIELDS.get((topic, name), name) if legacy else name), k)
                 for k, name in enumerate(data)]  # fmt: skip
        cols = [c for c, _ in pairs if c is not None]
        if not cols:
            continue
        fields = list(data)
        block = np.column_stack([data[fields[k]][:n] for c, k in pairs if c is not None])
        rows[:, cols] = block
        filled[cols] = True
    missing = tuple(s.name for s in SIGNALS if not filled[COLUMNS[s.name]].all())
    return rows, missing
