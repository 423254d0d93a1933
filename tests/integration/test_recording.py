"""McapRecorder, recover() and load(): indexed files, bit-exact round trip, channels derived
from the signal table, the scene from the compiled model, old logs, crashes."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pytest
from mcap.reader import make_reader

from wmr_mujoco import model as model_mod
from wmr_mujoco.names import CASTERS, WHEELS
from wmr_mujoco.params import RobotParams
from wmr_mujoco.recording import (
    CHANNELS,
    FORMAT,
    REFERENCE_RGBA,
    LogError,
    McapRecorder,
    RobotGeometry,
    load,
    recover,
)
from wmr_mujoco.recording.channels import _channels, channel_for
from wmr_mujoco.recording.scene import (
    CHASSIS_ALPHA,
    FLOOR_MARGIN_M,
    MARKER_GAP_M,
    REFERENCE_LINE_PX,
)
from wmr_mujoco.recording.views import VIEW, VIEW_TOPIC, view_values
from wmr_mujoco.signals import COLUMNS, SIGNALS, SPECS, WIDTH, Signals, SignalSpec

Rows = Callable[..., np.ndarray]
FIXTURES = Path(__file__).parents[1] / "data"
TOPICS = [c.topic for c in CHANNELS]


def record(path: Path, rows: np.ndarray, model_xml: str, block: int = 97, **kwargs: object) -> None:
    with McapRecorder(
        path,
        model_xml=model_xml,
        metadata={"scenario": {"name": "test", "sim.duration": "1.0"}},
        attachments={"scenario.toml": b"[sim]\nduration = 1.0\n"},
        **kwargs,  # type: ignore[arg-type]
    ) as rec:
        for a in range(0, len(rows), block):  # blocks of odd sizes, as the step loop hands them
            rec.record_rows(rows[a : a + block])


def summary_counts(path: Path) -> tuple[dict[str, int], int]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert summary.statistics is not None
    by_topic = {
        ch.topic: summary.statistics.channel_message_counts.get(cid, 0)
        for cid, ch in summary.channels.items()
    }
    return by_topic, len(summary.chunk_indexes)


def test_every_signal_is_a_field_of_its_topic() -> None:
    fields = {c.topic: c.fields for c in CHANNELS}
    assert list(fields) == list(dict.fromkeys(s.topic for s in SIGNALS))
    for s in SIGNALS:
        assert set(s.fields) <= set(fields[s.topic]), s.name
        for f in s.fields:  # ... and named in the channel's ros2msg schema
            leaf = f.rsplit(".", 1)[-1]
            assert leaf in channel_for(s.topic).schema, f
    assert sum(len(c.columns) for c in CHANNELS) == WIDTH
    assert sorted(np.concatenate([c.columns for c in CHANNELS])) == list(range(WIDTH))
    with pytest.raises(KeyError, match="/wmr/nope"):
        channel_for("/wmr/nope")


def test_a_new_signal_needs_no_edit_in_recording() -> None:
    """A signal added to the table becomes a field of its topic, with a nested type for its
    components (as e_v = v* - v will)."""
    extra = SignalSpec("e_v", ("u", "w"), "m/s, rad/s", "velocity error v* - v", "/wmr/step")
    table = _channels((*SIGNALS, extra))
    errors = next(c for c in table if c.topic == "/wmr/step")
    assert errors.fields[-2:] == ("e_v.u", "e_v.w")
    assert "wmr_mujoco/UW e_v" in errors.schema
    assert list(errors.columns[-2:]) == [WIDTH, WIDTH + 1]  # after every column of today
    assert errors.message_size == 4 + 8 + 8 * len(errors.fields)


def test_file_is_indexed_with_right_counts(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    path = tmp_path / "run.mcap"
    record(path, synthetic_rows(1000), model_xml, display_rate_hz=50.0, scene_rate_hz=5.0,
           chunk_size=64 * 1024)  # fmt: skip
    counts, n_chunks = summary_counts(path)
    assert n_chunks > 1
    for topic in TOPICS:
        assert counts[topic] == 1000
    assert counts["/tf"] == 50  # t = 0, 0.02, ..., 0.98
    assert counts["/scene"] == 5
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        by_topic = {ch.topic: ch for ch in summary.channels.values()}
        for c in CHANNELS:
            ch = by_topic[c.topic]
            schema = summary.schemas[ch.schema_id]
            assert (ch.message_encoding, schema.encoding) == ("cdr", "ros2msg")
            assert schema.name == c.schema_name
        assert summary.schemas[by_topic["/tf"].schema_id].name == "foxglove.FrameTransforms"
        # Every chunk has its message index (the indexed reader needs them).
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        atts = {a.name: a for a in reader.iter_attachments()}
    assert meta["scenario"] == {"name": "test", "sim.duration": "1.0"}
    assert meta["wmr.recording"]["format"] == FORMAT
    assert [s["name"] for s in json.loads(meta["wmr.recording"]["signals"])] == list(SPECS)
    assert meta["versions"]["numpy"] == np.__version__
    assert {"wmr-mujoco", "mujoco", "foxglove-sdk", "mcap", "python"} <= set(meta["versions"])
    assert atts["scenario.toml"].data == b"[sim]\nduration = 1.0\n"
    assert atts["scenario.toml"].media_type == "application/toml"
    assert atts["model.xml"].data == model_xml.encode()


def test_round_trip_is_bit_exact_nan_included(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    """Every column but t holds arbitrary float64 bit patterns: NaNs with payloads, signed
    zeros, infinities, subnormals. load() gives back every bit."""
    rows = synthetic_rows(300)
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**63, size=(300, WIDTH), dtype=np.uint64) * np.uint64(2)
    bits |= rng.integers(0, 2, size=(300, WIDTH), dtype=np.uint64)
    noise = bits.view(np.float64)
    others = [c for c in range(WIDTH) if c != COLUMNS["t"].start]
    rows[:, others] = noise[:, others]
    rows[5, others[:4]] = [math.nan, -math.inf, -0.0, 5e-324]
    assert np.isnan(rows).any()
    path = tmp_path / "run.mcap"
    record(path, rows, model_xml)
    log = load(path)
    assert log.format == FORMAT and log.missing == ()
    np.testing.assert_array_equal(log.rows.view(np.uint64), rows.view(np.uint64))
    sig = log.signals()
    assert isinstance(sig, Signals)
    assert sig["tau"].shape == (300, 2)
    step = log["/wmr/step"]
    assert step.schema_name == "wmr_mujoco/msg/Step"
    np.testing.assert_array_equal(step.log_time, np.round(rows[:, 0] * 1e9).astype(np.int64))
    tau_right = log.channel("/wmr/step").field("tau.right")
    np.testing.assert_array_equal(tau_right.view(np.uint64),
                                  rows[:, COLUMNS["tau"].start].view(np.uint64))  # fmt: skip
    assert set(log["/wmr/step"]) == set(channel_for("/wmr/step").fields)
    assert log.metadata["scenario"]["name"] == "test"
    assert log.attachments["model.xml"] == model_xml.encode()
    assert log.message_counts["/wmr/step"] == 300


def test_foxglove_decoders_read_every_message(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str, node_modules: Path
) -> None:
    """Foxglove's own parser and CDR reader (npm @foxglove/rosmsg, rosmsg2-serialization)
    decode every message to the recorded bits, with header.stamp = log time."""
    rows = synthetic_rows(400)
    rows[7, COLUMNS["tau"]] = [math.nan, -math.inf]
    path = tmp_path / "run.mcap"
    record(path, rows, model_xml)
    proc = subprocess.run(["node", str(node_modules.parent / "decode-mcap.mjs"), str(path)],
                          capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    decoded = json.loads(proc.stdout)
    assert set(decoded) == {*TOPICS, VIEW_TOPIC}
    # /wmr/view at the display rate (50 Hz: every 20th row), from the same rows.
    view = decoded[VIEW_TOPIC]
    assert view["count"] == 20 and view["stampMismatches"] == 0
    want_view = view_values(rows[::20], 0.0)
    fields = [f.replace("[", ".").rstrip("]") for f in VIEW.fields]  # xy_x[0] -> xy_x.0
    assert list(view["fields"]) == fields
    for k, field in enumerate(fields):
        want = [format(int(b), "016x") for b in want_view[:, k].view(np.uint64)]
        assert view["fields"][field] == want, field
    for c in CHANNELS:
        entry = decoded[c.topic]
        assert entry["count"] == 400
        assert entry["stampMismatches"] == 0
        assert list(entry["fields"]) == list(c.fields)
        for field, col in zip(c.fields, c.columns, strict=True):
            want = [format(int(b), "016x") for b in rows[:, col].view(np.uint64)]
            assert entry["fields"][field] == want, field


def test_refuses_to_overwrite(tmp_path: Path, synthetic_rows: Rows, model_xml: str) -> None:
    path = tmp_path / "run.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(FileExistsError, match=r"run\.mcap"):
        McapRecorder(path, model_xml=model_xml)
    assert path.read_bytes() == b"precious"
    record(path, synthetic_rows(1), model_xml, overwrite=True)
    assert summary_counts(path)[0]["/wmr/step"] == 1


def test_bad_rows_are_refused(tmp_path: Path, synthetic_rows: Rows, model_xml: str) -> None:
    rows = synthetic_rows(3)
    with McapRecorder(tmp_path / "run.mcap", model_xml=model_xml) as rec:
        with pytest.raises(ValueError, match=f"rows must have shape \\(k, {WIDTH}\\)"):
            rec.record_rows(rows[:, :-1])
        bad = rows.copy()
        bad[1, 0] = -1e-3
        with pytest.raises(ValueError, match="simulation time must be finite and >= 0"):
            rec.record_rows(bad)
        rec.record_rows(rows)
    assert rec.rows == 3
    assert summary_counts(tmp_path / "run.mcap")[0]["/wmr/step"] == 3


def test_exception_inside_with_still_finalises(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    path = tmp_path / "run.mcap"
    opened: list[McapRecorder] = []

    def run() -> None:
        with McapRecorder(path, model_xml=model_xml) as rec:
            opened.append(rec)
            rec.record_rows(synthetic_rows(10))
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        run()
    assert summary_counts(path)[0]["/wmr/step"] == 10
    with pytest.raises(RuntimeError, match="closed"):
        opened[0].record_rows(synthetic_rows(1))


def test_two_recorders_in_one_process_do_not_share_channels(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    with McapRecorder(a, model_xml=model_xml) as ra, McapRecorder(b, model_xml=model_xml) as rb:
        ra.record_rows(synthetic_rows(5))
        rb.record_rows(synthetic_rows(1))
    assert summary_counts(a)[0]["/wmr/step"] == 5
    assert summary_counts(b)[0]["/wmr/step"] == 1


# --- the scene ---------------------------------------------------------------------------


@pytest.mark.parametrize("caster", CASTERS)
@pytest.mark.parametrize("wheel", WHEELS)
def test_geometry_from_the_compiled_model(caster: str, wheel: str) -> None:
    """One code path for every variant: frames and visible shapes are the model's bodies and
    geoms below the chassis, sizes and colours as MuJoCo compiled them."""
    model = mujoco.MjModel.from_xml_string(
        model_mod.to_xml(RobotParams(), caster=caster, wheel=wheel)  # type: ignore[arg-type]
    )
    g = RobotGeometry.from_model(model)
    chassis = model.body("chassis")
    below = {model.body(b).name for b in range(model.nbody)
             if b != chassis.id and model.body_rootid[b] == chassis.id}  # fmt: skip
    assert {f.name for f in g.frames} == below
    assert {f.name: f.wheel for f in g.frames if f.wheel} == {"wheel_right": "right",
                                                            "wheel_left": "left"}  # fmt: skip
    assert g.pc_local == pytest.approx(tuple(model.site("Pc").pos))
    assert g.d == pytest.approx(RobotParams().d)
    assert g.base_height == pytest.approx(float(chassis.pos[2]))
    visible = [i for i in range(model.ngeom)
               if model.geom_bodyid[i] != 0 and model.geom_group[i] <= 2]  # fmt: skip
    n_capsules = sum(model.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE for i in visible)
    assert len(g.shapes) == len(visible) + 2 * n_capsules  # a capsule: cylinder + 2 spheres
    wheel_cyl = next(s for s in g.shapes if s.frame == "wheel_right" and s.kind == "cylinder")
    size = model.geom("wheel_right_visual").size
    assert wheel_cyl.size == pytest.approx((2 * size[0], 2 * size[0], 2 * size[1]))
    chassis_box = next(s for s in g.shapes if s.frame == "base_link" and s.kind == "cube")
    mat_rgba = model.mat_rgba[int(model.geom_matid[model.geom("chassis_visual").id])]
    assert chassis_box.rgba[:3] == pytest.approx(tuple(mat_rgba[:3]))
    assert chassis_box.rgba[3] == pytest.approx(mat_rgba[3] * CHASSIS_ALPHA)
    assert chassis_box.rgba[3] < 1.0
    # Everything else keeps its own opacity: the casters (on the chassis body when they
    # are balls) are as opaque as their material.
    for name in ("caster_front", "caster_rear", "caster_front_wheel", "caster_rear_wheel"):
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if gid < 0:
            continue
        mat = model.mat_rgba[int(model.geom_matid[gid])]
        centre = tuple(model.geom_pos[gid])
        frame = "base_link" if model.geom_bodyid[gid] == chassis.id else model.body(
            int(model.geom_bodyid[gid])).name  # fmt: skip
        caster = next(s for s in g.shapes if s.frame == frame and s.kind == "sphere"
                      and s.pos == pytest.approx(centre))  # fmt: skip
        assert caster.rgba == pytest.approx(tuple(mat)), name
    # The chassis's top: the deck box's top face, from its compiled size.
    deck = model.geom("chassis_visual")
    assert g.top_height == pytest.approx(float(deck.pos[2] + deck.size[2]))
    with pytest.raises(ValueError, match="chassis"):
        RobotGeometry.from_model(mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>"))


def _decode(schema: object, data: bytes) -> object:
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)  # type: ignore[attr-defined]
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))  # type: ignore[attr-defined]
    return cls.FromString(data)


def test_tf_places_p0_behind_pc_and_turns_the_wheels(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    path = tmp_path / "run.mcap"
    rows = synthetic_rows(1)
    rows[0, COLUMNS["pose"]] = [3.4, 2.0, math.pi / 2]
    rows[0, COLUMNS["wheel_angle"]] = [math.pi, 0.0]
    record(path, rows, model_xml)
    with open(path, "rb") as f:
        schema, _, msg = next(iter(make_reader(f).iter_messages(topics=["/tf"])))
    tfs = {t.child_frame_id: t for t in _decode(schema, msg.data).transforms}  # type: ignore[attr-defined]
    base = tfs["base_link"]
    d = RobotParams().d
    # Heading +y: P0 is d behind Pc along y.
    assert (base.translation.x, base.translation.y) == pytest.approx((3.4, 2.0 - d))
    assert base.parent_frame_id == "world"
    wheel = tfs["wheel_right"].rotation  # half a turn about the hinge axis y
    assert (wheel.x, wheel.y, wheel.z, wheel.w) == pytest.approx((0.0, 1.0, 0.0, 0.0), abs=1e-12)
    assert tfs["wheel_left"].rotation.w == pytest.approx(1.0)
    ref = tfs["reference"]
    assert ref.parent_frame_id == "world"
    # The marker sits just above the chassis: the deck box's top (its half-height above
    # base_link) plus the gap, not its bounding sphere's (about 1 m higher).
    model = mujoco.MjModel.from_xml_string(model_xml)
    deck = model.geom("chassis_visual")
    top = float(deck.pos[2] + deck.size[2])
    assert ref.translation.z == pytest.approx(base.translation.z + top + MARKER_GAP_M)
    assert ref.translation.z - base.translation.z < 0.15


def test_scene_draws_a_thick_reference_path_above_the_grid(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    path = tmp_path / "run.mcap"
    ref = np.column_stack([np.linspace(0, 12, 3000), np.sin(np.linspace(0, 12, 3000))])
    record(path, synthetic_rows(1), model_xml, reference_path=ref, max_path_points=500)
    with open(path, "rb") as f:
        schema, _, msg = next(iter(make_reader(f).iter_messages(topics=["/scene"])))
    entities = {e.id: e for e in _decode(schema, msg.data).entities}  # type: ignore[attr-defined]
    line = entities["reference/path"].lines[0]
    assert line.scale_invariant and line.thickness == REFERENCE_LINE_PX >= 3
    assert (line.color.r, line.color.g, line.color.b) == pytest.approx(REFERENCE_RGBA[:3])
    assert 400 <= len(line.points) <= 500
    assert {"robot/base_link", "robot/wheel_right", "robot/wheel_left", "reference/marker",
            "travelled/path"} <= set(entities)  # fmt: skip
    assert entities["robot/base_link"].cubes[0].color.a < 1.0
    # The floor: grid lines in world under the whole reference path, with the margin.
    floor = entities["world/floor"]
    assert floor.frame_id == "world"
    grid = floor.lines[0]
    assert grid.type == 2  # LINE_LIST
    xs = [p.x for p in grid.points]
    ys = [p.y for p in grid.points]
    assert (
        min(xs) <= ref[:, 0].min() - FLOOR_MARGIN_M and max(xs) >= ref[:, 0].max() + FLOOR_MARGIN_M
    )
    assert (
        min(ys) <= ref[:, 1].min() - FLOOR_MARGIN_M and max(ys) >= ref[:, 1].max() + FLOOR_MARGIN_M
    )


def test_the_floor_grows_under_the_travelled_path(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    """Without a fixed reference path, the floor covers wherever the robot and the reference
    went, by the end of the run (a grid that followed the robot would not)."""
    path = tmp_path / "run.mcap"
    rows = synthetic_rows(3000)
    t = rows[:, 0]
    rows[:, COLUMNS["pose"]] = np.column_stack([8.0 * t, -5.0 * t, np.zeros_like(t)])
    rows[:, COLUMNS["q_r"]] = rows[:, COLUMNS["pose"]] + 0.1
    record(path, rows, model_xml)
    with open(path, "rb") as f:
        *_, (schema, _, msg) = make_reader(f).iter_messages(topics=["/scene"])
    entities = {e.id: e for e in _decode(schema, msg.data).entities}  # type: ignore[attr-defined]
    points = entities["world/floor"].lines[0].points
    xs, ys = [p.x for p in points], [p.y for p in points]
    seen = rows[: int(np.searchsorted(t, msg.log_time / 1e9, side="right"))]
    for cols in (COLUMNS["pose"], COLUMNS["q_r"]):
        x, y = seen[:, cols.start], seen[:, cols.start + 1]
        assert min(xs) <= x.min() - FLOOR_MARGIN_M and max(xs) >= x.max() + FLOOR_MARGIN_M
        assert min(ys) <= y.min() - FLOOR_MARGIN_M and max(ys) >= y.max() + FLOOR_MARGIN_M


def test_travelled_path_stays_bounded(tmp_path: Path, synthetic_rows: Rows, model_xml: str) -> None:
    path = tmp_path / "run.mcap"
    record(path, synthetic_rows(2001), model_xml, display_rate_hz=1000.0, scene_rate_hz=1.0,
           max_path_points=50)  # fmt: skip
    with open(path, "rb") as f:
        sizes = [len(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/scene"])]
    assert len(sizes) == 3
    # 2000 travelled points would be ~50 kB; the thinned path keeps the message small.
    assert max(sizes) < 12_000


# --- reading: old logs, refused files ----------------------------------------------------


def test_logs_of_the_json_format_still_load() -> None:
    """A log written by the JSON-channel recorder (wmr-mcap/1) of paper-disturbance, 0.1 s,
    loads to the rows a run of today computes (the same scenario and seed)."""
    from wmr_mujoco import config, runner

    log = load(FIXTURES / "paper-disturbance-0.1s-json.mcap")
    assert log.format == "wmr-mcap/1"
    # (written with the casters fixed to the chassis: robot.suspension = "rigid")
    scn = config.load("paper-disturbance", ["sim.duration=0.1", "robot.suspension=rigid"])
    run = runner.run(scn).result
    want = Signals.from_arrays(run.signals)
    present = [s.name for s in SIGNALS if s.name not in log.missing]
    assert {"t", "pose", "tau", "tau_d_hat", "d_hat", "s", "slip"} <= set(present)
    for name in present:
        np.testing.assert_allclose(log.signals()[name], want[name], rtol=1e-12, atol=1e-12,
                                   err_msg=name)  # fmt: skip
    for name in log.missing:
        assert np.isnan(log.signals()[name]).all(), name


def test_logs_of_a_topic_per_group_still_load() -> None:
    """A log of the CDR format as first written, one topic per group of signals
    (``/wmr/state``, ``/wmr/control``...: paper-disturbance, 0.2 s), loads through its own
    table to the rows a run of today computes: bit for bit under the MuJoCo that wrote it,
    to the tolerance of ``test_same_numbers.py`` under another (MuJoCo 4.2 moved the last
    bits of the pose by up to 2.5e-13 relative; a column read from the wrong place, or a
    float64 read as float32, is off by far more)."""
    from wmr_mujoco import config, runner

    log = load(FIXTURES / "paper-disturbance-0.2s-topics.mcap")
    assert {"/wmr/state", "/wmr/control", "/wmr/adaptation"} <= set(log.channels)
    assert log.missing == ()
    # (written with the casters fixed to the chassis: robot.suspension = "rigid")
    scn = config.load("paper-disturbance", ["sim.duration=0.2", "robot.suspension=rigid"])
    run = runner.run(scn).result
    want = Signals.from_arrays(run.signals)
    for s in SIGNALS:
        np.testing.assert_allclose(log.signals()[s.name], want[s.name], rtol=1e-9, atol=1e-12,
                                   err_msg=s.name)  # fmt: skip


def test_load_refuses_what_is_not_a_log(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(LogError, match="not an MCAP file"):
        load(junk)
    with pytest.raises(LogError, match="cannot open"):
        load(tmp_path / "missing.mcap")
    good = tmp_path / "run.mcap"
    record(good, synthetic_rows(2000), model_xml, chunk_size=32 * 1024)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(LogError, match="wmr recover"):
        load(cut)
    # An MCAP file of another program.
    import foxglove

    other = tmp_path / "other.mcap"
    ctx = foxglove.Context()
    with foxglove.open_mcap(other, context=ctx):
        foxglove.Channel("/x", context=ctx).log({"a": 1})
    with pytest.raises(LogError, match="not a wmr-mujoco log"):
        load(other)


def test_load_of_a_60_s_log_is_fast_enough_to_be_one_read(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    """No Python per message: 60 s of rows, 360 000 per-step messages, come back whole.

    (The time itself is measured by scripts/bench.py; here: the count and the bits.)"""
    rows = synthetic_rows(60_000, seed=3)
    path = tmp_path / "run.mcap"
    record(path, rows, model_xml, block=1000, display_rate_hz=1.0, scene_rate_hz=0.1)
    log = load(path)
    np.testing.assert_array_equal(log.rows.view(np.uint64), rows.view(np.uint64))


# --- recovery and crashes ----------------------------------------------------------------


def test_recover_copies_a_complete_file(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    src, dst = tmp_path / "run.mcap", tmp_path / "fixed.mcap"
    record(src, synthetic_rows(100), model_xml)
    n = recover(src, dst)
    assert n == sum(summary_counts(src)[0].values())
    assert summary_counts(dst)[0] == summary_counts(src)[0]
    np.testing.assert_array_equal(load(dst).rows.view(np.uint64), load(src).rows.view(np.uint64))
    with pytest.raises(FileExistsError):
        recover(src, dst)


def test_recover_a_cut_file(tmp_path: Path, synthetic_rows: Rows, model_xml: str) -> None:
    src, dst = tmp_path / "run.mcap", tmp_path / "fixed.mcap"
    rows = synthetic_rows(2000)
    record(src, rows, model_xml, chunk_size=32 * 1024)
    data = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    n = recover(cut, dst)
    counts, n_chunks = summary_counts(dst)
    assert 0 < n == sum(counts.values()) < sum(summary_counts(src)[0].values())
    assert n_chunks > 0
    log = load(dst)
    k = len(log.rows)
    assert 0 < k < 2000
    np.testing.assert_array_equal(log.rows.view(np.uint64), rows[:k].view(np.uint64))  # a prefix
    assert log.attachments["model.xml"] == model_xml.encode()


CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from wmr_mujoco import model
    from wmr_mujoco.params import RobotParams
    from wmr_mujoco.recording import McapRecorder
    from wmr_mujoco.signals import WIDTH
    rows = np.random.default_rng(0).normal(size=(100_000, WIDTH))
    rows[:, 0] = np.arange(len(rows)) * 1e-3
    xml = model.to_xml(RobotParams())
    with McapRecorder({path!r}, model_xml=xml, flush_interval_s=0.05) as rec:
        rec.record_rows(rows[:500])
        rec.flush()
        print("ready", flush=True)
        for k in range(500, len(rows), 10):
            rec.record_rows(rows[k : k + 10])
            time.sleep(0.002)
    """
)


