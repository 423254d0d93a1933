"""The lockstep batch engine gives the plain runner's numbers (within stated tolerances).

Known truth: :func:`wmr_mujoco.runner.run` of each scenario alone. The engine cannot be bit
for bit equal: numpy's ``sin``/``cos``/``arctan2`` may differ from ``math``'s in the last
bit and ``mujoco.rollout`` does not carry MuJoCo's solver warm start between calls; the
closed loop amplifies such differences during the first milliseconds (the implicit
realisation differentiates the measured velocity), then they settle near 1e-9.
"""

from __future__ import annotations

import argparse
import math

import mujoco
import numpy as np
import pytest

from wmr_mujoco import batch, lockstep, runner, scenario
from wmr_mujoco.disturbances import Constant, Impulse, Noise, Scaled, Sinusoid, Step, Sum
from wmr_mujoco.robot import BatchLayout, Robot
from wmr_mujoco.sim import summarize

DURATION = 1.5  # s: past the start-up transient, short enough for a fast test

#: Largest |lockstep - plain| over a run, relative to the largest |plain| of the signal
#: (measured: at most a fifth of these over CASES).
SIGNAL_RTOL = {
    **dict.fromkeys(("t", "q_r", "v_r", "tau_d"), 1e-12),  # no physics in them: exact
    **dict.fromkeys(("pose", "pose_meas", "e", "v_star", "d_hat"), 1e-7),
    **dict.fromkeys(("wheel_angle", "tau_comp", "tau_d_hat"), 1e-6),
    **dict.fromkeys(("v", "v_meas", "tau"), 5e-5),
}
#: s, the parts of tau, v_star_dot, wheel speeds: signals amplified by 1/dt terms.
SIGNAL_RTOL_OTHER = 1e-3
#: The lateral slip is ~1e-4 m/s: compared in absolute terms (m/s).
SLIP_ATOL = 1e-5
#: Relative tolerance on every numeric summary metric (timing columns aside).
SUMMARY_RTOL = 1e-6

CASES = {
    "paper-disturbance": ("paper-disturbance", []),
    "paper-uncertain": ("paper-uncertain", []),
    "uncertain-corner-mc": ("paper-uncertain", ["robot.I_c=15.625"]),
    "uncertain-corner-ic": ("paper-uncertain", ["robot.m_c=30.0"]),
    "sensor-noise-seed-3": (
        "paper-disturbance",
        [
            "sim.seed=3",
            "sim.sensor.pose_noise=[0.001, 0.001, 0.002]",
            "sim.sensor.velocity_noise=[0.005, 0.01]",
        ],
    ),
    "smc-boundary": ("paper-disturbance", ["controller.type=smc_boundary"]),
    "computed-torque-saturated": (
        "paper-disturbance",
        ["controller.type=computed_torque", "controller.torque.tau_max=12.0"],
    ),
    "figure-eight": ("figure-eight", []),
    "smc-sign": ("paper-disturbance", ["controller.type=smc"]),
    "realisation-drop": ("paper-disturbance", ["controller.torque.realisation=drop"]),
    "realisation-filtered": ("paper-disturbance", ["controller.torque.realisation=filtered"]),
    "printed-law": ("paper-disturbance", ["controller.kinematic.d_hat_law=printed"]),
    "fixed-law-physical-model": (
        "paper-uncertain",
        [
            "controller.kinematic.d_hat_law=fixed",
            "controller.kinematic.d_hat0=0.25",
            "controller.model=physical",
        ],
    ),
    "printed-model-swivel": ("paper-nominal", ["controller.model=printed", "robot.caster=swivel"]),
    "line": ("paper-nominal", ["reference.kind=line"]),
    "waypoints": ("waypoints", []),
    "collision": ("collision", ["disturbance.terms.0.start=0.7"]),
    "circle-delay": ("circle", ["sim.sensor.delay=0.002"]),
    "noise-and-step": (
        "paper-disturbance",
        [
            "sim.seed=7",
            'disturbance.terms=[{kind = "noise", std = [1.0, 2.0], bandwidth = 5.0}, '
            '{kind = "step", value = [2.0, -1.0], start = 0.5}]',
            "disturbance.scale=1.5",
        ],
    ),
}


def _scn(name: str, sets: list[str]) -> scenario.Scenario:
    return scenario.load(name, [f"sim.duration={DURATION}", *sets])


@pytest.fixture(scope="module")
def pairs() -> dict[str, tuple[runner.RunOutcome, lockstep.LockstepResult]]:
    scns = {k: _scn(*v) for k, v in CASES.items()}
    results = lockstep.run_batch(list(scns.values()), keep_signals=True, nthread=2)
    return {k: (runner.run(scn), res) for (k, scn), res in zip(scns.items(), results, strict=True)}


