"""Fuzzing the classes of hostile input with hypothesis: crafted logs (metadata records,
channel encodings, schemas), study databases mutated row by row, and plugin controllers
that return or raise anything.

The property everywhere: the answer is a result, or the project's one-line refusal naming
the file or the plugin (exit code 2, or a run that failed with its reason), never another
exception (which the CLI would report as an internal error, exit code 3). The suite's
derandomized profile (tests/conftest.py) draws the same examples on every run.
"""

from __future__ import annotations

import math
import shutil
import sqlite3
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hostile_helpers import metadata_changes, rewrite_log
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tune_helpers import SMALL

from wmr_mujoco import config, runner
from wmr_mujoco.analysis.compare import logged_run
from wmr_mujoco.cli import UserError
from wmr_mujoco.cli.commands import readable_log
from wmr_mujoco.control import ControlOutput, GuardedController, PluginFailure
from wmr_mujoco.recording import LogError, load
from wmr_mujoco.sim import simulate
from wmr_mujoco.sweep.store import StoreError
from wmr_mujoco.sweep.tune import TuneOptions, inspect_study, make_study, run_tune

FUZZ = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


def one_line_about(exc: BaseException, what: str) -> None:
    text = str(exc)
    assert "\n" not in text and what in text, text


# --------------------------------------------------------------------------- crafted logs
@pytest.fixture(scope="module")
def small_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("small") / "run"
    runner.run(config.load("paper-disturbance", ["sim.duration=0.2"]), out)
    return out / "run.mcap"


RECORDS = ["scenario", "robot", "sim", "controller", "wmr.recording", "versions"]
junk = st.one_of(
    st.text(max_size=30),
    st.sampled_from(["nan", "inf", "-0", "1e999", "[]", "{}", "null", '{"name": 3}',
                     '[{"name": "t", "components": [], "topic": 5}]', "robot = 5", "[[[",
                     'description = 3', "0.3", '"0.3"', "\x00", "\udcff"[:0] + "\u202e"]),
)  # fmt: skip
changes = st.lists(
    st.tuples(
        st.sampled_from(RECORDS),
        st.sampled_from(["toml", "m_c", "d_m", "signals", "format", "name", "plant",
                         "control_dt", "b", "x-unknown"]),
        st.one_of(st.none(), junk),
    ),
    min_size=1,
    max_size=4,
)  # fmt: skip


@FUZZ
@given(changes=changes)
def test_crafted_metadata_is_read_or_refused_naming_the_log(small_log: Path, changes: Any):
    with tempfile.TemporaryDirectory() as tmp:
        bad = rewrite_log(small_log, Path(tmp) / "bad.mcap", metadata=metadata_changes(changes))
        for read in (load, logged_run, lambda p: readable_log(str(p))):
            try:
                read(bad)
            except (LogError, UserError) as exc:
                one_line_about(exc, str(bad))


@FUZZ
@given(
    encoding=st.sampled_from(["cdr", "json", "protobuf", "", "ros1msg", "cbor"]),
    schema=st.one_of(st.none(), st.binary(max_size=40)),
    topic=st.sampled_from(["/wmr/step", "/tf", "/scene"]),
)
def test_crafted_channels_and_schemas_are_read_or_refused_naming_the_log(
    small_log: Path, encoding: str, schema: bytes | None, topic: str
):
    with tempfile.TemporaryDirectory() as tmp:
        bad = rewrite_log(small_log, Path(tmp) / "bad.mcap", encoding={topic: encoding},
                          schema_data={} if schema is None else {topic: schema})  # fmt: skip
        try:
            log = load(bad)
        except LogError as exc:
            one_line_about(exc, str(bad))
            assert topic == "/wmr/step" and encoding != "cdr"  # refused only for that
        else:
            assert len(log.rows) == 200  # every step, whatever the other channels say


# --------------------------------------------------------------------------- study databases
@pytest.fixture(scope="module")
def finished_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("fuzz_study") / "s"
    opts = _opts(out)
    assert run_tune(opts).exit_code == 0
    return out, make_study(opts).definition()


def _opts(out: Path, **kw: Any) -> TuneOptions:
    return TuneOptions(**{**SMALL, "out": out, "executor": "inline", "report": False,
                          "trials": 3, "batch": 3, **kw})  # fmt: skip


TABLES = {
    "studies": ["study_name"],
    "study_user_attributes": ["key", "value_json"],
    "trial_user_attributes": ["key", "value_json"],
    "trials": ["state", "number"],
    "trial_values": ["value"],
    "trial_params": ["param_name", "param_value"],
    "version_info": ["schema_version"],
}
value = st.one_of(
    st.none(),
    st.integers(-3, 3),
    st.floats(allow_nan=True),
    st.text(max_size=12),
    st.sampled_from(
        [
            '"x"',
            "[]",
            "{}",
            '{"a": 1}',
            "[1, 2]",
            "COMPLETE",
            "FAIL",
            "RUNNING",
            "worst",
            "run_ids",
            "definition",
            "wmr-tune",
        ]
    ),
)
mutation = st.one_of(
    st.tuples(st.just("delete"), st.sampled_from(sorted(TABLES)), st.just(""), st.none()),
    st.tuples(st.just("drop"), st.sampled_from(sorted(TABLES)), st.just(""), st.none()),
    st.sampled_from(sorted(TABLES)).flatmap(
        lambda t: st.tuples(st.just("update"), st.just(t), st.sampled_from(TABLES[t]), value)
    ),
)