def start_child(path: Path) -> subprocess.Popen[str]:
    code = CHILD.format(path=str(path))
    child = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert child.stdout is not None
    line = child.stdout.readline()
    if line.strip() != "ready":
        child.kill()
        raise AssertionError(f"child did not start: {line!r} {child.stderr.read()!r}")  # type: ignore[union-attr]
    time.sleep(0.3)  # let it write (and flush) some more
    return child


@pytest.mark.slow
def test_sigint_leaves_an_indexed_file(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    child = start_child(path)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=20)
    assert "KeyboardInterrupt" in err
    counts, n_chunks = summary_counts(path)
    assert n_chunks > 0
    assert counts["/wmr/step"] > 500
    assert len(load(path).rows) == counts["/wmr/step"]


@pytest.mark.slow
def test_sigkill_then_recover(tmp_path: Path) -> None:
    path, fixed = tmp_path / "run.mcap", tmp_path / "fixed.mcap"
    child = start_child(path)
    os.kill(child.pid, signal.SIGKILL)
    child.communicate(timeout=20)
    with pytest.raises(LogError, match="wmr recover"):
        load(path)  # no footer: not readable indexed
    n = recover(path, fixed)
    counts, _ = summary_counts(fixed)
    assert n == sum(counts.values())
    # Everything up to the explicit flush at 500 rows survived, and more after it.
    assert counts["/wmr/step"] >= 500
    t = load(fixed).signals().t
    np.testing.assert_array_equal(t, np.arange(len(t)) * 1e-3)