def _numbers(summary: dict[str, object]) -> dict[str, float]:
    flat = batch.flatten_summary(summary)
    return {
        k: float(v)  # type: ignore[arg-type]
        for k, v in flat.items()
        if k not in batch.TIMING_COLUMNS and isinstance(v, (int, float))
    }


@pytest.mark.parametrize("case", list(CASES))
def test_signals_match_the_plain_runner(pairs, case) -> None:
    plain, ls = pairs[case]
    assert ls.result is not None
    assert len(ls.result) == len(plain.result) == round(DURATION / 1e-3)
    for name, ref in plain.result.signals.items():
        got = ls.result.signals[name]
        if name == "slip":
            assert float(np.max(np.abs(got - ref))) <= SLIP_ATOL
            continue
        scale = max(float(np.max(np.abs(ref))), 1e-12)
        rel = float(np.max(np.abs(got - ref))) / scale
        assert rel <= SIGNAL_RTOL.get(name, SIGNAL_RTOL_OTHER), (name, rel)


@pytest.mark.parametrize("case", list(CASES))
def test_summary_matches_the_plain_runner(pairs, case) -> None:
    plain, ls = pairs[case]
    assert list(ls.summary) == list(plain.summary)
    want, got = _numbers(plain.summary), _numbers(ls.summary)
    assert set(want) == set(got)
    for key, v in want.items():
        assert got[key] == pytest.approx(v, rel=SUMMARY_RTOL, abs=1e-12), key


@pytest.mark.parametrize("case", ["paper-uncertain", "noise-and-step", "circle-delay"])
def test_online_summary_equals_summarize_of_its_own_signals(pairs, case) -> None:
    # The engine accumulates metrics on the fly; summarize() of the same run's signals is
    # the definition. Only summation order differs.
    _, ls = pairs[case]
    assert ls.result is not None
    want = _numbers({"scenario": ls.summary["scenario"], **summarize(ls.result)})
    got = _numbers(ls.summary)
    for key, v in want.items():
        assert got[key] == pytest.approx(v, rel=1e-12, abs=1e-15), key


def test_batch_reader_agrees_with_robot_read() -> None:
    rng = np.random.default_rng(1)
    robots, states = [], []
    for m_c in (30.0, 45.0):
        scn = scenario.load("paper-disturbance", [f"robot.m_c={m_c}"])
        robot = runner.build(scn).plant.robot  # type: ignore[attr-defined]
        robot.reset((0.3, -0.2, 2.9), (0.2, 0.8))
        for _ in range(300):  # turn past +-pi so that the unwrapping matters
            robot.apply(*rng.uniform(-3.0, 3.0, 2), *rng.uniform(-1.0, 1.0, 2))
            robot.step(1)
        robots.append(robot)
        states.append(robot.get_state())
    layout = BatchLayout(robots[0])
    phi_prev = np.array([r._phi for r in robots]) + np.array([0.01, -0.01])
    for r, p in zip(robots, phi_prev, strict=True):
        r._phi = float(p)
    got = layout.read(np.array(states), phi_prev, np.array([r.d for r in robots]))
    for j, robot in enumerate(robots):
        want = robot.read() + robot.wheels()
        assert np.allclose([g[j] for g in got], want, rtol=0, atol=1e-14)
    assert float(layout.times(np.array(states))[0]) == pytest.approx(0.3)


def test_batch_disturbance_agrees_with_the_disturbance_classes() -> None:
    dists = [
        Sinusoid((10.0, 5.0), (3.0, 2.0), (0.0, 1.0)),
        Scaled(Sum([Constant((1.0, -2.0)), Step((3.0, 4.0), start=0.01)]), 2.5),
        Sum([Impulse((50.0, 40.0), start=0.005, duration=0.003), Noise(seed=4)]),
    ]
    times = 0.004 + np.arange(5) * 0.002
    for d in dists:
        tr, tl = lockstep._BatchDisturbance([d])(times)
        want = np.array([d(float(t)) for t in times])
        assert np.allclose(tr[0], want[:, 0], rtol=0, atol=1e-12)
        assert np.allclose(tl[0], want[:, 1], rtol=0, atol=1e-12)


