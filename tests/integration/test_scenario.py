"""Scenario files and `wmr run`: parsing, overrides, bundled scenarios, bad input."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wmr_mujoco import config, runner
from wmr_mujoco.cli import main
from wmr_mujoco.config import ScenarioError

BUNDLED = config.bundled_names()
SUMMARY_KEYS = {
    "scenario", "plant", "duration_s", "diverged", "divergence_reason",
    "position_error_rms_m", "position_error_rms_last10s_m", "heading_error_rms_last10s_rad",
    "velocity_error_rms", "tau_d_hat_error_rms_last10s_Nm", "d_hat_final_m",
    "torque_peak_Nm", "chattering_index", "wall_time_s", "real_time_factor",
}  # fmt: skip


def test_required_bundled_scenarios_ship():
    for name in ("paper-disturbance", "paper-uncertain", "paper-nominal", "circle",
                 "figure-eight", "collision"):  # fmt: skip
        assert name in BUNDLED
    assert all(config.describe_bundled()[n] for n in BUNDLED)  # one line each


def test_paper_cases_as_the_paper_states():
    i = config.load("paper-disturbance")
    assert i.robot.m_c == 30.0 and i.robot.I_c == 15.625
    ii = config.load("paper-uncertain")
    assert (ii.robot.m_c, ii.robot.I_c) == (45.0, 25.625)
    assert (ii.controller.nominal.m_c, ii.controller.nominal.I_c) == (30.0, 15.625)
    dist = runner.build_disturbance(i)
    for t in (0.0, 0.3, 1.7):
        assert dist(t) == pytest.approx((10 * math.sin(3 * t), 10 * math.cos(3 * t)))
    assert runner.build_disturbance(config.load("paper-nominal"))(1.0) == (0.0, 0.0)
    # The initial conditions the paper leaves open (docs/modelling.md#initial-conditions).
    assert i.sim.pose0 == (0.0, 0.0, 0.0) and i.sim.v0 == (0.0, 0.0)
    assert i.controller.kinematic.d_hat0 == 0.0 and i.controller.torque.tau_d_hat0 == (0.0, 0.0)
    assert i.sim.dt == 1e-3 and i.sim.control_dt == 1e-3
    # The paper's gains.
    assert i.controller.kinematic.k1 == 0.1 and i.controller.kinematic.k2 == 0.1
    assert i.controller.torque.lam == (25.0, 25.0)
    assert i.controller.torque.K == (0.09, 0.09) and i.controller.torque.K_d == (2.0, 2.0)


def test_set_overrides_any_key_with_typed_values():
    scn = config.load(
        "paper-disturbance",
        ["robot.m_c=45", "sim.duration=20", "controller.type=smc",
         "controller.torque.K=[0.2, 0.3]", "controller.torque.lam=10",
         "disturbance.terms.0.amplitude=[5.0, 5.0]", "output.plots=false",
         "reference.kind=circle", "reference.radius=2.0"],
    )  # fmt: skip
    assert scn.robot.m_c == 45.0 and isinstance(scn.robot.m_c, float)
    assert scn.sim.duration == 20.0
    assert scn.controller.type == "smc"
    assert scn.controller.torque.K == (0.2, 0.3)
    assert scn.controller.torque.lam == (10.0, 10.0)  # a scalar broadcasts to both channels
    assert scn.disturbance_terms[0]["amplitude"] == [5.0, 5.0]
    assert scn.output.plots is False
    assert scn.reference.kind == "circle" and scn.reference.options == {"radius": 2.0}
    # Plant and nominal model stay separate keys.
    assert scn.controller.nominal.m_c == 30.0


def test_resolved_toml_round_trips():
    scn = config.load("paper-uncertain", ["sim.seed=3"])
    again = config.from_table(__import__("tomllib").loads(scn.to_toml()), name=scn.name)
    assert again == scn


@pytest.mark.parametrize(
    ("sets", "message"),
    [
        (["robot.m_cc=3"], "robot.m_cc: unknown key; did you mean 'robot.m_c'"),
        (["sim.durration=3"], "did you mean 'sim.duration'"),
        (["robot.m_c=heavy"], "robot.m_c: expected a number"),
        (["robot.m_c=-1"], "robot.m_c: must be > 0"),
        (["robot.r=0"], "robot.r: must be > 0"),
        (["robot.d=-0.1"], "robot.d: must be >= 0"),
        (["robot.m_c=nan"], "robot.m_c: expected a finite number"),
        (["robot.I_c=inf"], "robot.I_c: expected a finite number"),
        (["sim.control_dt=0.0015"], "sim.control_dt"),
        (["sim.duration=0.0005"], "sim.duration"),
        (["controller.model=exact"], "controller.model: expected one of"),
        (
            ["controller.torque.K=[1, 2, 3]"],
            "controller.torque.K: expected a number or a list of 2",
        ),
        (["controller.kinematic.d_hat_law=printd"], "did you mean 'printed'"),
        (["sim.seed=1.5"], "sim.seed: expected an integer"),
        (["output.plots=3"], "output.plots: expected true or false"),
        (["reference.radius=2"], "reference.radius: unknown key"),
        (["disturbance.terms.0.amplitud=1"], "disturbance.terms.0.amplitud: unknown key"),
        (["disturbance.terms.3.amplitude=1"], "disturbance.terms.3"),
        (["sim.sensor.delay=0.0005"], "sim.sensor.delay"),
        (["robot=3"], "robot: expected a table"),
        (["robot.I_w=0.01"], "robot.I_w: a rigid wheel needs I_w <= 2 I_m"),
        (["robot.m_c=[1,"], "cannot parse value"),
        # Section-level values: a scalar where a table is expected.
        (["reference=5"], "reference: expected a table (section), got 5"),
        (['reference="abc"'], "reference: expected a table (section)"),
        (["reference=false"], "reference: expected a table (section), got False"),
        (["disturbance=0"], "disturbance: expected a table (section), got 0"),
        (["sim.sensor=1"], "sim.sensor: expected a table (section)"),
        (["disturbance.terms.0.omega=true"], "disturbance.terms.0.omega: expected a list of 2"),
        (["reference.kind=circle", "reference.radius=true"], "reference.radius: expected a number"),
        # Bounds: rates, ports, steps, seeds, counts, nesting.
        (["output.scene_rate_hz=1e-300"], "output.scene_rate_hz: must be >= 0.01"),
        (["output.display_rate_hz=1e9"], "output.display_rate_hz: must be <= 10000"),
        (["output.live_port=70000"], "output.live_port: must be <= 65535"),
        (["output.live_port=-1"], "output.live_port: must be >= 0"),
        (["sim.dt=1e-300"], "sim.dt: must be >= 1e-06"),
        (["sim.seed=" + "9" * 400], "sim.seed: must be <= 9223372036854775807"),
        (["robot.m_c=1" + "0" * 400], "robot.m_c: expected a finite number"),
        (["sim.sensor.delay=60"], "sim.sensor.delay: 60.0 s must be shorter than sim.duration"),
        (["disturbance.terms=[{kind='noise', n_terms=1000000000}]"], "n_terms: must be <= 4096"),
        (["controller.options={a=" + "{a=" * 40 + "1" + "}" * 40 + "}"], "nested more than 32"),
        (["robot." + "x." * 40 + "y=1"], "more than 32 parts"),
        # Memory: estimated before anything is built, naming the key and the flag.
        (["sim.duration=1e9"], "sim.duration: 1000000000.0 s is 1e+12 control steps"),
        (["sim.duration=1e9"], "more than the limit"),
        (["reference.omega=1e-300"], "reference: the reference robot's heading table needs"),
        # Physical plausibility of the plant, with the MJCF builder's geometry.
        (["robot.r=1e-9"], "robot.r: 1e-09 is outside the plausible range [0.01, 2]"),
        (["robot.b=1e-9"], "robot.b: 1e-09 is outside the plausible range [0.04, 5]"),
        (["robot.d=1e-9"], "robot.d: 1e-09 m is below 0.001 m; use d = 0"),
        (["robot.caster=swivel", "robot.m_c=0.3"], "robot.m_c: m_c = 0.3 kg is too small"),
        (["robot.caster=swivel", "robot.I_c=0.001"], "robot.I_c: I_c = 0.001 kg m^2 is too small"),
        (["robot.I_w=0.0049", "robot.I_m=0.0025", "robot.m_w=0.1"], "exceeds m_w r^2"),
        (
            ["robot.caster=swivel", "robot.r=1.5", "robot.b=0.5", "robot.d=0.3"],
            "is outside the support polygon",
        ),
        (["controller.model=printed", "controller.nominal.d=3"], "'printed' model's inertia"),
        (["sim.analytic_model=printed", "robot.d=3"], "sim.analytic_model: the 'printed'"),
        (["controller.nominal.r=1e-6"], "controller.nominal.r: 1e-06 is outside"),
    ],
)
def test_bad_values_are_rejected_naming_the_key(sets, message):
    with pytest.raises(ScenarioError, match=None) as info:
        config.load("paper-disturbance", sets)
    assert message in str(info.value), str(info.value)


def test_malformed_toml_names_file_and_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nm_c = 30\nI_c = = 3\n")
    with pytest.raises(ScenarioError) as info:
        config.load(str(bad))
    assert str(bad) in str(info.value) and "line 3" in str(info.value)


def test_unknown_scenario_and_missing_file():
    with pytest.raises(ScenarioError, match="did you mean 'paper-nominal'"):
        config.load("paper-nomnal")
    with pytest.raises(ScenarioError, match="file not found"):
        config.load("does/not/exist.toml")


def test_user_file_scenario(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('description = "mine"\n[robot]\nm_c = 40.0\n[sim]\nduration = 2.0\n')
    scn = config.load(str(f))
    assert scn.name == "mine" and scn.robot.m_c == 40.0 and scn.sim.duration == 2.0


# ---------------------------------------------------------------- the CLI
def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONWARNINGS": "error::DeprecationWarning"}
    return subprocess.run(
        [sys.executable, "-m", "wmr_mujoco.cli", *args],
        capture_output=True, text=True, cwd=cwd, env=env, timeout=300, check=False,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run", "paper-disturbance", "--set", "robot.m_cc=3"], "robot.m_cc"),
        (["run", "paper-disturbance", "--set", "robot.m_c=-3"], "robot.m_c"),
        (["run", "paper-disturbance", "--set", "robot.m_c=nan"], "robot.m_c"),
        (["run", "paper-disturbance", "--set", "sim.control_dt=0.0015"], "sim.control_dt"),
        (["run", "nope-scenario"], "nope-scenario"),
        (["run", "missing.toml"], "missing.toml"),
        (["run", "paper-disturbance", "--set", "novalue"], "novalue"),
    ],
)
def test_cli_bad_input_exit_2_one_line_no_traceback(args, needle, tmp_path):
    proc = run_cli(*args, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()  # nothing ran


def test_cli_malformed_toml(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[sim\nduration = 3\n")
    proc = run_cli("run", str(bad), cwd=tmp_path)
    assert proc.returncode == 2 and str(bad) in proc.stderr and "line 1" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_cli_run_writes_summary_and_never_overwrites(tmp_path):
    args = ["run", "paper-disturbance", "--set", "sim.duration=2", "--no-plots",
            "--set", "output.log=false"]  # fmt: skip
    first = run_cli(*args, cwd=tmp_path)
    second = run_cli(*args, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert second.returncode == 0, second.stderr
    runs = sorted((tmp_path / "runs").iterdir())
    assert [r.name for r in runs] == [
        "paper-disturbance-mujoco-001",
        "paper-disturbance-mujoco-002",
    ]
    summary = json.loads((runs[0] / "summary.json").read_text())
    assert set(summary) >= SUMMARY_KEYS
    assert summary["diverged"] is False and summary["duration_s"] == pytest.approx(2.0)
    assert "position error RMS" in first.stdout  # the summary table
    # --out refuses a non-empty folder
    again = run_cli(*args, "--out", str(runs[0]), cwd=tmp_path)
    assert again.returncode == 2 and "not empty" in again.stderr


def test_cli_scenarios_lists_and_shows():
    proc = run_cli("scenarios")
    assert proc.returncode == 0
    for name in BUNDLED:
        assert name in proc.stdout
    assert "asmc" in proc.stdout
    show = run_cli("scenarios", "--show", "paper-uncertain")
    assert show.returncode == 0
    table = __import__("tomllib").loads(show.stdout)
    assert table["robot"]["m_c"] == 45.0 and table["controller"]["nominal"]["m_c"] == 30.0


@pytest.mark.parametrize("name", BUNDLED)
@pytest.mark.parametrize("plant", ["mujoco", "analytic"])
def test_every_bundled_scenario_runs_briefly_with_a_complete_finite_summary(name, plant):
    scn = config.load(name, ["sim.duration=3"])
    outcome = runner.run(scn, plant=plant)
    s = outcome.summary.as_json()
    assert set(s) >= SUMMARY_KEYS
    assert s["diverged"] is False
    for key in SUMMARY_KEYS - {"scenario", "plant", "divergence_reason", "diverged"}:
        value = s[key]
        flat = list(value.values()) if isinstance(value, dict) else (
            value if isinstance(value, list) else [value])  # fmt: skip
        assert all(isinstance(v, float) and math.isfinite(v) for v in flat), (key, value)


def test_python_api_main_returns_exit_code(tmp_path, capsys):
    code = main(
        ["run", "paper-nominal", "--plant", "analytic", "--set", "sim.duration=1",
         "--no-plots", "--set", "output.log=false", "--out", str(tmp_path / "o")]
    )  # fmt: skip
    assert code == 0
    assert "paper-nominal" in capsys.readouterr().out


@pytest.mark.parametrize("name", BUNDLED)
def test_every_bundled_scenario_is_deterministic(name):
    """The same scenario and seed give bit-identical signals (MuJoCo plant, 1 s)."""
    scn = config.load(name, ["sim.duration=1", "sim.seed=11"])
    a, b = runner.run(scn).result, runner.run(scn).result
    for key in a.signals:
        assert np.array_equal(a.signals[key], b.signals[key]), key


def test_too_many_waypoints_refused_before_the_spline_is_built():
    points = "[" + ",".join(f"[{i}, {i % 7}]" for i in range(2001)) + "]"
    with pytest.raises(ScenarioError, match=r"reference.points: 2001 points; at most 2000"):
        config.load("waypoints", [f"reference.points={points}"])


def test_deeply_nested_or_huge_scenario_files_are_refused(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ScenarioError, match=r"deep.toml: tables and lists nested more than 32"):
        config.load(str(deep))
    deep_ok_parser = tmp_path / "deep40.toml"  # parsed fine, then refused by the walk
    deep_ok_parser.write_text("[controller.options]\na = " + "[" * 40 + "]" * 40 + "\n")
    with pytest.raises(ScenarioError, match=r"controller.options.a(\[0\])+: tables and lists"):
        config.load(str(deep_ok_parser))
    huge = tmp_path / "huge.toml"
    huge.write_text("# " + "x" * (5 * 1024 * 1024) + "\n")
    with pytest.raises(ScenarioError, match=r"huge.toml: 5 MiB; a scenario file may hold at most"):
        config.load(str(huge))
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ScenarioError, match=r"binary.toml: cannot read"):
        config.load(str(binary))


def test_memory_limit_is_a_setting_and_survives_overrides():
    small = config.Limits(max_memory_bytes=400 * 1024**2)
    with pytest.raises(ScenarioError, match=r"more than the limit 400 MiB"):
        config.load("paper-disturbance", ["sim.duration=600"], limits=small)
    scn = config.load("paper-disturbance", ["sim.duration=10"], limits=small)
    with pytest.raises(ScenarioError, match=r"sim.duration: 600.0 s is 6e\+05 control steps"):
        scn.with_overrides({"sim.duration": 600.0})
    # Without figures the log is not read back: a longer run fits the same limit.
    config.load("paper-disturbance", ["sim.duration=150", "output.plots=false"], limits=small)
