"""Hostile scenarios and options, round two: values checked against each other (an effect
the plant cannot show, values that cannot act), messages that name only what the user
typed, a byte-order mark, and ``wmr stress`` refusing before it runs.

In-process through the real command line (``wmr_mujoco.cli.main``) where nothing runs, a
real ``wmr stress`` where its batches do.
"""

from __future__ import annotations

import json
import sqlite3
import subprocess
from pathlib import Path

import pytest
from hostile_helpers import WMR

from wmr_mujoco import cli, config


def refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err.strip()


# --------------------------------------------------------------------------- checked together
@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["run", "slope", "--plant", "analytic"],
         "wmr run: error: ground.slope: the analytic plant cannot show it (its ground is flat "
         "and grips: no slope, relief, terrain, obstacles or friction regions); use sim.plant "
         "= mujoco, or leave the ground plain"),
        (["run", "ice-patch", "--set", "sim.plant=analytic"],
         "wmr run: error: ground.regions: the analytic plant cannot show it"),
        (["run", "rough-terrain", "--plant", "analytic"],
         "wmr run: error: ground.terrain.amplitude: the analytic plant cannot show it"),
        (["batch", "bumps", "--vary", "sim.plant=mujoco,analytic"],
         "wmr batch: error: --vary sim.plant=mujoco,analytic: ground.steps: the analytic plant "
         "cannot show it"),
        (["run", "paper-nominal", "--set", "payload.release=10"],
         "wmr run: error: payload.release: 10.0 s, but payload.mass = 0: there is no payload "
         "to release (set payload.mass, or leave payload.release at 0)"),
        (["run", "payload-drop", "--set", "sim.duration=5"],
         "wmr run: error: payload.release: 30.0 s is not before the end of the run "
         "(sim.duration = 5.0 s): the release would never happen"),
        (["batch", "payload-drop", "--vary", "robot.m_c=20,30", "--set", "sim.duration=10"],
         "wmr batch: error: payload.release: 30.0 s is not before the end of the run"),
        (["run", "paper-nominal", "--set",
          'disturbance.terms=[{kind = "noise", bandwidth = 900.0}]'],
         "wmr run: error: disturbance.terms.0.bandwidth: 900.0 Hz is above the Nyquist rate "
         "1 / (2 sim.dt) = 500 Hz of the physics step that applies tau_d"),
        (["batch", "paper-nominal", "--vary", "controller.torque.K=0.1,0.2", "--vary",
          "controller.torque.K.0=0.1,0.3"],
         "wmr batch: error: --vary controller.torque.K=0.1,0.2: controller.torque.K lies in "
         "or holds controller.torque.K.0, also varied"),
    ],
)  # fmt: skip
def test_values_that_clash_or_cannot_act_are_refused(
    argv: list[str], line: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    assert refused([*argv, "--out", str(tmp_path / "o")], capsys).startswith(line)
    assert not (tmp_path / "o").exists()


def test_a_shortened_scenario_still_validates_for_a_look_at_its_first_seconds():
    """The release after the end is refused by the commands that run a scenario as given,
    not by the validation: the tests and the fingerprints look at a scenario's first
    seconds, and the payload stays on throughout."""
    scn = config.load("payload-drop", ["sim.duration=5"])
    assert scn.physics.payload is not None and scn.physics.payload.release == 30.0
    assert config.after_the_end(scn.physics.payload, scn.sim.duration) is not None
    assert config.after_the_end(scn.physics.payload, 60.0) is None


# --------------------------------------------------------------------------- messages
@pytest.mark.parametrize("command", ["batch", "tune"])
def test_commands_without_max_memory_do_not_name_it(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    extra = ["--vary", "robot.m_c=20,30"] if command == "batch" else [
        "--param", "controller.torque.K=uniform(0.05,0.2)"]  # fmt: skip
    err = refused([command, "paper-disturbance", *extra, "--set", "sim.duration=1e9", "--out",
                   str(tmp_path / "o")], capsys)  # fmt: skip
    assert "more than the limit" in err and "(the physical memory of this machine)" in err
    assert "--max-memory" not in err


def test_run_names_max_memory_which_it_has(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    err = refused(["run", "paper-disturbance", "--set", "sim.duration=1e9"], capsys)
    assert err.endswith("(raise it with --max-memory GIB)")


def test_a_byte_order_mark_is_not_an_invalid_statement(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    scenario = tmp_path / "bom.toml"
    scenario.write_text("\ufeff" + 'description = "saved by an editor that writes a BOM"\n'
                        "[sim]\nduration = 0.2\n", encoding="utf-8")  # fmt: skip
    assert cli.main(["scenarios", "--show", str(scenario)]) == 0
    assert "# bom: saved by an editor that writes a BOM" in capsys.readouterr().out
    study = tmp_path / "study.toml"
    study.write_text("\ufeff" + f'[study]\nscenario = "{scenario}"\nbatch = 0\n', encoding="utf-8")
    err = refused(["tune", str(study), "--out", str(tmp_path / "o")], capsys)
    assert err == "wmr tune: error: --batch 0: must be >= 1"  # read as a study, BOM and all


# --------------------------------------------------------------------------- stress
@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["--effects", "friction,friction"],
         "wmr stress: error: --effects friction,friction: friction is named twice"),
        (["--controllers", "asmc,asmc"],
         "wmr stress: error: --controllers asmc,asmc: asmc is named twice"),
        (["--max-runs", "10"],
         "wmr stress: error: a stress run of up to 220 runs (6 effects x 4 controllers x their "
         "severities and 3 bisection runs), more than the limit of 10 runs of a stress run "
         "(raise it with --max-runs N)"),
        (["--effects", "payload", "--set", "payload.mass=5"],
         "wmr stress: error: --set payload.mass: the payload effect sets payload itself; drop "
         "the --set, or the effect (--effects)"),
        (["--effects", "slope", "--set", "sim.dt=0.0003"],
         "wmr stress: error: sim.control_dt"),
    ],
)  # fmt: skip
def test_stress_refuses_before_it_runs_naming_what_was_typed(
    argv: list[str], line: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    err = refused(["stress", *argv, "--duration", "2", "--out", str(tmp_path / "o")], capsys)
    assert err.startswith(line), err
    assert "--vary" not in err
    assert not (tmp_path / "o").exists()


def stress(*args: str) -> subprocess.CompletedProcess[str]:
    """A real ``wmr stress`` of one controller on one worker."""
    return subprocess.run([*WMR, "stress", *args, "--controllers", "asmc", "--workers", "1"],
                          capture_output=True, text=True, timeout=600, check=False)  # fmt: skip


def test_stress_names_the_scenarios_own_effect_that_it_replaces(tmp_path: Path):
    out = tmp_path / "s"
    proc = stress("ice-patch", "--effects", "friction", "--duration", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    note = next(line for line in proc.stderr.splitlines() if "note:" in line)
    assert note.startswith(
        "wmr stress: note: friction: the effect replaces the scenario's own ground.regions = "
    ), note
    patch = config.load("ice-patch").table["ground"]["regions"][0]["friction"]
    assert f'"friction": {patch!r}' in note  # the scenario's own ice patch
    assert "Note: friction: the effect replaces" in (out / "STRESS.md").read_text()
    report = json.loads((out / "stress.json").read_text())
    assert report["effects"]["friction"]["replaces"].startswith("friction: the effect replaces")


def test_the_payload_effect_starts_from_no_payload_and_releases_within_the_run(tmp_path: Path):
    out = tmp_path / "s"
    proc = stress("--effects", "payload", "--duration", "6", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    with sqlite3.connect(out / "payload" / "results.sqlite") as db:
        tables = [json.loads(r[0]) for r in db.execute("SELECT payload FROM runs ORDER BY idx")]
    db.close()
    assert tables[0] == {"mass": 0.0}  # the mildest: no payload, and no release of it
    # 10 s before the end of a long run; at half a run of 20 s or less
    assert all(t["release"] == pytest.approx(3.0) for t in tables[1:])
    cells = json.loads((out / "stress.json").read_text())["effects"]["payload"]["runs"]["asmc"]
    assert [c["severity"] for c in cells] == [0.0, 10.0, 20.0, 40.0, 60.0, 80.0]
    assert all(c["status"] != "missing" for c in cells)