def test_divergence_stops_only_that_run() -> None:
    # A 2 cm error bound is crossed early by one run; the others must run to the end.
    tight = _scn("paper-disturbance", ["sim.max_position_error=0.02"])
    others = [_scn("paper-disturbance", [f"sim.seed={i}"]) for i in range(3)]
    results = lockstep.run_batch([others[0], tight, *others[1:]])
    plain = runner.run(tight)
    assert plain.result.diverged
    bad = results[1]
    assert bad.diverged and bad.divergence_reason is not None
    assert bad.summary["duration_s"] == plain.summary["duration_s"]
    assert (
        bad.divergence_reason.split(" m ")[1] == plain.summary["divergence_reason"].split(" m ")[1]
    )
    for r in (results[0], *results[2:]):
        assert not r.diverged
        assert r.summary["duration_s"] == pytest.approx(DURATION)


def test_unsupported_features_are_named() -> None:
    analytic = _scn("paper-disturbance", ["sim.plant=analytic"])
    with pytest.raises(ValueError, match=r"sim\.plant = 'analytic'"):
        lockstep.run_batch([analytic])
    assert "--save-logs" in str(lockstep.unsupported(_scn("paper-nominal", []), save_logs=True))


def _batch_args(tmp_path, name: str, engine: str, *sets: str) -> argparse.Namespace:
    return argparse.Namespace(
        scenario="paper-disturbance",
        vary=["robot.m_c=30:45:2", "controller.type=asmc,smc_boundary"],
        sets=[f"sim.duration={DURATION}", *sets],
        samples=None,
        seed=0,
        workers=2,
        scheduler=None,
        out=str(tmp_path / name),
        resume=False,
        save_logs=False,
        plant=None,
        engine=engine,
    )


def test_batch_rows_are_the_same_with_either_engine(tmp_path) -> None:
    assert batch.main(_batch_args(tmp_path, "pool", "pool")) == batch.EXIT_OK
    assert batch.main(_batch_args(tmp_path, "lockstep", "lockstep")) == batch.EXIT_OK
    rows = {}
    for name in ("pool", "lockstep"):
        db = batch.ResultsDB.open(tmp_path / name / "results.sqlite")
        rows[name] = db.rows()
        db.close()
    assert len(rows["pool"]) == len(rows["lockstep"]) == 4
    skip = {*batch.TIMING_COLUMNS, "finished_utc"}
    for a, b in zip(rows["pool"], rows["lockstep"], strict=True):
        assert set(a) == set(b)
        for col, v in a.items():
            if col in skip:
                continue
            if isinstance(v, float) and not isinstance(b[col], str):
                assert b[col] == pytest.approx(v, rel=SUMMARY_RTOL, abs=1e-12), col
            else:
                assert b[col] == v, col


def test_batch_engine_choice(tmp_path) -> None:
    base = scenario.load("paper-disturbance", ["sim.plant=analytic"])
    plans = batch.plan_runs(base, [batch.parse_vary("sim.seed=0:1:2")], samples=None, seed=0)
    args = _batch_args(tmp_path, "x", "auto")
    assert batch.choose_engine(base, plans, args) == "pool"
    args.engine = "lockstep"
    with pytest.raises(scenario.ScenarioError, match=r"sim\.plant = 'analytic'"):
        batch.choose_engine(base, plans, args)
    mujoco_base = scenario.load("paper-disturbance")
    args.engine = "auto"
    assert batch.choose_engine(mujoco_base, plans, args) == "lockstep"
    args.save_logs = True
    assert batch.choose_engine(mujoco_base, plans, args) == "pool"


def test_replay_names_a_mujoco_warning() -> None:
    # A state MuJoCo rejects (a non-finite velocity) makes the replay report the warning
    # the plain runner's plant would report.
    scn = _scn("paper-disturbance", [])
    dist = runner.build_disturbance(scn)
    group = lockstep._Group([(0, scn, dist)], False, None)
    robot = Robot(group.models[0], d=scn.robot.d)
    robot.reset()
    state = robot.get_state()
    state[BatchLayout(robot)._qvel.start] = math.inf
    control = np.zeros((1, group.layout.ncontrol))
    reason = group._replay(0, state, control)
    assert reason.startswith("MuJoCo warning: ")
    assert "mjWARN_BADQVEL" in reason
    assert mujoco.mjtWarning.mjWARN_BADQVEL.name in reason


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-disturbance", "paper-uncertain"])
def test_paper_cases_over_60_s_give_the_plain_runners_summary(name) -> None:
    """The full paper scenarios: every summary metric within SUMMARY_RTOL of the plain runner."""
    scn = scenario.load(name)
    plain = runner.run(scn)
    (ls,) = lockstep.run_batch([scn], nthread=1)
    want, got = _numbers(plain.summary), _numbers(ls.summary)
    assert set(want) == set(got)
    for key, v in want.items():
        assert got[key] == pytest.approx(v, rel=SUMMARY_RTOL, abs=1e-12), key
