"""The one step loop (wmr_mujoco.sim.loop): compiled and interpreted it is the same code.

Known truth: ``run_steps`` run as Python (the path of a plugin controller) on the same
scenario. The compiled loop inlines the very same functions, so the rows must be equal bit
for bit; the tolerance is zero. The plugin path is exercised by wrapping a built-in
controller in a Python class the kernel does not know, which sends it down that path.
"""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest

from wmr_mujoco import config, runner
from wmr_mujoco.control import TwoLoop, TwoLoopController, two_loop_step
from wmr_mujoco.control.protocol import control_step
from wmr_mujoco.recording import load
from wmr_mujoco.reference import make_reference, reference_block
from wmr_mujoco.sim import kernel, loop, simulate
from wmr_mujoco.sim.simulate import loop_mode

pytestmark = pytest.mark.skipif(kernel.available() is not None, reason=str(kernel.available()))

CASES = {
    "paper-disturbance": ("paper-disturbance", []),
    "paper-uncertain": ("paper-uncertain", []),
    "paper-nominal, drop, saturated": (
        "paper-nominal",
        ["controller.torque.realisation=drop", "controller.torque.tau_max=3"],
    ),
    "smc": ("paper-disturbance", ["controller.type=smc"]),
    "smc_boundary, printed d_hat law": (
        "paper-disturbance",
        ["controller.type=smc_boundary", "controller.kinematic.d_hat_law=printed"],
    ),
    "computed_torque, integral gain": (
        "paper-disturbance",
        ["controller.type=computed_torque", "controller.torque.ki=[1.0, 1.0]"],
    ),
    "circle, filtered": ("circle", ["controller.torque.realisation=filtered"]),
    "figure-eight, heavy payload": ("figure-eight", ["robot.m_c=18", "robot.I_c=9"]),
    "waypoints": ("waypoints", []),
    "collision": ("collision", []),
    "sensor noise": (
        "paper-disturbance",
        ["sim.sensor.pose_noise=[0.001, 0.001, 0.002]", "sim.sensor.velocity_noise=[0.01, 0.02]"],
    ),
    "sensor delay and noise": (
        "paper-disturbance",
        ["sim.sensor.delay=0.003", "sim.sensor.velocity_noise=[0.01, 0.02]"],
    ),
    "control period of 2 physics steps": ("paper-disturbance", ["sim.control_dt=0.002"]),
    "naive realisation (diverges)": ("paper-disturbance", ["controller.torque.realisation=naive"]),
    "position bound": ("paper-disturbance", ["sim.max_position_error=0.2"]),
}


class PythonPlugin:
    """A built-in controller behind a Python class: the kernel takes the interpreted path."""

    name = "python-plugin"

    def __init__(self, inner: TwoLoopController) -> None:
        self.inner = inner

    def reset(self, dt: float) -> None:
        self.inner.reset(dt)

    def compute(self, t, pose, v, ref):  # type: ignore[no-untyped-def]
        return self.inner.compute(t, pose, v, ref)

    def adaptive_state(self):  # type: ignore[no-untyped-def]
        return self.inner.adaptive_state()


def both(name: str, sets: list[str], plant: str, duration: float = 3.0):
    scn = config.load(name, [f"sim.duration={duration}", *sets])
    parts = runner.build(scn, plant=plant)
    fast = simulate(parts.plant, parts.controller, parts.reference, parts.disturbance, scn.sim,
                    compiled=True)  # fmt: skip
    parts = runner.build(scn, plant=plant)
    plugin = PythonPlugin(parts.controller)  # type: ignore[arg-type]
    assert loop_mode(plugin, None) == (False, "controller 'python-plugin' is a Python plugin")
    python = simulate(parts.plant, plugin, parts.reference, parts.disturbance, scn.sim)
    return python, fast


@pytest.mark.parametrize("plant", ["mujoco", "analytic"])
@pytest.mark.parametrize("case", list(CASES))
def test_compiled_and_python_loops_give_the_same_rows(case: str, plant: str) -> None:
    name, sets = CASES[case]
    python, fast = both(name, sets, plant)
    assert len(fast) == len(python) > 0
    assert (fast.diverged, fast.divergence_reason) == (python.diverged, python.divergence_reason)
    assert fast.signals is not None and python.signals is not None
    np.testing.assert_array_equal(fast.signals.rows, python.signals.rows)
    # The metrics too: the compiled loop accumulates them with the Python code.
    timing = ("wall_time_s", "real_time_factor")
    a, b = fast.summary.as_json(), python.summary.as_json()
    assert {k: v for k, v in a.items() if k not in timing} == {
        k: v for k, v in b.items() if k not in timing
    }


INTERPRETED_CASES = {
    **{k: CASES[k] for k in ("paper-disturbance", "sensor delay and noise", "waypoints")},
    **{name: (name, []) for name in ("payload-drop", "rough-terrain", "ice-patch", "slope")},
}


