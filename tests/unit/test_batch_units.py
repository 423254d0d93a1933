"""Unit tests of the batch parts (:mod:`wmr_mujoco.sweep`): specs, the validated plan, run
ids and seeds, the results store, the CSV/summary/figure exports, the executor choice and
the job's error contract. No batch runs here; ``test_batch.py`` runs whole batches.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sweep_helpers import analytic_base

from wmr_mujoco import config
from wmr_mujoco.config import JOINT_CHECKS, OverrideChecker, Scenario, ScenarioError
from wmr_mujoco.sweep import RunResult, choose_executor
from wmr_mujoco.sweep import plan as plan_mod
from wmr_mujoco.sweep.executors import run_job
from wmr_mujoco.sweep.plan import VarySpec, parse_vary, plan_runs
from wmr_mujoco.sweep.report import PLOT_METRICS, csv_columns, export_csv, figures, summarize_batch
from wmr_mujoco.sweep.store import METRIC_COLUMNS, ResultStore, error_result, flatten_summary


# --------------------------------------------------------------------------- specs
def test_grid_spec_includes_both_ends() -> None:
    assert parse_vary("robot.m_c=15:45:7").values == (15, 20, 25, 30, 35, 40, 45)
    assert parse_vary("robot.I_c=5.625:25.625:5").values == pytest.approx(
        (5.625, 10.625, 15.625, 20.625, 25.625), abs=1e-12
    )
    assert parse_vary("sim.dt=0.001:0.002:3").values == pytest.approx((0.001, 0.0015, 0.002))
    assert parse_vary("robot.m_c=30:30:1").values == (30,)


def test_list_spec_keeps_toml_types() -> None:
    assert parse_vary("controller.type=asmc,smc").values == ("asmc", "smc")
    assert parse_vary("robot.m_c=30, 45.5").values == (30, 45.5)
    assert parse_vary("controller.torque.K=[1,2],[3,4]").values == ([1, 2], [3, 4])
    assert parse_vary("controller.type=asmc").values == ("asmc",)


def test_monte_carlo_spec() -> None:
    s = parse_vary("robot.m_c = uniform(20, 40)")
    assert (s.key, s.kind, s.params, s.monte_carlo) == ("robot.m_c", "uniform", (20.0, 40.0), True)
    s = parse_vary("robot.I_c=normal(15.625,2.5)")
    assert (s.kind, s.params) == ("normal", (15.625, 2.5))


# --------------------------------------------------------------------------- the plan
def test_grid_cross_product_in_vary_order_with_canonical_values() -> None:
    specs = [parse_vary("robot.m_c=15:45:3"), parse_vary("robot.I_c=5.625,25.625")]
    plans = plan_runs(analytic_base(), specs, samples=None, seed=0)
    got = [(p.overrides["robot.m_c"], p.overrides["robot.I_c"]) for p in plans]
    # The last key varies fastest; the integer grid 15:45:3 becomes floats (robot.m_c is a
    # float key), so 15 and 15.0 name the same run.
    assert got == [(15.0, 5.625), (15.0, 25.625), (30.0, 5.625), (30.0, 25.625),
                   (45.0, 5.625), (45.0, 25.625)]  # fmt: skip
    assert all(isinstance(m, float) for m, _ in got)
    assert [p.index for p in plans] == list(range(6))
    assert len({p.run_id for p in plans}) == 6
    assert len({p.seed for p in plans}) == 6
    again = plan_runs(analytic_base(), specs, samples=None, seed=0)
    assert again == plans


def test_each_plan_carries_its_validated_scenario() -> None:
    base = analytic_base()
    specs = [parse_vary("robot.m_c=20,40"), parse_vary("controller.type=asmc,smc")]
    for p in plan_runs(base, specs, samples=None, seed=3):
        want = base.with_overrides({**p.overrides, "sim.seed": p.seed})
        assert p.scenario == want
        assert p.scenario.robot.m_c == p.overrides["robot.m_c"]
        assert p.scenario.controller.type == p.overrides["controller.type"]
        assert p.scenario.sim.seed == p.seed
        assert p.steps == 2000  # 2 s at 1 ms


def test_run_id_and_seed_are_hashes_of_the_overrides() -> None:
    a = {"robot.m_c": 30.0, "robot.I_c": 15.625}
    b = {"robot.I_c": 15.625, "robot.m_c": 30.0}
    assert plan_mod.run_id(a) == plan_mod.run_id(b)
    assert plan_mod.run_id(a) != plan_mod.run_id({**a, "robot.m_c": 30.5})
    assert plan_mod.run_seed(0, a) == plan_mod.run_seed(0, b)
    assert plan_mod.run_seed(0, a) != plan_mod.run_seed(1, a)
    assert 0 <= plan_mod.run_seed(7, a) < 2**31
    # Known truth: the definition of both, computed here independently.
    import hashlib

    text = json.dumps(a, sort_keys=True, separators=(",", ":"))
    assert plan_mod.run_id(a) == hashlib.sha256(text.encode()).hexdigest()[:12]
    seed_text = json.dumps([7, a], sort_keys=True, separators=(",", ":"))
    digest = hashlib.sha256(seed_text.encode()).digest()
    assert plan_mod.run_seed(7, a) == int.from_bytes(digest[:4], "big") & 0x7FFF_FFFF
    # The batch seed changes each run's sim.seed, not which run it is.
    vary = [parse_vary("robot.m_c=30,40")]
    p0 = plan_runs(analytic_base(), vary, samples=None, seed=0)
    p1 = plan_runs(analytic_base(), vary, samples=None, seed=1)
    assert [p.run_id for p in p0] == [p.run_id for p in p1]
    assert all(x.seed != y.seed for x, y in zip(p0, p1, strict=True))


def test_varied_sim_seed_is_the_run_seed() -> None:
    plans = plan_runs(analytic_base(), [parse_vary("sim.seed=3:7:3")], samples=None, seed=11)
    assert [p.seed for p in plans] == [3, 5, 7]
    assert [p.scenario.sim.seed for p in plans] == [3, 5, 7]


def test_monte_carlo_samples_come_from_default_rng_of_the_batch_seed() -> None:
    specs = [parse_vary("robot.m_c=uniform(20,40)"), parse_vary("robot.I_c=normal(15,2)")]
    plans = plan_runs(analytic_base(), specs, samples=5, seed=3)
    rng = np.random.default_rng(3)
    m_c, i_c = rng.uniform(20, 40, 5), rng.normal(15, 2, 5)  # key by key, in --vary order
    assert [p.overrides["robot.m_c"] for p in plans] == m_c.tolist()
    assert [p.overrides["robot.I_c"] for p in plans] == i_c.tolist()
    other = plan_runs(analytic_base(), specs, samples=5, seed=4)
    assert all(a.overrides != b.overrides for a, b in zip(plans, other, strict=True))


def test_a_million_samples_are_checked_by_their_ends_and_as_arrays(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    specs = [parse_vary("robot.m_c=uniform(20,40)"), parse_vary("robot.I_c=normal(15,2)")]
    checks = Counted(monkeypatch, OverrideChecker, "check")
    plan = plan_runs(analytic_base(), specs, samples=10**6, seed=3, max_runs=10**6)
    assert len(plan) == 10**6
    # Each key's own check (a range) on its smallest and largest sample only; the robot's
    # checks on the 10^6 pairs as arrays.
    assert checks.calls == 2 + 2
    # A sample out of the range: the first one in sample order is named, not the smallest.
    rng = np.random.default_rng(3)
    draws = rng.uniform(-1, 40, 1000)
    first = int(np.flatnonzero(draws <= 0)[0])
    assert draws[first] != draws.min()
    with pytest.raises(ScenarioError) as exc:
        plan_runs(analytic_base(), [parse_vary("robot.m_c=uniform(-1,40)")], samples=1000, seed=3)
    assert str(exc.value) == (
        f"--vary robot.m_c=uniform(-1,40): sample {first}: robot.m_c: must be > 0, got "
        f"{float(draws[first])!r}"
    )


def test_two_samples_are_the_same_case_when_every_key_is_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = plan_mod._spec_values
    sign_only = [False]

    def repeated(spec: VarySpec, samples: int | None, rng: np.random.Generator) -> list[Any]:
        values = real(spec, samples, rng)
        values[950] = values[3]
        if sign_only[0]:  # I_c's samples 3 and 950 differ in the sign of zero only
            if spec.key == "robot.I_c":
                values[3], values[950] = -0.0, 0.0
        else:
            values[900] = values[5]  # on both keys: sample 900 repeats sample 5
        return values

    monkeypatch.setattr(plan_mod, "_spec_values", repeated)
    specs = [parse_vary("robot.m_c=uniform(20,40)"), parse_vary("robot.I_c=normal(15,2)")]
    with pytest.raises(ScenarioError) as exc:
        plan_runs(analytic_base(), specs, samples=1000, seed=1)
    assert "samples 5 and 900 are the same case" in str(exc.value)  # the first that repeats
    # -0.0 and 0.0 are two run ids, so not one case: the plan goes on to refuse -0.0 itself.
    assert plan_mod.run_id({"robot.I_c": -0.0}) != plan_mod.run_id({"robot.I_c": 0.0})
    sign_only[0] = True
    with pytest.raises(ScenarioError) as exc:
        plan_runs(analytic_base(), specs, samples=1000, seed=1)
    assert str(exc.value).endswith("sample 3: robot.I_c: must be > 0, got -0.0")


def test_a_minus_zero_bound_or_sigma_is_zero() -> None:
    # Found by hypothesis: numpy's generators refuse uniform(0, -0.0) and normal(mu, -0.0)
    # (they test the sign bit), so -0 is read as 0.
    for spec in ("robot.m_c=uniform(-0,-0)", "controller.kinematic.k1=normal(-0,-0)"):
        assert [math.copysign(1.0, p) for p in parse_vary(spec).params] == [1.0, 1.0], spec
    spec = parse_vary("controller.kinematic.k1=normal(2,-0)")
    (run,) = plan_runs(analytic_base(), [spec], samples=1, seed=0)
    assert run.overrides["controller.kinematic.k1"] == 2.0
    with pytest.raises(ScenarioError, match=r"robot.m_c: must be > 0, got 0.0"):
        plan_runs(analytic_base(), [parse_vary("robot.m_c=uniform(0,-0)")], samples=1, seed=0)


def test_grid_times_monte_carlo_reuses_the_same_samples() -> None:
    specs = [parse_vary("controller.type=asmc,smc"), parse_vary("robot.m_c=uniform(20,40)")]
    plans = plan_runs(analytic_base(), specs, samples=3, seed=0)
    assert [p.overrides["controller.type"] for p in plans] == ["asmc"] * 3 + ["smc"] * 3
    draws = np.random.default_rng(0).uniform(20, 40, 3).tolist()
    assert [p.overrides["robot.m_c"] for p in plans] == draws + draws


def test_any_scenario_key_reaches_the_run_scenario() -> None:
    specs = [
        parse_vary("controller.nominal.m_c=35"),
        parse_vary("controller.torque.K=[5,5]"),
        parse_vary("controller.kinematic.k1=1:3:2"),
        parse_vary("disturbance.scale=0,2"),
        parse_vary("disturbance.terms.0.omega=[3,3]"),
        parse_vary("sim.dt=0.0005,0.001"),
        parse_vary("controller.type=smc_boundary"),
    ]
    plans = plan_runs(analytic_base(), specs, samples=None, seed=0)
    assert len(plans) == 2**3
    scn = plans[-1].scenario
    assert scn.controller.nominal.m_c == 35.0
    assert scn.controller.torque.K == (5.0, 5.0)
    assert scn.controller.kinematic.k1 == 3.0
    assert scn.disturbance_scale == 2.0
    assert scn.disturbance_terms[0]["omega"] == [3.0, 3.0]
    assert scn.sim.dt == 0.001
    assert scn.controller.type == "smc_boundary"
    assert plans[0].steps == 4000  # 2 s at 0.5 ms


def test_values_that_clash_together_are_blamed_on_the_run() -> None:
    # Each value is fine alone (against control_dt = 4 ms and dt = 1 ms), but a control
    # period of 3 ms is not a whole number of 2 ms physics steps.
    specs = [parse_vary("sim.dt=0.001,0.002"), parse_vary("sim.control_dt=0.004,0.003")]
    base = analytic_base("sim.control_dt=0.004", "sim.duration=1.2")
    with pytest.raises(ScenarioError) as err:
        plan_runs(base, specs, samples=None, seed=0)
    msg = str(err.value)
    assert msg.startswith("--vary sim.dt=0.001,0.002 --vary sim.control_dt=0.004,0.003: run ")
    assert "{'sim.dt': 0.002, 'sim.control_dt': 0.003}: sim.control_dt" in msg


def test_a_toml_date_is_refused_not_a_crash() -> None:
    with pytest.raises(ScenarioError, match=r"--vary robot\.m_c=1979-05-27,30: robot\.m_c"):
        plan_runs(analytic_base(), [parse_vary("robot.m_c=1979-05-27,30")], samples=None, seed=0)


# --------------------------------------------------------------------------- bounded, lazy plans
def test_a_plan_over_max_runs_is_refused_naming_the_count_its_factors_and_the_flag() -> None:
    base = analytic_base()
    specs = [parse_vary("robot.m_c=20:40:300"), parse_vary("controller.kinematic.k1=1:3:400")]
    with pytest.raises(ScenarioError) as err:
        plan_runs(base, specs, samples=None, seed=0)
    assert str(err.value) == (
        "a plan of 120,000 runs (300 robot.m_c x 400 controller.kinematic.k1), more than "
        "the limit of 100,000 runs of a batch (raise it with --max-runs N)"
    )
    assert len(plan_runs(base, specs, samples=None, seed=0, max_runs=120_000)) == 120_000
    with pytest.raises(ScenarioError, match=r"^a plan of 3 runs \(3 robot.m_c\), more than "
                       r"the limit of 2 runs"):  # fmt: skip
        plan_runs(base, [parse_vary("robot.m_c=20,30,40")], samples=None, seed=0, max_runs=2)


def test_huge_plans_are_refused_before_a_value_is_drawn() -> None:
    # 10^20 points: five grids of 10^4, each fine alone; and 10^8 Monte-Carlo samples, whose
    # draws alone would need 800 MB a key.
    keys = ["robot.m_c", "robot.I_c", "robot.m_w", "robot.I_w", "controller.kinematic.k1"]
    specs = [parse_vary(f"{k}=1:2:10000") for k in keys]
    with pytest.raises(ScenarioError) as err:
        plan_runs(analytic_base(), specs, samples=None, seed=0)
    assert str(err.value).startswith(
        "a plan of 100,000,000,000,000,000,000 runs (10,000 robot.m_c x 10,000 robot.I_c x "
    )
    mc = [parse_vary("robot.m_c=uniform(20,40)"), parse_vary("robot.I_c=10,20")]
    with pytest.raises(ScenarioError, match=r"200,000,000 runs \(2 robot.I_c x 100,000,000 "
                       r"samples\), more than the limit of 100,000 runs"):  # fmt: skip
        plan_runs(analytic_base(), mc, samples=10**8, seed=0)
    too_many = r"100,001 values, more than the limit of 100,000 runs of a batch \(raise it with"
    with pytest.raises(ScenarioError, match=rf"--vary robot.m_c=1:2:100001: {too_many} --max-runs"):
        parse_vary("robot.m_c=1:2:100001")


def test_the_parsers_max_runs_default_is_the_packages() -> None:
    from wmr_mujoco.cli import build_parser
    from wmr_mujoco.sweep import MAX_RUNS

    batch = build_parser()._subparsers._group_actions[0].choices["batch"]  # type: ignore[union-attr]
    (action,) = [a for a in batch._actions if a.dest == "max_runs"]
    assert action.help is not None and f"(default: {MAX_RUNS:,})" in action.help


class Counted:
    """Wraps a method of a class, counting its calls (and calling it)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, owner: type, name: str) -> None:
        self.calls = 0
        real = getattr(owner, name)

        def counted(*args: Any, **kwargs: Any) -> Any:
            self.calls += 1
            return real(*args, **kwargs)

        monkeypatch.setattr(owner, name, counted)


