"""Third-party controllers through the entry-point group ``wmr_mujoco.controllers``.

A tiny plugin distribution is written, really installed with pip (into a target folder),
and chosen by name from `wmr run` in a fresh interpreter that has that folder on its path.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hostile_helpers import pip_install

PLUGIN = '''
"""A proportional baseline: the built-in kinematic loop and a plain P torque law."""
from wmr_mujoco.control import (
    AdaptiveKinematicController,
    ControlOutput,
    ControllerSpec,
    KinematicGains,
)


class TinyController:
    name = "tiny"

    def __init__(self, spec: ControllerSpec) -> None:
        self.gain = float(spec.options.get("gain", 30.0))
        self.kin = AdaptiveKinematicController(law="fixed", d_hat0=spec.nominal.d)

    def reset(self, dt):
        self.dt = dt
        self.kin.reset()
        self.calls = 0

    def compute(self, t, pose, v, ref):
        self.calls += 1
        cmd = self.kin.command(pose, v, tuple(ref.q), tuple(ref.v), tuple(ref.v_dot))
        eu, ew = cmd.v_star[0] - v[0], cmd.v_star[1] - v[1]
        f, n = self.gain * eu, self.gain * ew
        tau = (f + n, f - n)
        z = (0.0, 0.0)
        return ControlOutput(tau, tau, z, z, cmd.e, cmd.v_star, cmd.v_star_dot, z, cmd.d_hat, z)

    def adaptive_state(self):
        return {"calls": self.calls}


def make(spec):
    return TinyController(spec)
'''

PYPROJECT = """
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "wmr-tiny-plugin"
version = "0.0.1"

[project.entry-points."wmr_mujoco.controllers"]
tiny = "wmr_tiny_plugin:make"

[tool.setuptools]
py-modules = ["wmr_tiny_plugin"]
"""


@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    src = tmp_path_factory.mktemp("plugin_src")
    (src / "pyproject.toml").write_text(PYPROJECT)
    (src / "wmr_tiny_plugin.py").write_text(textwrap.dedent(PLUGIN))
    target = pip_install(src, tmp_path_factory.mktemp("plugin_site"))
    assert list(target.glob("wmr_tiny_plugin-*.dist-info"))
    return target


def test_plugin_is_listed_and_runs_by_name(plugin_site: Path, tmp_path: Path):
    env = {**os.environ, "PYTHONPATH": str(plugin_site)}
    listed = subprocess.run(
        [sys.executable, "-m", "wmr_mujoco.cli", "scenarios"],
        capture_output=True, text=True, env=env, timeout=120, check=False,
    )  # fmt: skip
    assert listed.returncode == 0 and "tiny" in listed.stdout
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "wmr_mujoco.cli", "run", "paper-nominal",
         "--set", "controller.type=tiny", "--set", "controller.options={gain = 40.0}",
         "--set", "sim.duration=10", "--no-plots", "--set", "output.log=false",
         "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] is False
    # The plugin really drove the robot: its torques, not the default controller's.
    assert summary["chattering_index"][0] > 0
    assert summary["tau_d_hat_error_rms_last10s_Nm"] == [0.0, 0.0]  # it has no estimator


def test_without_the_plugin_the_name_is_unknown(tmp_path: Path):
    proc = subprocess.run(
        [sys.executable, "-m", "wmr_mujoco.cli", "run", "paper-nominal",
         "--set", "controller.type=tiny", "--out", str(tmp_path / "x")],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "controller.type" in proc.stderr and "tiny" in proc.stderr


# --------------------------------------------------------------------------- compiled
EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "compiled_plugin"

COMPILED_CHECK = """
import numpy as np
from wmr_mujoco import config, runner
from wmr_mujoco.control import StepController, make_controller
from wmr_mujoco.sim import simulate
from wmr_mujoco.sim.simulate import loop_mode

scn = config.load("paper-disturbance", ["controller.type=pd", "controller.options={kp = 40.0}",
                                        "sim.duration=3"])
rows = []
for compiled in (True, False):
    parts = runner.build(scn)
    assert isinstance(parts.controller, StepController), parts.controller
    assert loop_mode(parts.controller, compiled) == (compiled, None)
    result = simulate(parts.plant, parts.controller, parts.reference, parts.disturbance,
                      scn.sim, compiled=compiled)
    rows.append(result.signals.rows)
np.testing.assert_array_equal(rows[0], rows[1])
print(len(rows[0]), float(np.abs(rows[0][:, 30]).max()))
"""


@pytest.fixture(scope="module")
def compiled_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The documented compiled plugin (``docs/examples/compiled_plugin``), pip-installed."""
    target = pip_install(EXAMPLE, tmp_path_factory.mktemp("compiled_site"))
    assert list(target.glob("wmr_pd_plugin-*.dist-info"))
    return target


def test_the_documented_compiled_plugin_runs_compiled_with_its_python_numbers(
    compiled_site: Path,
) -> None:
    """Installed through its entry point, the example is a StepController: the loop runs it
    compiled, and the compiled rows are the interpreted ones bit for bit."""
    env = {**os.environ, "PYTHONPATH": str(compiled_site)}
    proc = subprocess.run([sys.executable, "-c", COMPILED_CHECK], capture_output=True,
                          text=True, env=env, timeout=600, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    steps, peak = proc.stdout.split()
    assert int(steps) == 3000 and float(peak) > 0.1  # its torques drove the robot


def test_the_documented_compiled_plugin_runs_from_the_command_line(
    compiled_site: Path, tmp_path: Path
) -> None:
    env = {**os.environ, "PYTHONPATH": str(compiled_site)}
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "wmr_mujoco.cli", "run", "paper-nominal",
         "--set", "controller.type=pd", "--set", "controller.options={kp = 40.0}",
         "--set", "sim.duration=10", "--no-plots", "--set", "output.log=false",
         "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=600, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] is False and summary["position_error_rms_last10s_m"] < 0.5