@pytest.mark.parametrize("plant", ["mujoco", "analytic"])
@pytest.mark.parametrize("case", list(INTERPRETED_CASES))
def test_a_run_interpreted_throughout_gives_the_compiled_rows(case: str, plant: str) -> None:
    """``compiled=False`` (what a short run does by default): the loop, the reference and
    the disturbance samplers all as Python; the rows of the compiled run, bit for bit."""
    name, sets = INTERPRETED_CASES[case]
    scn = config.load(name, ["sim.duration=1.5", *sets])
    fast = runner.run(scn, plant=plant, log=False, compiled=True).result
    slow = runner.run(scn, plant=plant, log=False, compiled=False).result
    assert fast.signals is not None and slow.signals is not None and len(fast) > 0
    np.testing.assert_array_equal(fast.signals.rows, slow.signals.rows)


SHORT_RUNS = """
import sys
from wmr_mujoco import config, runner
from wmr_mujoco.sim import kernel
scn = config.load("paper-disturbance", ["sim.duration=1.5"])
rows = []
for _ in range(4):
    rows.append(runner.run(scn, log=False).result.signals.rows)
    print("numba" in sys.modules, kernel.loaded())
assert all((r == rows[0]).all() for r in rows)
"""


def test_short_runs_step_interpreted_until_loading_would_have_paid() -> None:
    """In a fresh process runs of 1500 steps (LOAD_STEPS = 6000) go interpreted, numba not
    even imported, until the steps run so reach LOAD_STEPS: the fourth run loads the
    compiled loop. The rows are the same throughout."""
    import subprocess
    import sys

    assert kernel.LOAD_STEPS == 6000  # the arithmetic below
    done = subprocess.run([sys.executable, "-c", SHORT_RUNS], capture_output=True, text=True,
                          timeout=300, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:4] == ["False False"] * 3 + ["True True"]


def test_the_stops_are_the_documented_ones() -> None:
    for sets, words in (
        (["controller.torque.realisation=naive"], "exceeds sim.max_torque"),  # within steps
        (["sim.max_position_error=0.2"], "sim.max_position_error = 0.2 m"),
    ):
        python, fast = both("paper-disturbance", sets, "mujoco")
        assert fast.diverged and python.diverged and len(fast) < 100
        assert words in (fast.divergence_reason or ""), fast.divergence_reason


def test_a_mujoco_warning_stops_both_loops_at_the_same_step(tmp_path: Path) -> None:
    # 1e12 N m on the wheels from t = 0.5 s: MuJoCo flags the acceleration (and resets).
    path = tmp_path / "warn.toml"
    path.write_text(
        '[reference]\nkind = "sinusoid"\n'
        '[[disturbance.terms]]\nkind = "step"\nvalue = [1e12, -1e12]\nstart = 0.5\n'
        "[sim]\nduration = 1.0\nmax_torque = 1e30\nmax_position_error = 1e30\n"
    )
    scn = config.load(str(path))
    python = runner.run(scn, compiled=False).result
    fast = runner.run(scn, compiled=True).result
    assert python.divergence_reason == fast.divergence_reason
    assert (fast.divergence_reason or "").startswith("MuJoCo warning: mjWARN_BADQACC")
    assert len(fast) == len(python) == 501
    assert fast.signals is not None and python.signals is not None
    np.testing.assert_array_equal(fast.signals.rows, python.signals.rows)


def test_compiled_is_refused_for_a_plugin_and_the_default_follows_the_controller() -> None:
    scn = config.load("paper-disturbance", ["sim.duration=0.1"])
    parts = runner.build(scn)
    assert loop_mode(parts.controller, None) == (True, None)
    assert loop_mode(parts.controller, False)[0] is False
    plugin = PythonPlugin(parts.controller)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="Python plugin"):
        simulate(parts.plant, plugin, parts.reference, parts.disturbance, scn.sim, compiled=True)


def test_one_loop_one_row_writer() -> None:
    """The compiled loop is the Python function itself, and it calls the one row writer."""
    compiled = kernel.step_loop()
    assert compiled.py_func is loop.run_steps
    found = kernel.reachable(loop.run_steps)
    names = {key.rsplit(".", 1)[-1] for key in found}
    assert {"control_period", "write_row", "sense", "divergence", "two_loop_step"} <= names
    assert {"velocity_command", "sliding_mode_step", "computed_torque_step", "d_hat_step"} <= names
    # The loop's call into the controller is a seam: for the built-in configuration its
    # meaning, compiled or not, is two_loop_step.
    assert kernel.is_seam(control_step) and control_step.dispatch(TwoLoop) is two_loop_step