def test_a_million_run_plan_is_checked_per_distinct_value_and_joint_combination(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    base = analytic_base()
    # 100 x 10 x 1000 runs; no check reads controller.kinematic.k1 with another key.
    specs = [parse_vary("robot.m_c=20:40:100"), parse_vary("robot.I_c=14:16:10"),
             parse_vary("controller.kinematic.k1=1:3:1000")]  # fmt: skip
    whole = Counted(monkeypatch, Scenario, "with_overrides")
    checks = Counted(monkeypatch, OverrideChecker, "check")
    arrays = Counted(monkeypatch, OverrideChecker, "check_columns")
    plan = plan_runs(base, specs, samples=None, seed=0, max_runs=10**6)
    assert len(plan) == 10**6
    assert whole.calls == 0  # not one run's scenario made
    # Each distinct value once, then the 1,000 combinations of robot.m_c and robot.I_c for
    # each check that reads both, the robot's plausibility and its physics (casters,
    # payload), as arrays: one call each (one chunk), none one by one.
    both = [j.name for j in JOINT_CHECKS if j.reads("robot.m_c") and j.reads("robot.I_c")]
    assert both == ["robot", "physics"]
    assert checks.calls == 100 + 10 + 1000
    assert arrays.calls == len(both)
    # Lazy indexing agrees with iteration (without holding a million runs): at sampled
    # indices of the first 10^5 (iterating all 10^6 takes a minute), and the last run is
    # the last value of every key.
    rng = np.random.default_rng(0)
    sampled = {0, 1, 999, 1000, 10_000, 99_999} | {int(i) for i in rng.integers(0, 10**5, 20)}
    seen = {i: p for i, p in enumerate(itertools.islice(plan, 10**5)) if i in sampled}
    assert sorted(seen) == sorted(sampled)
    for i, p in seen.items():
        assert plan[i] == p and p.index == i
    # Run 99,999 = (9 * 10 + 9) * 1000 + 999: the 10th m_c, the last I_c and k1.
    tenth = float(np.linspace(20, 40, 100)[9])
    assert seen[99_999].overrides == {"robot.m_c": tenth, "robot.I_c": 16.0,
                                      "controller.kinematic.k1": 3.0}  # fmt: skip
    last = plan[-1]
    assert last == plan[10**6 - 1] and last.index == 10**6 - 1
    assert last.overrides == {"robot.m_c": 40.0, "robot.I_c": 16.0, "controller.kinematic.k1": 3.0}
    assert whole.calls == 0  # still none: a run's scenario is made when the job reads it
    assert plan[123_456].scenario.robot.m_c == plan[123_456].overrides["robot.m_c"]
    assert whole.calls == 1


def test_robot_combinations_are_checked_as_arrays_with_the_one_by_one_verdict(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A swivel chassis exists when I_c exceeds the caster parts' yaw inertia plus a term
    # that grows as m_c shrinks: a truly joint limit, crossed inside this grid.
    base = analytic_base("robot.caster=swivel")
    specs = [parse_vary("robot.I_c=0.32:0.26:40"), parse_vary("robot.m_c=5:1:40")]
    one_by_one = OverrideChecker(base)
    verdicts: dict[tuple[float, float], str | None] = {}
    for i_c, m_c in itertools.product(specs[0].values, specs[1].values):  # plan order
        try:
            one_by_one.check({"robot.I_c": i_c, "robot.m_c": m_c})
            verdicts[i_c, m_c] = None
        except ScenarioError as exc:
            verdicts[i_c, m_c] = str(exc)
    refused = [k for k, v in verdicts.items() if v is not None]
    assert 0 < len(refused) < len(verdicts)
    first = list(verdicts).index(refused[0])
    assert first > 100  # deep in the plan: many chunks of 7 before it
    # Joint: the first refused I_c passes with the heavier chassis, and its m_c with more I_c.
    assert verdicts[refused[0][0], specs[1].values[0]] is None
    assert verdicts[specs[0].values[0], refused[0][1]] is None

    monkeypatch.setattr(plan_mod, "COLUMN_CHUNK", 7)
    checks = Counted(monkeypatch, OverrideChecker, "check")
    arrays = Counted(monkeypatch, OverrideChecker, "check_columns")
    with pytest.raises(ScenarioError) as exc:
        plan_runs(base, specs, samples=None, seed=0)
    i_c, m_c = refused[0]
    assert str(exc.value) == (
        "--vary robot.I_c=0.32:0.26:40 --vary robot.m_c=5:1:40: run "
        f"{ {'robot.I_c': i_c, 'robot.m_c': m_c} }: {verdicts[refused[0]]}"
    )
    assert "robot.I_c: I_c = " in str(exc.value)  # the chassis check's words
    # Each distinct value alone, then one combination alone: the one the arrays found.
    assert checks.calls == 40 + 40 + 1
    assert arrays.calls == first // 7 + 1


def test_a_check_that_takes_one_robot_at_a_time_is_made_on_each_combination(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A payload is checked against one robot at a time (the deck and the support polygon
    # of that robot): the physics check falls back to the combinations one by one.
    base = analytic_base("payload.mass=5")
    specs = [parse_vary("robot.m_c=20:40:5"), parse_vary("robot.I_c=10:20:4")]
    checks = Counted(monkeypatch, OverrideChecker, "check")
    plan = plan_runs(base, specs, samples=None, seed=0)
    assert len(plan) == 20
    assert checks.calls == 5 + 4 + 20  # own values, then physics on each of the 20
    # ... and refuses what the whole validation refuses: with one caster, a payload behind
    # the axle takes a light chassis's centre of mass out of the support triangle.
    rear = analytic_base("robot.casters=1", "payload.mass=10", "payload.position=[-0.5, 0.0]")
    rear.with_overrides({"robot.m_c": 25})
    with pytest.raises(ScenarioError) as whole:
        rear.with_overrides({"robot.m_c": 20})
    assert str(whole.value).startswith("payload: with it the centre of mass")
    with pytest.raises(ScenarioError) as exc:
        plan_runs(rear, specs, samples=None, seed=0)
    run = {"robot.m_c": 20.0, "robot.I_c": 10.0}
    names = f"--vary {specs[0].text} --vary {specs[1].text}"
    assert str(exc.value) == f"{names}: run {run}: {whole.value}"


def test_resume_leaves_out_recorded_runs_by_index_and_checks_their_ids(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    specs = [parse_vary("robot.m_c=20:40:1000"), parse_vary("controller.kinematic.k1=1:3:1000")]
    plan = plan_runs(analytic_base(), specs, samples=None, seed=0, max_runs=10**6)
    recorded = {i: plan[i].run_id for i in (0, 1, 500_000, 10**6 - 1)}
    named = Counted(monkeypatch, plan_mod, "run_id")
    todo = plan.without(recorded)
    # Without naming the million runs: only the recorded ones' ids are compared.
    assert named.calls == len(recorded)
    assert len(todo) == 10**6 - 4
    at = (0, 499_997, 499_998, len(todo) - 1)
    assert [todo[i].index for i in at] == [2, 499_999, 500_001, 10**6 - 2]
    # A store whose run there is another run, or a run past the plan: not this batch's.
    with pytest.raises(ScenarioError, match=r"run 1 of the store is not run 1 of this batch"):
        plan.without({**recorded, 1: plan[2].run_id})
    with pytest.raises(ScenarioError, match=r"\(0123456789ab recorded, no such run planned\)"):
        plan.without({10**6: "0123456789ab"})


def test_lazy_indexing_agrees_with_iteration_for_a_grid_times_samples() -> None:
    specs = [parse_vary("robot.I_c=10,20,30"), parse_vary("robot.m_c=uniform(20,40)"),
             parse_vary("controller.kinematic.k1=1:3:4")]  # fmt: skip
    plan = plan_runs(analytic_base(), specs, samples=5, seed=3)
    runs = list(plan)
    assert len(runs) == len(plan) == 3 * 4 * 5
    assert [plan[i] for i in range(len(plan))] == runs
    assert plan[-7:] == runs[-7:] and plan[::9] == runs[::9]
    assert len({p.run_id for p in runs}) == 60
    # Run i = grid index * samples + sample: the same draws for every grid point.
    assert [p.overrides["robot.m_c"] for p in runs[:5]] == [
        p.overrides["robot.m_c"] for p in runs[55:]
    ]
    with pytest.raises(IndexError):
        plan[60]


# Keys whose values clash together, each pair on a base where they can: the periods, the
# CoM offset against the circle's curvature, the chassis mass against the swivel casters.
def _periods() -> st.SearchStrategy[float]:
    return st.sampled_from([0.0005, 0.001, 0.002, 0.003, 0.004]) | st.floats(1e-4, 0.01)


CLASHING = {
    ("sim.dt", "sim.control_dt"): ("paper-uncertain", _periods(), _periods()),
    ("robot.d", "reference.radius"): (
        "circle",
        # (d > 0 but small makes the reference's heading table long: slow, not a clash)
        st.sampled_from([0.0, 0.05, 0.3, 0.9]) | st.floats(0.02, 1.0),
        st.sampled_from([0.05, 0.3, 1.0]) | st.floats(0.01, 1.5),  # (a long lap: slow)
    ),
    ("robot.m_c", "robot.caster"): (
        "paper-uncertain",
        st.sampled_from([0.3, 5.0, 30.0]) | st.floats(0.05, 60.0),
        st.sampled_from(["ball", "swivel"]),
    ),
    # Checked as arrays (JointCheck.columns): the swivel chassis's joint limit on m_c and
    # I_c; the printed model's I - m d^2 > 0 and the support polygon on d and b.
    ("robot.m_c", "robot.I_c"): (
        "paper-uncertain robot.caster=swivel",
        st.sampled_from([0.45, 1.0, 5.0]) | st.floats(0.3, 10.0),
        st.sampled_from([0.27, 0.3, 15.0]) | st.floats(0.2, 0.5),
    ),
    ("robot.d", "robot.b"): (
        "paper-uncertain sim.analytic_model=printed controller.model=physical",
        st.sampled_from([0.0, 0.3, 0.9, 1.5]) | st.floats(0.1, 3.0),  # (small d: slow)
        st.sampled_from([0.05, 0.3, 0.75]) | st.floats(0.03, 2.0),
    ),
    ("controller.nominal.d", "controller.nominal.I_c"): (
        "paper-uncertain controller.model=printed",
        st.sampled_from([0.0, 0.3, 0.9, 1.5]) | st.floats(0.01, 3.0),
        st.sampled_from([1.0, 15.0, 40.0]) | st.floats(0.5, 60.0),
    ),
}
_BASES: dict[str, Scenario] = {}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), pair=st.sampled_from(sorted(CLASHING)))
def test_the_joint_checks_give_the_verdict_of_the_whole_validation(
    data: st.DataObject, pair: tuple[str, str]
) -> None:
    name, first, second = CLASHING[pair]
    if name not in _BASES:
        bundled, *sets = name.split()
        _BASES[name] = config.load(bundled, ["sim.plant=analytic", "sim.duration=1.2", *sets])
    base = _BASES[name]
    values = [data.draw(st.lists(s, min_size=1, max_size=3, unique=True)) for s in (first, second)]
    specs = [VarySpec(f"{k}={','.join(map(str, vs))}", k, "list", values=tuple(vs))
             for k, vs in zip(pair, values, strict=True)]  # fmt: skip

    def verdict(check: Any, values: dict[str, Any]) -> str | None:
        try:
            check(values)
        except ScenarioError as exc:
            return str(exc)
        return None

    refusals: list[str] = []  # what the whole validation says of each run it refuses
    for a, b in itertools.product(*values):
        run = {pair[0]: a, pair[1]: b}
        whole = verdict(base.with_overrides, run)
        # One run's values through the checker alone: the same verdict, the same message.
        assert verdict(OverrideChecker(base).check, run) == whole, run
        if whole is not None:
            refusals.append(whole)
    refused = verdict(lambda _: plan_runs(base, specs, samples=None, seed=0), {})
    if refusals:
        assert refused is not None, f"a run is invalid, yet the plan was accepted: {refusals}"
        assert any(r in refused for r in refusals), (refused, refusals)
    else:
        assert refused is None, f"every run is valid, yet the plan was refused: {refused}"


# --------------------------------------------------------------------------- the job
def test_run_job_turns_an_exception_of_the_run_into_an_error_result() -> None:
    (plan,) = plan_runs(analytic_base(), [parse_vary("robot.m_c=30")], samples=None, seed=0)
    ok = run_job(plan)
    assert ok.status == "ok" and ok.error is None
    assert ok.summary["position_error_rms_m"] > 0
    broken = dataclasses.replace(plan, scenario=None, base=None)  # what the runner cannot run
    res = run_job(broken)
    assert res.status == "error"
    assert res.error is not None and res.error.startswith("AttributeError: ")
    assert "\n" not in res.error
    assert res.summary == {}
    assert error_result(ValueError("a\nb")).error == "ValueError: a b"
    assert error_result(KeyError()).error == "KeyError"


# --------------------------------------------------------------------------- executor choice
def test_small_batches_run_in_this_process() -> None:
    tiny = plan_runs(analytic_base("sim.duration=0.1"), [parse_vary("robot.m_c=20,40")],
                     samples=None, seed=0)  # fmt: skip
    assert choose_executor(tiny, 2) == "inline"
    long = plan_runs(analytic_base("sim.duration=20"), [parse_vary("robot.m_c=20,40")],
                     samples=None, seed=0)  # fmt: skip
    assert choose_executor(long, 2) == "pool"
    assert choose_executor(long, 1) == "inline"  # one worker: nothing to share
    assert choose_executor(long[:1], 4) == "inline"  # one run: nothing to share


# --------------------------------------------------------------------------- the store
SUMMARY = {
    "scenario": "paper-uncertain", "plant": "analytic", "duration_s": 2.0, "diverged": False,
    "divergence_reason": None, "interrupted": False, "position_error_rms_m": 0.5,
    "position_error_rms_last10s_m": 0.25, "heading_error_rms_last10s_rad": 0.1,
    "velocity_error_rms": {"u": 0.01, "w": 0.02},
    "tau_d_hat_error_rms_last10s_Nm": [1.0, 2.0], "d_hat_final_m": float("nan"),
    "torque_peak_Nm": [30.0, 31.0], "chattering_index": [0.1, 0.2],
    "slip_ratio_rms": [0.0, 0.0], "slip_ratio_peak": [0.0, 0.0],
    "slip_ratio_time_above_s": [0.0, 0.0], "lateral_slip_rms_m_s": 0.0,
    "lateral_slip_peak_m_s": 0.0, "lateral_slip_time_above_s": 0.0,
    "constraint_residual_rms_m_s": 0.0, "constraint_residual_peak_m_s": 0.0,
    "constraint_residual_time_above_s": 0.0,
    "slip_thresholds": {"ratio": 0.1, "velocity_m_s": 0.01}, "d_true_final_m": 0.3,
    "m_true_final_kg": 32.0, "motor_current_peak_A": [0.0, 0.0], "wall_time_s": 0.3,
    "real_time_factor": 6.6,
}  # fmt: skip


def test_flatten_summary_gives_the_metric_columns() -> None:
    flat = flatten_summary(SUMMARY)
    assert list(flat) == list(METRIC_COLUMNS)
    assert flat["velocity_error_rms_w"] == 0.02
    assert flat["tau_d_hat_error_rms_last10s_Nm_left"] == 2.0
    assert flat["diverged"] == 0
    assert flat["d_hat_final_m"] is None  # NaN -> NULL
    assert flatten_summary({"x": [1, 2, 3]}) == {"x_0": 1, "x_1": 2, "x_2": 3}


def test_a_store_cut_short_while_it_is_made_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C while the tables are made (what a batch interrupted in its first moments met):
    no results.sqlite at all, nothing beside it, and the same store can then be made."""
    path = tmp_path / "results.sqlite"
    made = ResultStore._create_tables

    def interrupted(conn: sqlite3.Connection, *args: Any) -> None:
        conn.execute("CREATE TABLE half (x)")  # some of it written, then the Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(ResultStore, "_create_tables", staticmethod(interrupted))
    with pytest.raises(KeyboardInterrupt):
        ResultStore.create(path, {"format": 1}, ["robot.m_c"])
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setattr(ResultStore, "_create_tables", staticmethod(made))
    with ResultStore.create(path, {"format": 1}, ["robot.m_c"]) as store:
        assert store.rows() == []
    with ResultStore.open(path) as store:
        assert store.definition == {"format": 1}


def test_store_records_one_run_per_transaction_and_reopens(tmp_path: Path) -> None:
    plans = plan_runs(analytic_base(), [parse_vary("robot.m_c=20,30,40")], samples=None, seed=0)
    path = tmp_path / "results.sqlite"
    definition = {"format": 1, "vary": ["robot.m_c=20,30,40"]}
    with ResultStore.create(path, definition, ["robot.m_c"]) as store:
        store.record(plans[2], RunResult("ok", summary=SUMMARY), 1)
        store.record(plans[0], error_result(RuntimeError("boom")), 2)
        # A row another reader sees at once: committed, not pending.
        other = sqlite3.connect(path)
        assert other.execute("SELECT COUNT(*) FROM runs").fetchone() == (2,)
        other.close()
        with pytest.raises(sqlite3.IntegrityError):  # the same run twice: refused, whole
            store.record(plans[2], RunResult("ok", summary=SUMMARY), 1)
        with pytest.raises(ValueError, match="not a result"):
            store.record(plans[1], RunResult("interrupted"), 1)
        # A metric the summary gained later becomes a column.
        store.record(plans[1], RunResult("diverged", summary={**SUMMARY, "e_v_rms": 3.0}), 1)
    with ResultStore.open(path) as store:
        assert store.definition == definition
        assert store.varied == ["robot.m_c"]
        rows = store.rows()
    assert [r["run_id"] for r in rows] == [p.run_id for p in plans]  # plan order
    assert [r["status"] for r in rows] == ["error", "diverged", "ok"]
    assert rows[0]["error"] == "RuntimeError: boom"
    assert rows[0]["attempts"] == 2
    assert rows[0]["position_error_rms_m"] is None
    assert rows[2]["robot.m_c"] == 40.0
    assert rows[2]["tau_d_hat_error_rms_last10s_Nm_right"] == 1.0
    assert rows[1]["e_v_rms"] == 3.0 and rows[2]["e_v_rms"] is None


def test_open_refuses_what_is_not_a_batch_database(tmp_path: Path) -> None:
    path = tmp_path / "results.sqlite"
    sqlite3.connect(path).execute("CREATE TABLE other (x)").connection.close()
    with pytest.raises(ScenarioError, match=r"another program.s SQLite database"):
        ResultStore.open(path)


# --------------------------------------------------------------------------- report
def _rows() -> list[dict[str, object]]:
    base = {"status": "ok", **flatten_summary(SUMMARY)}
    return [
        {**base, "run_id": "a", "robot.m_c": 20.0, "position_error_rms_last10s_m": 0.2},
        {**base, "run_id": "b", "robot.m_c": 30.0, "position_error_rms_last10s_m": 0.4},
        {**base, "run_id": "c", "robot.m_c": 40.0, "position_error_rms_last10s_m": 0.3},
        {"run_id": "d", "robot.m_c": 50.0, "status": "error", "error": "RuntimeError: x"},
    ]


def test_summary_counts_worst_run_and_statistics_over_ok_runs() -> None:
    s = summarize_batch(_rows(), ["robot.m_c"], {"seed": 0}, total=5)
    assert s["counts"] == {"ok": 3, "diverged": 0, "error": 1}
    assert (s["runs_planned"], s["runs_recorded"], s["complete"]) == (5, 4, False)
    assert s["worst_run"] == {"run_id": "b", "robot.m_c": 30.0,
                              "position_error_rms_last10s_m": 0.4}  # fmt: skip
    stats = s["metrics"]["position_error_rms_last10s_m"]
    assert stats == {"min": 0.2, "mean": pytest.approx(0.3), "median": 0.3, "max": 0.4, "n": 3}
    assert "d_hat_final_m" not in s["metrics"]  # NULL everywhere: no statistic
    assert s["error_runs"] == [{"run_id": "d", "robot.m_c": 50.0, "error": "RuntimeError: x"}]


def test_csv_has_a_column_per_varied_key_then_status_and_metrics(tmp_path: Path) -> None:
    rows = [{**r, "idx": i, "attempts": 1, "finished_utc": "t"} for i, r in enumerate(_rows())]
    cols = csv_columns(["robot.m_c"], rows)
    assert cols[:5] == ["run_id", "robot.m_c", "seed", "status", "error"]
    assert cols[5:] == list(METRIC_COLUMNS)
    path = export_csv(rows, ["robot.m_c"], tmp_path / "results.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(cols)
    assert lines[4].startswith("d,50.0,,error,RuntimeError: x,")
    assert not (tmp_path / "results.csv.tmp").exists()


def test_figure_kind_follows_the_specs(tmp_path: Path) -> None:
    def kinds(*texts: str) -> set[str]:
        specs = [parse_vary(t) for t in texts]
        return {f.kind for f in figures([], specs, tmp_path)}

    assert kinds("robot.m_c=1,2", "robot.I_c=1,2") == {"heatmap"}
    assert kinds("robot.m_c=1,2") == {"line"}
    assert kinds("robot.m_c=uniform(1,2)") == {"scatter"}
    assert kinds("robot.m_c=uniform(1,2)", "robot.I_c=1,2") == {"scatter"}
    assert kinds("robot.m_c=1,2", "robot.I_c=1,2", "robot.d=0.1,0.2") == {"scatter"}
    names = [f.path.name for f in figures([], [parse_vary("robot.m_c=1,2")], tmp_path)]
    assert names == [f"line_{m}.png" for m, _, _ in PLOT_METRICS]
    assert math.isclose(len(PLOT_METRICS), 4)
