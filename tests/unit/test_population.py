"""Populations: runs stepped together give the numbers they give alone, at any thread count.

Known truth: each run alone (a population of one, the path of ``wmr run``). The members of
a population differ in everything a sweep varies (mass, inertia, CoM offset, gains,
reference, disturbance, noise, duration) and in what makes them separate compiled groups
(plant, torque law, sensor); the tolerance is zero.
"""

from __future__ import annotations

import signal

import numpy as np
import pytest

from wmr_mujoco import config, runner
from wmr_mujoco.signals import WIDTH
from wmr_mujoco.sim import CHUNK, Member, kernel, simulate_population

pytestmark = pytest.mark.skipif(kernel.available() is not None, reason=str(kernel.available()))

MEMBERS = [
    ("paper-disturbance", []),
    ("paper-uncertain", ["robot.m_c=40", "robot.I_c=20"]),
    ("paper-disturbance", ["robot.d=0.2", "controller.torque.K=[0.2, 0.1]"]),
    ("figure-eight", ["sim.sensor.velocity_noise=[0.01, 0.02]", "sim.seed=7"]),
    ("collision", ["sim.duration=1.2"]),
    ("paper-disturbance", ["controller.type=smc"]),
    ("paper-disturbance", ["sim.plant=analytic"]),
    ("encoders", []),
]


def member(name: str, sets: list[str], *, keep_signals: bool = True) -> Member:
    scn = config.load(name, ["sim.duration=2.5", *sets])
    parts = runner.build(scn)
    return Member(parts.plant, parts.controller, parts.reference, parts.disturbance, scn.sim,
                  compiled=True, keep_signals=keep_signals)  # fmt: skip


@pytest.fixture(scope="module")
def alone() -> list[np.ndarray]:
    out = []
    for name, sets in MEMBERS:
        (result,) = simulate_population([member(name, sets)])
        assert result.signals is not None and len(result) > 0
        out.append(result.signals.rows)
    return out


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_a_run_in_a_population_gives_the_rows_it_gives_alone(threads: int, alone) -> None:
    results = simulate_population([member(n, s) for n, s in MEMBERS], threads=threads)
    assert [r.steps for r in results] == [len(a) for a in alone]
    for result, rows in zip(results, alone, strict=True):
        assert result.signals is not None
        np.testing.assert_array_equal(result.signals.rows, rows)


def test_a_run_that_diverges_stops_alone_and_the_others_run_on(alone) -> None:
    bad = ("paper-disturbance", ["controller.torque.realisation=naive"])  # diverges at once
    members = [member(*MEMBERS[0]), member(*bad), member(*MEMBERS[1])]
    first, broken, second = simulate_population(members, threads=2)
    assert broken.diverged and broken.steps < 100
    assert "sim.max_torque" in (broken.divergence_reason or "")
    assert not first.diverged and not second.diverged
    assert first.signals is not None and second.signals is not None
    np.testing.assert_array_equal(first.signals.rows, alone[0])
    np.testing.assert_array_equal(second.signals.rows, alone[1])


def test_without_rows_a_member_holds_one_chunk_and_the_same_summary() -> None:
    name, sets = MEMBERS[1]
    kept, lean = member(name, sets), member(name, sets, keep_signals=False)
    assert lean.rows.shape == (CHUNK, WIDTH)  # bounded: whatever the run's length
    a, b = simulate_population([kept, lean], threads=2)
    assert b.signals is None
    timing = {"wall_time_s", "real_time_factor"}
    assert {k: v for k, v in a.summary.items() if k not in timing} == {
        k: v for k, v in b.summary.items() if k not in timing
    }


def test_members_of_one_compiled_type_share_a_group_and_others_do_not() -> None:
    sweep = [["robot.m_c=40", "robot.I_c=20"], ["robot.d=0.2"], ["controller.torque.K=[0.2, 0.1]"]]
    same = [member("paper-disturbance", sets) for sets in sweep]
    assert len({m.key() for m in same}) == 1  # masses, CoM offset, gains: one group
    other = [member(*MEMBERS[i]) for i in (4, 5, 6, 7)]
    # the disturbance's terms, the torque law, the plant, the sensor: a group each
    assert len({m.key() for m in [same[0], *other]}) == 5


class _SignalOnLastBlock:
    """A recorder that sends this process SIGINT while it takes the run's last rows."""

    def __init__(self, n_steps: int) -> None:
        self.left = n_steps

    def record_rows(self, rows: np.ndarray) -> None:
        self.left -= len(rows)
        if self.left <= 0:
            signal.raise_signal(signal.SIGINT)


def test_ctrl_c_noted_in_the_last_chunk_is_passed_on_not_lost() -> None:
    """Every member whole, yet the signal reached the population: the caller must see it,
    or a batch of several populations would run on to its end and exit 0."""
    scn = config.load("paper-disturbance", ["sim.duration=0.5"])
    parts = runner.build(scn)
    n = round(scn.sim.duration / scn.sim.control_dt)
    m = Member(parts.plant, parts.controller, parts.reference, parts.disturbance, scn.sim,
               recorders=[_SignalOnLastBlock(n)], compiled=True)  # fmt: skip
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            simulate_population([m])
    finally:
        signal.signal(signal.SIGINT, previous)
    assert m.k == n  # the run itself was whole