def test_the_cache_key_covers_what_the_loop_inlines_and_nothing_else() -> None:
    found = kernel.reachable(loop.run_steps)
    modules = {getattr(obj, "__module__", key.rsplit(".", 1)[0]) for key, obj in found.items()}
    assert "wmr_mujoco.laws.sliding" in modules and "wmr_mujoco.plant.mujoco" in modules
    # Nothing of the CLI, the scenario files, the log or the analysis is inlined.
    assert not {m for m in modules if m.split(".")[1] in ("cli", "config", "recording", "sweep")}
    key = kernel.fingerprint(found)
    # An edit of an inlined law changes the key: simulate one by a different source text.
    fake = dict(found)
    fake["wmr_mujoco.laws.sliding.extra"] = 1.25
    assert kernel.fingerprint(fake) != key
    assert kernel.fingerprint(dict(found)) == key


@pytest.mark.parametrize(
    ("kind", "d", "options"),
    [
        ("sinusoid", 0.3, {}),
        ("sinusoid", 0.0, {}),
        ("circle", 0.3, {}),
        ("figure_eight", 0.2, {}),
        ("line", 0.3, {"phi0": 0.4}),
        ("waypoints", 0.3, {"points": [[0, 0], [1, 0.5], [2, 0], [3, 1]]}),
        ("sinusoid", 0.3, {"soft_start": 2.5}),
        ("circle", 0.0, {"soft_start": 1.0}),
    ],
)
def test_compiled_reference_samples_are_sample_tuples(kind, d, options) -> None:
    """The compiled reference sampler is the scalar sample, bit for bit, across period
    wraps (25 s of a 10 s-periodic path) and past the last waypoint."""
    ref = make_reference(kind, d=d, **options)
    dt, n = 0.001, 25_000
    out = np.empty((n, 7))
    reference_block(ref.compiled(n * dt), 0, dt, out)  # the same code, in Python
    fast = np.empty((n, 7))
    kernel.reference_sampler()(ref.compiled(n * dt), 0, dt, fast)  # compiled
    plain = np.array([ref.sample_tuple(k * dt) for k in range(n)])
    np.testing.assert_array_equal(out, plain)
    np.testing.assert_array_equal(fast, plain)


def test_a_log_holds_the_rows_of_the_run(tmp_path: Path) -> None:
    scn = config.load("paper-disturbance", ["sim.duration=2"])
    outcome = runner.run(scn, tmp_path / "run", log=True)
    logged = load(tmp_path / "run" / "run.mcap").signals()
    assert outcome.result.signals is not None
    for name in ("tau", "pose", "tau_d_hat", "d_hat", "e"):
        np.testing.assert_array_equal(logged[name], outcome.result.signals[name], err_msg=name)


def test_the_loop_reads_as_the_sequence_of_a_period() -> None:
    """read, sense, control, record, then actuate, disturb, step: in that order, once."""
    source = inspect.getsource(loop.control_period)
    order = [source.index(call) for call in ("read(", "sense(", "control_step(", "write_row(")]
    assert order == sorted(order)
    body = inspect.getsource(loop.run_steps)
    order = [body.index(c) for c in ("control_period(", "divergence(", "actuate(", "advance(")]
    assert order == sorted(order)


def test_the_window_and_start_up_metrics_are_those_of_the_rows() -> None:
    """Known truth from the rows themselves (numpy over the logged signals): the position
    error RMS of the 10 s before the last 10 s, and the time each wheel's slip ratio
    exceeds 0.1 within the first 2 s (the paper's start-up spins the right wheel)."""
    from wmr_mujoco.sim.metrics import LAST_S, SLIP_RATIO_THRESHOLD, START_UP_S

    scn = config.load("paper-disturbance", ["sim.duration=25"])
    out = runner.run(scn, log=False)
    sig = out.result.signals
    assert sig is not None
    t = sig["t"]
    err = np.hypot(*(sig["pose"][:, :2] - sig["q_r"][:, :2]).T)
    window = (t >= 25.0 - 2 * LAST_S - 1e-9) & (t < 25.0 - LAST_S - 1e-9)
    assert window.sum() == 10_000
    want = float(np.sqrt(np.mean(err[window] ** 2)))
    metrics = out.summary.metrics
    assert metrics is not None
    assert metrics.position_error_rms_before_last10s_m == pytest.approx(want, rel=1e-12)
    first = t < START_UP_S
    spin = (np.abs(sig["slip_ratio"][first]) > SLIP_RATIO_THRESHOLD).sum(axis=0) * 1e-3
    assert list(metrics.start_up_slip_time_s) == pytest.approx(spin.tolist(), rel=1e-12)
    assert spin[0] > 0.03  # the right wheel spins for some tens of ms (mujoco.md)
    # A run of 10 s has no window before its last 10 s.
    short = runner.run(config.load("paper-disturbance", ["sim.duration=2"]), log=False)
    assert short.summary.as_json()["position_error_rms_before_last10s_m"] is None
