"""Helpers of the hostile-input tests: a plugin distribution that misbehaves on purpose
(installed for real with pip), logs rewritten with crafted metadata, channels or chunks,
and a process's view of its signals.

They live in this importable module (pytest's ``pythonpath`` has ``tests/``) so that the
test modules share them without importing one another.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

WMR = [sys.executable, "-m", "wmr_mujoco.cli"]

#: The step at which a hostile plugin misbehaves (0 is the first control step).
FAIL_AT = 5

#: What each entry point of the hostile plugin does at step FAIL_AT (or before).
BEHAVIOURS = {
    "good": "nothing wrong: a proportional torque loop",
    "raises": "compute raises RuntimeError",
    "none": "compute returns None",
    "scalar": "compute returns a float",
    "string": "compute returns a str",
    "three": "compute returns a torque of three entries",
    "nan_tau": "compute returns a NaN torque",
    "nan_error": "compute returns a NaN tracking error",
    "exits": "compute calls sys.exit(0)",
    "bad_reset": "reset raises",
    "factory_raises": "the factory raises",
    "factory_none": "the factory returns None",
    "factory_exits": "the factory calls sys.exit(3)",
}

#: The compiled plugins (a configuration, a state and a step function the loop compiles).
COMPILED = {
    "c_raises": "its step function raises ValueError at step FAIL_AT",
    "c_three": "its step function returns a torque of three entries",
    "c_python": "its step function imports a module (numba cannot compile it)",
    "c_state": "its step function returns a state of another type",
}

PLUGIN = '''
"""Controllers that misbehave on purpose, one entry point each (tests/hostile_helpers.py)."""
import math
import sys

from wmr_mujoco.control import AdaptiveKinematicController, ControlOutput

FAIL_AT = {fail_at}


class Hostile:
    def __init__(self, spec, how):
        self.name = how
        self.how = how
        self.gain = float(spec.options.get("gain", 30.0))
        self.kin = AdaptiveKinematicController(law="fixed", d_hat0=spec.nominal.d)

    def reset(self, dt):
        if self.how == "bad_reset":
            raise RuntimeError("no reset today")
        self.kin.reset()
        self.k = 0

    def compute(self, t, pose, v, ref):
        k, self.k = self.k, self.k + 1
        cmd = self.kin.command(pose, v, tuple(ref.q), tuple(ref.v), tuple(ref.v_dot))
        f = self.gain * (cmd.v_star[0] - v[0])
        n = self.gain * (cmd.v_star[1] - v[1])
        tau, e, z = (f + n, f - n), cmd.e, (0.0, 0.0)
        if k == FAIL_AT:
            how = self.how
            if how == "raises":
                raise RuntimeError("the plugin broke")
            if how == "none":
                return None
            if how == "scalar":
                return 3.0
            if how == "string":
                return "tau"
            if how == "three":
                tau = (1.0, 2.0, 3.0)
            if how == "nan_tau":
                tau = (math.nan, 0.0)
            if how == "nan_error":
                e = (math.nan, 0.0, 0.0)
            if how == "exits":
                sys.exit(0)
        return ControlOutput(tau, tau, z, z, e, cmd.v_star, cmd.v_star_dot, z, cmd.d_hat, z)

    def adaptive_state(self):
        return {{}}


def _factory(how):
    def make(spec):
        if how == "factory_raises":
            raise ValueError("cannot build")
        if how == "factory_none":
            return None
        if how == "factory_exits":
            sys.exit(3)
        return Hostile(spec, how)
    return make


for _how in {names!r}:
    globals()[_how] = _factory(_how)


# ---- compiled plugins: one configuration type (and step function) each
from typing import NamedTuple

from wmr_mujoco.control import StepController, control_step


class CState(NamedTuple):
    k: float


def _out(tau):
    z = (0.0, 0.0)
    return ControlOutput(tau, z, tau, z, (0.0, 0.0, 0.0), z, z, z, 0.0, z)


class CRaises(NamedTuple):
    at: float


@control_step.register
def _c_raises(cfg: CRaises, state, dt, t, pose, v, ref):
    if state.k >= cfg.at:
        raise ValueError("the compiled plugin broke")
    return _out((0.0, 0.0)), CState(state.k + 1.0)


class CThree(NamedTuple):
    at: float


@control_step.register
def _c_three(cfg: CThree, state, dt, t, pose, v, ref):
    return _out((0.0, 0.0, 1.0)), CState(state.k + 1.0)


class CPython(NamedTuple):
    at: float


@control_step.register
def _c_python(cfg: CPython, state, dt, t, pose, v, ref):
    import json
    return _out((float(len(json.dumps([1]))), 0.0)), CState(state.k + 1.0)


class CStateCfg(NamedTuple):
    at: float


@control_step.register
def _c_state(cfg: CStateCfg, state, dt, t, pose, v, ref):
    return _out((0.0, 0.0)), (state.k, 1.0)


def _compiled(name, cfg_type):
    def make(spec):
        return StepController(name, cfg_type(float(FAIL_AT)), lambda cfg: CState(0.0))
    return make


c_raises = _compiled("c_raises", CRaises)
c_three = _compiled("c_three", CThree)
c_python = _compiled("c_python", CPython)
c_state = _compiled("c_state", CStateCfg)
'''

PYPROJECT = """
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "wmr-hostile-plugin"
version = "0.0.1"

