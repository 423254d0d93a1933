"""Property-based hostile input: the scenario schema, ``--set`` and
``--vary`` values, and byte-level fuzzing of the logs given to ``plot`` and ``recover``.

The property everywhere: whatever the input, the answer is a result or the project's own
one-line error (``ScenarioError`` / exit code 2) naming what was wrong, never another
exception (which the CLI would report as an internal error, exit code 3).
"""

from __future__ import annotations

import contextlib
import copy
import math
import random
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wmr_mujoco import config
from wmr_mujoco.cli import UserError, main
from wmr_mujoco.cli.commands import readable_log
from wmr_mujoco.cli.handler import one_line
from wmr_mujoco.config.schema import SCHEMA, flat_keys
from wmr_mujoco.sweep import plan as sweep_plan

BASE_NAME = "paper-nominal"
BASE_TABLE, _, _ = config.read_table(BASE_NAME)
KEYS = sorted(flat_keys(SCHEMA))
SECTIONS = ["robot", "controller", "controller.nominal", "controller.kinematic",
            "controller.torque", "reference", "disturbance", "sim", "sim.sensor",
            "output"]  # fmt: skip
EXTRA_KEYS = ["reference.radius", "reference.points", "reference.omega", "reference.amplitude",
              "disturbance.terms.0.kind", "disturbance.terms.0.amplitude",
              "disturbance.terms.0.n_terms", "controller.options.gain"]  # fmt: skip
ROOTS = {*SCHEMA, "scenario", "--set", "x"}  # "x": the unknown key the tests use

SLOW = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

scalars = st.one_of(
    st.booleans(),
    st.integers(),  # unbounded: TOML parsers give Python ints of any size
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e3, max_value=1e3),
    st.text(max_size=20),
    st.sampled_from(["asmc", "ball", "swivel", "circle", "waypoints", "noise", "auto", ""]),
    st.dates(),
    st.times(),
)
toml_values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)


def assert_names_a_key(exc: config.ScenarioError) -> None:
    """A refusal is one line that starts with the key (or file) it is about."""
    text = str(exc)
    assert "\n" not in text and len(text) < 1000, text
    head = text.split(":", 1)[0].split(" ", 1)[0]
    assert head.split(".", 1)[0].split("[", 1)[0] in ROOTS, text


def validated(table: dict[str, Any]) -> config.Scenario | None:
    try:
        scn = config.from_table(table, name="prop")
    except config.ScenarioError as exc:
        assert_names_a_key(exc)
        return None
    # What is accepted is clean: finite numbers, and it round-trips through TOML.
    for key in KEYS:
        node: Any = scn.table
        for part in key.split("."):
            node = node[part]
        for v in node if isinstance(node, list) else [node]:
            if isinstance(v, float):
                assert math.isfinite(v), (key, v)
    assert config.from_table(tomllib.loads(scn.to_toml()), name="prop") == scn
    return scn


@SLOW
@given(key=st.sampled_from(KEYS + SECTIONS + EXTRA_KEYS), value=toml_values)
def test_any_value_at_any_key_is_accepted_clean_or_refused_naming_a_key(key: str, value: Any):
    table = copy.deepcopy(BASE_TABLE)
    try:
        config.set_dotted(table, key, value)
    except config.ScenarioError as exc:
        assert_names_a_key(exc)
        return
    validated(table)


@SLOW
@given(table=st.dictionaries(st.sampled_from([*SCHEMA, "x"]), toml_values, max_size=4))
def test_any_table_is_accepted_clean_or_refused_naming_a_key(table: dict[str, Any]):
    validated(table)


@SLOW
@given(
    key=st.one_of(st.sampled_from(KEYS + SECTIONS + EXTRA_KEYS), st.text(max_size=30)),
    raw=st.one_of(
        st.text(max_size=40),
        st.from_regex(r"\A[\[\]{}0-9.,=a-z\"' +-]{0,30}\Z"),
        st.builds(str, toml_values),
    ),
)
def test_any_set_item_is_applied_or_refused_in_one_line(key: str, raw: str):
    try:
        config.load(BASE_NAME, [f"{key}={raw}"])
    except config.ScenarioError as exc:
        assert_one_line(exc)


def assert_one_line(exc: Exception) -> None:
    """What the CLI prints of ``exc``: one line, of bounded length, naming something."""
    line = one_line(str(exc))
    assert line.isprintable() and 10 < len(line) <= 2000, line


