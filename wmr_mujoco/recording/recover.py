"""Rebuild an indexed MCAP file from a cut one (a killed run, a full disk)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from wmr_mujoco.outputs import OutputError, why
from wmr_mujoco.recording.reader import MCAP_MAGIC, LogError, chunk_records

__all__ = ["recover"]


def recover(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], *, overwrite: bool = False
) -> int:
    """Rebuild an indexed MCAP from a truncated one (e.g. after the recorder was killed).

    Reads ``src`` front to back with mcap's non-seeking stream reader, keeps every complete
    record (schemas, channels, messages of complete chunks, metadata, attachments) and stops
    at the first incomplete or corrupt one, or at a chunk that would decompress beyond
    :data:`~wmr_mujoco.recording.reader.MAX_CHUNK_BYTES`. Works on complete files too (a
    plain copy). ``dst`` is made under a dot-name beside it and renamed into place once
    whole: an interrupted recovery leaves no half file (which would block the next try),
    and one that recovers nothing (returns 0) leaves nothing.

    Returns:
        The number of messages written to ``dst``.

    Raises:
        FileExistsError: ``dst`` exists and ``overwrite`` is false.
        LogError: ``src`` is not an MCAP file (no MCAP magic at its start).
        OutputError: ``dst`` cannot be written (a full disk); nothing is left of it.
    """
    dst = Path(dst)
    if dst.exists() and not overwrite:
        raise FileExistsError(f"-o {dst}: exists already; refusing to overwrite it")
    with open(src, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise LogError(f"{src}: not an MCAP file (no MCAP magic bytes at the start)")
    new = dst.with_name(f".{dst.name}.{os.getpid()}.new")
    try:
        count = _copy_records(Path(src), new)
        if count:
            os.replace(new, dst)
    except OSError as exc:
        raise OutputError(f"-o {dst}: cannot write: {why(exc)}") from None
    finally:
        new.unlink(missing_ok=True)
    return count


def _copy_records(src: Path, dst: Path) -> int:
    """Every complete record of ``src`` into a new indexed ``dst``; the messages kept."""
    import struct

    from mcap.exceptions import McapError
    from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    count = 0
    with open(src, "rb") as fin, open(dst, "xb") as fout:
        writer = Writer(fout, compression=CompressionType.ZSTD)
        schema_ids: dict[int, int] = {0: 0}
        channel_ids: dict[int, int] = {}
        started = False

        def start(profile: str = "") -> None:
            nonlocal started
            if not started:
                writer.start(profile=profile, library="wmr-mujoco recover (mcap-python)")
                started = True

        def records() -> Iterator[Any]:
            # Chunks decompressed here, in bounded memory, not by the stream reader.
            for rec in StreamReader(fin, emit_chunks=True, validate_crcs=True).records:
                if isinstance(rec, Chunk):
                    yield from chunk_records(rec)
                else:
                    yield rec

        try:
            for rec in records():
                if isinstance(rec, Header):
                    start(rec.profile)
                    continue
                start()
                if isinstance(rec, Schema) and rec.id not in schema_ids:
                    schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel) and rec.id not in channel_ids:
                    channel_ids[rec.id] = writer.register_channel(
                        rec.topic, rec.message_encoding, schema_ids[rec.schema_id], rec.metadata
                    )
                elif isinstance(rec, Message) and rec.channel_id in channel_ids:
                    writer.add_message(
                        channel_ids[rec.channel_id],
                        rec.log_time,
                        rec.data,
                        rec.publish_time,
                        rec.sequence,
                    )
                    count += 1
                elif isinstance(rec, Metadata):
                    writer.add_metadata(rec.name, rec.metadata)
                elif isinstance(rec, Attachment):
                    writer.add_attachment(
                        rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data
                    )
        except (McapError, EOFError, struct.error, ValueError, KeyError):
            pass  # the truncated or corrupt tail (LogError: a refused chunk): keep what came before
        start()
        writer.finish()
    return count