[project.entry-points."wmr_mujoco.controllers"]
{entry_points}
missing = "wmr_no_such_module:make"

[tool.setuptools]
py-modules = ["wmr_hostile_plugin"]
"""


def install_hostile_plugin(src: Path, target: Path) -> Path:
    """Write the hostile plugin distribution into ``src`` and pip-install it into
    ``target`` (a folder to put on ``PYTHONPATH``); ``target``."""
    names = tuple(BEHAVIOURS)
    (src / "wmr_hostile_plugin.py").write_text(
        textwrap.dedent(PLUGIN.format(fail_at=FAIL_AT, names=names))
    )
    eps = "\n".join(f'{n} = "wmr_hostile_plugin:{n}"' for n in (*names, *COMPILED))
    (src / "pyproject.toml").write_text(PYPROJECT.format(entry_points=eps))
    return pip_install(src, target)


def pip_install(src: Path, target: Path) -> Path:
    """Install the distribution in ``src`` with pip into ``target`` (a folder to put on
    ``PYTHONPATH``), as a user would install a plugin; ``target``."""
    cmd = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target",
           str(target), str(src)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    return target


def assert_one_line(proc: subprocess.CompletedProcess[str], code: int, *needles: str) -> str:
    """Exit ``code``, exactly one line on stderr holding every needle, no traceback."""
    assert proc.returncode == code, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr[-3000:]
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# --------------------------------------------------------------------------- crafted logs
Change = Callable[[str, dict[str, str]], dict[str, str] | None]


def metadata_changes(changes: list[tuple[str, str, str | None]]) -> Change:
    """A :func:`rewrite_log` change: each ``(record, key, value)`` sets ``record``'s ``key``
    to ``value`` (``None``: removes it)."""

    def change(name: str, record: dict[str, str]) -> dict[str, str]:
        for rec, key, value in changes:
            if rec == name:
                if value is None:
                    record.pop(key, None)
                else:
                    record[key] = value
        return record

    return change


def rewrite_log(
    src: Path,
    dst: Path,
    *,
    metadata: Change | None = None,
    encoding: Mapping[str, str] | None = None,
    schema_data: Mapping[str, bytes] | None = None,
) -> Path:
    """Copy the log ``src`` to ``dst`` with the mcap package's writer, changing what is
    asked: ``metadata(name, record) -> record`` (``None`` drops the record), the message
    encoding of topics (``{topic: encoding}``), the schema bytes of topics."""
    encoding = dict(encoding or {})
    schema_data = dict(schema_data or {})
    with src.open("rb") as f, dst.open("wb") as g:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        w = Writer(g, compression=CompressionType.ZSTD)
        w.start()
        by_topic = {ch.schema_id: ch.topic for ch in summary.channels.values()}
        sids = {}
        for k, sc in summary.schemas.items():
            data = schema_data.get(by_topic.get(k, ""), sc.data)
            sids[k] = w.register_schema(sc.name, sc.encoding, data)
        cids = {}
        for k, ch in summary.channels.items():
            enc = encoding.get(ch.topic, ch.message_encoding)
            cids[k] = w.register_channel(ch.topic, enc, sids[ch.schema_id], ch.metadata)
        for m in reader.iter_metadata():
            record = dict(m.metadata) if metadata is None else metadata(m.name, dict(m.metadata))
            if record is not None:
                w.add_metadata(m.name, record)
        for a in reader.iter_attachments():
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for _, ch, msg in reader.iter_messages(log_time_order=False):
            w.add_message(cids[ch.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
        w.finish()
    return dst


def set_metadata(name: str, key: str, value: str | None) -> Change:
    """A :func:`rewrite_log` change: ``name``'s ``key`` set to ``value`` (``None``: removed)."""
    return metadata_changes([(name, key, value)])