def _mutate(db: Path, mutations: list[tuple[str, str, str, Any]]) -> None:
    conn = sqlite3.connect(db)
    try:
        for how, table, column, v in mutations:
            try:
                if how == "delete":
                    conn.execute(f"DELETE FROM {table} WHERE rowid = (SELECT min(rowid) FROM "
                                 f"{table})")  # fmt: skip
                elif how == "drop":
                    conn.execute(f"DROP TABLE {table}")
                else:
                    conn.execute(f"UPDATE {table} SET {column} = ? WHERE rowid = (SELECT "
                                 f"min(rowid) FROM {table})", (v,))  # fmt: skip
            except sqlite3.Error:
                pass  # a constraint of the schema, a table dropped already: not a mutation
        conn.commit()
    finally:
        conn.close()


@FUZZ
@given(mutations=st.lists(mutation, min_size=1, max_size=3))
def test_a_mutated_study_db_resumes_or_is_refused_untouched(
    finished_study: tuple[Path, dict[str, Any]], mutations: Any
):
    src, definition = finished_study
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "s"
        shutil.copytree(src, out)
        _mutate(out / "study.db", mutations)
        before = (out / "study.db").read_bytes()
        try:
            inspect_study(out / "study.db", definition)
        except StoreError as exc:
            one_line_about(exc, str(out / "study.db"))
            assert (out / "study.db").read_bytes() == before
            return
        try:  # accepted: the whole resume reads it back and ends as a study does
            outcome = run_tune(_opts(out, resume=True))
        except StoreError as exc:  # what only Optuna or the trials' reading found
            one_line_about(exc, str(out / "study.db"))
            return
        assert outcome.exit_code in (0, 1)


# --------------------------------------------------------------------------- plugin behaviours
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10))
field_value = st.one_of(
    numbers,
    st.lists(numbers, max_size=4),
    st.tuples(numbers, numbers),
    st.text(max_size=3),
    st.none(),
    st.booleans(),
)
outputs = st.one_of(
    st.none(),
    numbers,
    st.text(max_size=5),
    st.lists(numbers, max_size=12),
    st.builds(lambda vals: ControlOutput(*vals), st.lists(field_value, min_size=10, max_size=10)),
    st.builds(
        lambda tau, e: ControlOutput(
            tau, tau, (0.0, 0.0), (0.0, 0.0), e, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), 0.0, (0.0, 0.0)
        ),
        st.tuples(numbers, numbers),
        st.tuples(numbers, numbers, numbers),
    ),
)
exceptions = st.sampled_from([RuntimeError("x"), ValueError(), SystemExit(0), SystemExit("bye"),
                              MemoryError(), RecursionError(), ZeroDivisionError(),
                              GeneratorExit()])  # fmt: skip


class Scripted:
    """A plugin that behaves well until ``at``, then returns ``output`` or raises ``exc``."""

    name = "scripted"

    def __init__(self, at: int, output: Any, exc: BaseException | None) -> None:
        self.at, self.output, self.exc = at, output, exc

    def reset(self, dt: float) -> None:
        self.k = 0

    def compute(self, t: float, pose: Any, v: Any, ref: Any) -> Any:
        k, self.k = self.k, self.k + 1
        if k == self.at:
            if self.exc is not None:
                raise self.exc
            return self.output
        z = (0.0, 0.0)
        return ControlOutput(z, z, z, z, (0.0, 0.0, 0.0), z, z, z, 0.0, z)

    def adaptive_state(self) -> dict[str, Any]:
        return {}


def _clean(out: ControlOutput) -> bool:
    """A checked output: floats of the right counts, the torque and errors finite."""
    pairs = ("tau", "tau_eq", "tau_fb", "tau_comp", "v_star", "v_star_dot", "s", "tau_d_hat")
    return (
        all(len(getattr(out, f)) == 2 for f in pairs)
        and len(out.e) == 3
        and all(type(x) is float for f in (*pairs, "e") for x in getattr(out, f))
        and type(out.d_hat) is float
        and all(math.isfinite(x) for x in (*out.tau, *out.e))
    )


@FUZZ
@given(output=outputs, exc=st.one_of(st.none(), exceptions), at=st.integers(0, 30))
def test_whatever_a_plugin_does_the_run_ends_as_a_result(output: Any, exc: Any, at: int):
    guarded = GuardedController(Scripted(at, output, exc), "scripted")
    scn = config.load("paper-nominal", ["sim.duration=0.05", "sim.plant=analytic"])
    parts = runner.build(scn)
    result = simulate(parts.plant, guarded, parts.reference, parts.disturbance, scn.sim)
    failure = result.summary.plugin_failure
    if failure is None:  # what it returned was an output after all: the loop judges it
        assert result.steps == 50 or (result.diverged and result.divergence_reason)
        return
    assert failure.startswith(f"controller plugin 'scripted' failed at control step {at} ")
    assert result.steps == at and result.diverged and result.divergence_reason == failure
    assert result.signals is not None and len(result.signals.rows) == at


@FUZZ
@given(output=outputs)
def test_the_guard_passes_only_clean_outputs(output: Any):
    guarded = GuardedController(Scripted(0, output, None), "scripted")
    guarded.reset(1e-3)
    try:
        out = guarded.compute(0.0, (0.0, 0.0, 0.0), (0.0, 0.0), None)
    except PluginFailure as exc:
        failure = exc
    else:
        assert _clean(out)
        return
    assert (failure.plugin, failure.step, failure.t) == ("scripted", 0, 0.0)
    one_line_about(failure, "controller plugin 'scripted' failed at control step 0")


def test_a_plugins_keyboard_interrupt_is_the_users():
    guarded = GuardedController(Scripted(0, None, KeyboardInterrupt()), "scripted")
    guarded.reset(1e-3)
    with pytest.raises(KeyboardInterrupt):
        guarded.compute(0.0, (0.0, 0.0, 0.0), (0.0, 0.0), None)