@pytest.mark.slow
def test_mcap_check_accepts_the_log(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str, mcap_check: str | None
) -> None:
    """The independent checker (TypeScript @mcap/core and the official Foxglove schemas)."""
    if mcap_check is None:
        pytest.skip("WMR_MCAP_CHECK is not set (.ci/run sets it where node and npm are)")
    path = tmp_path / "run.mcap"
    record(path, synthetic_rows(3000), model_xml)
    proc = subprocess.run(["node", mcap_check, str(path)], capture_output=True,
                          text=True, timeout=300, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "mcap ok" in proc.stdout


# --- the layout --------------------------------------------------------------------------


def test_layout_references_logged_paths(
    tmp_path: Path, synthetic_rows: Rows, model_xml: str
) -> None:
    from wmr_mujoco.recording import layout_text, plot_paths, write_layout

    run = tmp_path / "run.mcap"
    record(run, synthetic_rows(20), model_xml)
    log = load(run)
    out = tmp_path / "wmr.json"
    write_layout(out)
    layout = json.loads(out.read_text())
    assert {"configById", "layout", "globalVariables"} <= set(layout)
    configs = layout["configById"]
    plots = [c for key, c in configs.items() if key.startswith("Plot!")]
    assert len(plots) == len(plot_paths()) == 10
    view_fields = {f.split("[")[0] for f in VIEW.fields} | set(VIEW.fields)
    for config in plots:
        paths = [*config["paths"], *([config["xAxisPath"]] if "xAxisPath" in config else [])]
        for series in paths:
            topic, _, field = series["value"].partition(".")
            if topic == VIEW_TOPIC:  # the display-rate channel the reader does not load
                assert field.removesuffix("[:]") in view_fields, series["value"]
                assert topic in log.topics
            else:
                assert field in log[topic], series["value"]
        for series in config["paths"]:
            assert series["timestampMethod"] == "headerStamp"  # simulation time, live too
    # Units in every title: a parenthesis naming a unit of the plotted signals.
    for config in configs.values():
        title = config["foxglovePanelTitle"]
        if config in plots:
            assert "(" in title and ")" in title, title
    assert "m/s^2" in configs["Plot!sliding"]["foxglovePanelTitle"]
    three_d = configs["3D!wmr"]
    assert three_d["followTf"] == "base_link"
    assert set(three_d["topics"]) <= set(log.topics)
    assert three_d["layers"] == {}  # the floor is in /scene, under the whole path
    # Frame-to-frame links subdued: no labels, thin, a translucent grey (#RRGGBBAA).
    links = three_d["scene"]["transforms"]
    assert links["showLabel"] is False and links["lineWidth"] < 1 and links["axisScale"] < 1
    assert len(links["lineColor"]) == 9 and int(links["lineColor"][7:], 16) < 0xFF
    # Every panel in the tree is configured and vice versa.
    leaves: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, str):
            leaves.append(node)
        else:
            assert isinstance(node, dict)
            walk(node["first"])
            walk(node["second"])

    walk(layout["layout"])
    assert sorted(leaves) == sorted(configs)
    with pytest.raises(FileExistsError):
        write_layout(out)
    # The file shipped in the package is this layout (regenerate it with `wmr layout`).
    shipped = Path(__file__).parents[2] / "wmr_mujoco" / "layouts" / "wmr.json"
    assert shipped.read_text(encoding="utf-8") == layout_text()


def test_the_docs_picture_is_of_the_current_layout() -> None:
    """docs/foxglove.png is taken by the Studio test with the layout whose hash and panels
    docs/foxglove.json records: a changed layout makes the picture stale, and this fails
    until `scripts/update_foxglove_picture.sh` takes it again."""
    import hashlib

    from wmr_mujoco.recording import layout_text

    docs = Path(__file__).parents[2] / "docs"
    picture = json.loads((docs / "foxglove.json").read_text())
    assert (docs / "foxglove.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    configs = json.loads(layout_text())["configById"]
    assert picture["panels"] == sorted(c["foxglovePanelTitle"] for c in configs.values()), (
        "docs/foxglove.png shows another layout: run scripts/update_foxglove_picture.sh"
    )
    assert picture["layout_sha256"] == hashlib.sha256(layout_text().encode()).hexdigest(), (
        "docs/foxglove.png shows another layout: run scripts/update_foxglove_picture.sh"
    )