def zip_bomb_log(
    path: Path, *, uncompressed: int, claim: int | None = None, topic: str = "/wmr/step"
) -> Path:
    """An indexed MCAP file of a few kilobytes whose one chunk decompresses to
    ``uncompressed`` bytes of zeros; its record and chunk index say ``claim`` bytes (by
    default the truth). The chunk holds a ``topic`` message and the log a ``scenario``
    metadata record, so that it passes every check made before a chunk is read."""
    import zstandard
    from mcap.data_stream import RecordBuilder
    from mcap.records import (
        Channel,
        Chunk,
        ChunkIndex,
        DataEnd,
        Footer,
        Header,
        MessageIndex,
        Metadata,
        MetadataIndex,
        Schema,
        Statistics,
    )

    compressor = zstandard.ZstdCompressor(level=3).compressobj()
    block, left, parts = b"\0" * (1 << 20), uncompressed, []
    while left > 0:  # streamed: the zeros are never held whole
        parts.append(compressor.compress(block[: min(left, len(block))]))
        left -= len(block)
    parts.append(compressor.flush())
    compressed = b"".join(parts)
    size = uncompressed if claim is None else claim
    out = bytearray(MAGIC)

    def put(record: Any) -> tuple[int, int]:
        builder = RecordBuilder()
        record.write(builder)
        start = len(out)
        out.extend(builder.end())
        return start, len(out) - start

    schema = Schema(id=1, name="wmr.Step", encoding="ros2msg", data=b"float64 t")
    channel = Channel(id=1, topic=topic, message_encoding="cdr", schema_id=1, metadata={})
    meta = Metadata(name="scenario", metadata={"name": "bomb", "toml": ""})
    put(Header(profile="", library="a zip bomb"))
    put(schema)
    put(channel)
    meta_at = put(meta)
    chunk = Chunk(message_start_time=0, message_end_time=0, uncompressed_size=size,
                  uncompressed_crc=0, compression="zstd", data=compressed)  # fmt: skip
    chunk_at = put(chunk)
    index_at = put(MessageIndex(channel_id=1, records=[(0, 0)]))
    put(DataEnd(data_section_crc=0))
    summary_start = len(out)
    builder = RecordBuilder()
    schema.write(builder)
    channel.write(builder)
    Statistics(message_count=1, schema_count=1, channel_count=1, attachment_count=0,
               metadata_count=1, chunk_count=1, message_start_time=0, message_end_time=0,
               channel_message_counts={1: 1}).write(builder)  # fmt: skip
    ChunkIndex(message_start_time=0, message_end_time=0, chunk_start_offset=chunk_at[0],
               chunk_length=chunk_at[1], message_index_offsets={1: index_at[0]},
               message_index_length=index_at[1], compression="zstd",
               compressed_size=len(compressed), uncompressed_size=size).write(builder)  # fmt: skip
    MetadataIndex(offset=meta_at[0], length=meta_at[1], name="scenario").write(builder)
    out.extend(builder.end())
    put(Footer(summary_start=summary_start, summary_offset_start=0, summary_crc=0))
    out.extend(MAGIC)
    path.write_bytes(bytes(out))
    return path


MAGIC = b"\x89MCAP0\r\n"