# ------------------------------------------------------------------ --vary
number_text = st.one_of(
    st.integers(-(10**6), 10**6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "", "x", "1_0", "0x10"]),
)
vary_specs = st.one_of(
    st.text(max_size=30),
    st.builds(
        lambda a, b, n: f"{a}:{b}:{n}",
        number_text,
        number_text,
        st.one_of(st.integers(-3, 12).map(str), number_text),
    ),
    st.lists(
        st.one_of(
            number_text,
            st.sampled_from(
                ["asmc", "smc", '"x"', "true", "[1, 2]", "{}", "1979-05-27", "07:32:00"]
            ),
        ),
        min_size=1,
        max_size=6,
    ).map(",".join),
    st.builds(
        lambda f, a, b: f"{f}({a},{b})",
        st.sampled_from(["uniform", "normal", "beta"]),
        number_text,
        number_text,
    ),
)


def most_runs(spec: str, samples: int | None) -> int:
    """The most runs ``spec`` can plan, read off its text: a grid ``A:B:N`` makes ``N``, a
    list at most one run per comma-separated item, a Monte-Carlo spec ``samples``."""
    n = spec.count(",") + 1
    parts = spec.split(":")
    if len(parts) == 3:
        with contextlib.suppress(ValueError):
            n = max(n, int(parts[2]))
    return n * max(samples or 1, 1)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    key=st.one_of(
        st.sampled_from([*KEYS, "reference.radius", "controller.options.x"]), st.text(max_size=15)
    ),
    spec=vary_specs,
    samples=st.one_of(st.none(), st.integers(-2, 8)),
    seed=st.integers(-2, 2**64),
)
def test_any_vary_spec_plans_or_is_refused_in_one_line(
    key: str, spec: str, samples: int | None, seed: int
):
    base = config.load(BASE_NAME)
    try:
        parsed = sweep_plan.parse_vary(f"{key}={spec}")
        plans = sweep_plan.plan_runs(base, [parsed], samples=samples, seed=seed)
    except config.ScenarioError as exc:
        assert_one_line(exc)
        return
    assert 1 <= len(plans) <= most_runs(spec, samples)
    for plan in plans:  # every planned run is a valid scenario
        base.with_overrides(plan.overrides)


@pytest.mark.parametrize("key", ["robot.m_c", "description", "controller.options.when"])
def test_a_vary_spec_of_dates_is_refused_in_one_line(key: str):
    base = config.load(BASE_NAME)
    with pytest.raises(config.ScenarioError, match=rf"--vary {key}=1979-05-27,1980-01-01: "):
        sweep_plan.plan_runs(base, [sweep_plan.parse_vary(f"{key}=1979-05-27,1980-01-01")],
                        samples=None, seed=0)  # fmt: skip


# ------------------------------------------------------------------ byte-level log fuzzing
@pytest.fixture(scope="module")
def small_log(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    out = tmp_path_factory.mktemp("small") / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "wmr_mujoco.cli", "run", "paper-disturbance", "--set",
         "sim.duration=0.3", "--no-plots", "--out", str(out)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return (out / "run.mcap").read_bytes()


mutations = st.lists(
    st.tuples(
        st.sampled_from(["flip", "cut", "insert", "zero", "swap"]),
        st.floats(0.0, 1.0, exclude_max=True),
        st.integers(0, 255),
    ),
    min_size=1,
    max_size=6,
)


def mutate(data: bytes, ops: list[tuple[str, float, int]]) -> bytes:
    b = bytearray(data)
    for op, where, k in ops:
        if not b:
            break
        i = int(where * len(b))
        if op == "flip":
            b[i] ^= 1 << (k % 8)
        elif op == "cut":
            del b[i:]
        elif op == "insert":
            b[i:i] = random.Random(k).randbytes(k + 1)
        elif op == "zero":
            b[i : i + k + 1] = bytes(len(b[i : i + k + 1]))
        else:  # swap two regions of k bytes
            j = (i * 7919 + k) % len(b)
            b[i : i + k], b[j : j + k] = b[j : j + k], b[i : i + k]
    return bytes(b)


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(ops=mutations)
def test_fuzzed_logs_are_read_or_refused_never_an_internal_error(
    small_log: bytes, ops: list[tuple[str, float, int]], capsys: pytest.CaptureFixture[str]
):
    with tempfile.TemporaryDirectory() as tmp:
        bad = Path(tmp) / "fuzzed.mcap"
        bad.write_bytes(mutate(small_log, ops))
        refusal = ""
        try:
            readable_log(str(bad))
        except UserError as exc:
            refusal = str(exc)
        assert "\n" not in refusal and refusal.startswith(str(bad) if refusal else ""), refusal
        accepted = not refusal
        # recover takes any MCAP-looking file: a result or a one-line refusal, never a crash.
        code = main(["recover", str(bad), "-o", str(Path(tmp) / "fixed.mcap")])
        assert code in (0, 2), capsys.readouterr().err
        if accepted:  # what the check lets through, plot must draw (or refuse), not crash
            code = main(["plot", str(bad), "--out", str(Path(tmp) / "plots")])
            assert code in (0, 2), capsys.readouterr().err
        capsys.readouterr()
