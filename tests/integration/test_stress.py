"""``wmr stress``: every built-in controller over graded severities of
each effect, on the batch engine, and its report.

Known truths: the report is what the batches' databases hold (a run's error and status
cell by cell), the breakdown is the first severity whose run diverged or missed the stated
error, a resumed stress run runs nothing again, and the same plan runs on a real Dask
cluster with the same numbers as on the local pool.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from sweep_helpers import comparable, db_rows

from wmr_mujoco import config
from wmr_mujoco.sweep import BatchOptions, run_batch
from wmr_mujoco.sweep.plan import parse_vary, plan_runs
from wmr_mujoco.sweep.stress import (
    CONTROLLERS,
    DURATION_S,
    EFFECTS,
    StressOptions,
    _breakdown,
    batch_options,
    bracket,
    failure_of,
    figure_names,
    run_stress,
)

# Short runs on the MuJoCo plant: a stress run's numbers, not its conclusions.
SHORT = 3.0


def test_the_breakdown_is_the_first_severity_that_breaks_and_says_why() -> None:
    ok = {"status": "ok", "position_error_rms_last10s_m": 0.05}
    bad = {"status": "ok", "position_error_rms_last10s_m": 0.2}
    div = {"status": "diverged", "divergence_reason": "torque bound", "duration_s": 12.5}
    effect = EFFECTS["slope"]

    def line(*cells: dict[str, Any]) -> list[dict[str, Any]]:
        out = []
        for i, c in enumerate(cells):
            why = failure_of(c, effect, 0.1)
            out.append({**c, "severity": i, "broken": why and why.kind, "why": why and why.text})
        return out

    assert _breakdown(line(ok, ok, ok))["how"] == "holds"
    assert _breakdown(line(ok, bad, div)) == {
        "severity": 1,
        "how": "error bound",
        "why": "error bound: position_error_rms_last10s_m 0.2 m > 0.1 m",
    }
    assert _breakdown(line(ok, div, bad)) == {
        "severity": 1,
        "how": "diverged",
        "why": "diverged at 12.5 s: torque bound",
    }
    nan = {"status": "ok", "position_error_rms_last10s_m": math.nan}
    assert _breakdown(line(nan))["severity"] == 0  # no number is no pass


def test_bisection_brackets_the_break_between_the_last_hold_and_the_first_failure() -> None:
    """Rows of one controller at graded frictions (milder is higher): the bracket is the
    last friction that holds above the first that breaks, whatever the row order, and the
    midpoints halve it (geometric for whole-number counts)."""
    friction = EFFECTS["friction"]
    key = friction.key

    def row(mu: float, err: float, ctrl: str = "asmc") -> dict[str, Any]:
        return {"controller.type": ctrl, key: mu, "status": "ok",
                "position_error_rms_last10s_m": err}  # fmt: skip

    rows = [row(0.1, 0.5), row(1.0, 0.01), row(0.15, 0.02), row(0.05, 0.9), row(0.5, 0.5, "smc")]
    assert bracket(friction, rows, "asmc", 0.1) == (0.15, 0.1)
    assert friction.midpoint(0.15, 0.1) == pytest.approx(0.125)
    assert bracket(friction, [*rows, row(0.125, 0.03)], "asmc", 0.1) == (0.125, 0.1)
    assert bracket(friction, rows[1:3], "asmc", 0.1) is None  # holds throughout
    assert bracket(friction, rows[-1:], "smc", 0.1) is None  # breaks at once: nothing to refine
    encoder = EFFECTS["encoder"]
    assert encoder.midpoint(1024, 256) == 512 and encoder.midpoint(0, 65536) == 32768


def test_every_effect_grades_a_key_from_harmless_and_every_run_validates() -> None:
    """Each effect's severities start harmless and every planned run is a valid scenario
    (planned before anything runs)."""
    for name, effect in EFFECTS.items():
        opts = batch_options(StressOptions(out=Path("unused")), effect)
        assert opts.vary == (f"controller.type={','.join(CONTROLLERS)}",
                             effect.vary(DURATION_S))  # fmt: skip
        base = config.load("paper-disturbance", opts.sets)
        plan_runs(base, [parse_vary(v) for v in opts.vary], samples=None, seed=0)
        assert len(effect.severities) >= 5, name
    assert set(CONTROLLERS) == {"asmc", "smc", "smc_boundary", "computed_torque"}


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[StressOptions, Any]:
    """Two effects, two controllers, 3 s runs, on the local pool."""
    out = tmp_path_factory.mktemp("stress") / "s"
    options = StressOptions(effects=("slope", "encoder"), controllers=("asmc", "smc"),
                            duration=SHORT, max_error=0.35, out=out, progress=False)  # fmt: skip
    return options, run_stress(options)


def test_the_report_holds_what_the_databases_hold(small: tuple[StressOptions, Any]) -> None:
    options, outcome = small
    assert outcome.exit_code == 0
    names = {p.name for p in outcome.files}
    assert {"STRESS.md", "stress.json", *figure_names()} <= names
    for f in figure_names():
        assert (options.out / f).stat().st_size > 10_000
    for name in options.effects:
        effect = EFFECTS[name]
        rows = db_rows(options.out / name)
        assert len(rows) == len(effect.severities) * len(options.controllers)
        report = outcome.report["effects"][name]
        for r in rows:
            line = report["runs"][r["controller.type"]]
            (cell,) = [c for c in line if c["severity"] == r[effect.key]]
            assert cell["status"] == r["status"]
            want = r["position_error_rms_last10s_m"]
            if r["status"] == "ok":
                assert cell["position_error_rms_last10s_m"] == want
                peak = max(r["torque_peak_Nm_right"], r["torque_peak_Nm_left"])
                assert cell["torque_peak_Nm"] == peak
        for ctrl, line in report["runs"].items():
            assert report["breakdown"][ctrl] == _breakdown(line)
            for cell in line:
                assert (cell["broken"] is None) == (cell["why"] is None)
    text = (options.out / "STRESS.md").read_text("utf-8")
    assert "## Where each controller breaks" in text
    assert "| `asmc` |" in text and "## encoder:" in text


def test_the_slope_reaches_the_wheels_and_the_encoder_quantization_the_torques(
    small: tuple[StressOptions, Any],
) -> None:
    """The grading acts: peak torque grows with the slope (gravity's pull), and the
    coarsest encoder chatters more than exact velocities."""
    _, outcome = small
    slope = outcome.report["effects"]["slope"]["runs"]["asmc"]
    ok = [c for c in slope if c["status"] == "ok"]
    assert ok[-1]["torque_peak_Nm"] > ok[0]["torque_peak_Nm"]
    enc = outcome.report["effects"]["encoder"]["runs"]["asmc"]
    assert enc[-1]["chattering_index"] > 5 * enc[0]["chattering_index"]


def test_a_resumed_stress_run_runs_nothing_again(small: tuple[StressOptions, Any]) -> None:
    options, outcome = small
    ran: list[int] = []

    def counting(opts: BatchOptions) -> Any:
        result = run_batch(opts)
        ran.append(result.ran)
        return result

    again = run_stress(StressOptions(**{**vars(options), "resume": True}), batch=counting)
    assert len(ran) >= 2 and set(ran) == {0}  # the grid's batches and the bisection's
    assert again.report == outcome.report


def test_stress_runs_on_a_dask_cluster_with_the_pool_s_numbers(
    dask_cluster: str, small: tuple[StressOptions, Any], tmp_path: Path
) -> None:
    options, _ = small
    dask = StressOptions(**{**vars(options), "effects": ("encoder",),
                            "scheduler": dask_cluster, "out": tmp_path / "d"})  # fmt: skip
    outcome = run_stress(dask)
    assert outcome.exit_code == 0
    pool = comparable(db_rows(options.out / "encoder"))
    on_dask = comparable(db_rows(tmp_path / "d" / "encoder"))
    assert on_dask == pool


def _wmr(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wmr_mujoco.cli", *args],
                          capture_output=True, text=True, timeout=300, check=False)  # fmt: skip


@pytest.mark.parametrize(
    ("args", "starts"),
    [
        (["--effects", "friction,wind"], "--effects friction,wind: expected some of"),
        (["--controllers", "pid"], "--controllers pid: expected some of"),
        (["--duration", "-1"], "--duration -1.0: expected a time > 0"),
        (["--max-error", "0"], "--max-error 0.0: expected a distance > 0"),
        (["--resume"], "--resume needs --out DIR"),
        (["--set", "ground.slope=2"], "ground.slope: must be <= 0.6"),
    ],
)
def test_bad_stress_input_is_one_line_and_exit_2(
    args: list[str], starts: str, tmp_path: Path
) -> None:
    proc = _wmr("stress", *args, "--out", str(tmp_path / "o")) if args != ["--resume"] \
        else _wmr("stress", *args)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and starts in lines[0], proc.stderr
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_the_cli_writes_the_report(tmp_path: Path) -> None:
    proc = _wmr("stress", "--effects", "payload", "--controllers", "asmc", "--duration", "2",
                "--out", str(tmp_path / "cli"))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "| `asmc` |" in proc.stdout
    assert (tmp_path / "cli" / "STRESS.md").is_file()
    assert (tmp_path / "cli" / "payload" / "results.sqlite").is_file()


def test_the_help_gives_the_code_s_defaults() -> None:
    from wmr_mujoco.cli.commands import REGISTRY
    from wmr_mujoco.cli.parser import build_parser

    sub = next(a for a in build_parser(REGISTRY)._actions if a.dest == "command")
    text = " ".join(sub.choices["stress"].format_help().split())  # type: ignore[attr-defined]
    assert f"simulated s per run (default {DURATION_S:g})" in text
    assert DURATION_S == 60.0 and f"(default {StressOptions().max_error:g})" in text


# --------------------------------------------------------------------------- at full length
@pytest.fixture(scope="module")
def full(tmp_path_factory: pytest.TempPathFactory) -> tuple[StressOptions, Any]:
    """The paper's controller over the three effects that act late in a run (the ice patch
    at t = 49-57 s, the payload's release 10 s before the end, the motors' current limit
    against the disturbance), at the default 60 s."""
    out = tmp_path_factory.mktemp("stress") / "full"
    options = StressOptions(effects=("friction", "payload", "motor"), controllers=("asmc",),
                            out=out, progress=False)  # fmt: skip
    assert options.duration == DURATION_S == 60.0
    return options, run_stress(options)


@pytest.mark.slow
def test_ice_breaks_the_paper_s_controller_on_the_patch_located_by_bisection(
    full: tuple[StressOptions, Any],
) -> None:
    """Friction leaves the error as it is until the wheels lose their grip on the patch:
    the runs that break diverge after the robot reached it (x = 10 m at about 49 s), not
    before, and the bisection narrows the break to 1/8 of the grid step around it."""
    options, outcome = full
    e = outcome.report["effects"]["friction"]
    line = e["runs"]["asmc"]
    holding = [c for c in line if c["broken"] is None]
    assert len(holding) >= 2
    first = holding[0]["position_error_rms_last10s_m"]
    for c in holding:
        assert c["position_error_rms_last10s_m"] == pytest.approx(first, rel=0.02)
    broken = [c for c in line if c["broken"] is not None]
    assert broken and all(c["broken"] == "diverged" and c["duration_s"] > 45.0 for c in broken)
    fine = e["refined"]["asmc"]
    sev = list(EFFECTS["friction"].severities)
    step = abs(sev[sev.index(broken[0]["severity"]) - 1] - broken[0]["severity"])
    assert fine["runs"] == 3 and fine["resolution"] == pytest.approx(step / 8)
    assert (
        broken[0]["severity"]
        <= fine["breaks"]
        < fine["holds"]
        <= sev[sev.index(broken[0]["severity"]) - 1]
    )
    assert "diverged at" in fine["why"]
    text = (options.out / "STRESS.md").read_text("utf-8")
    assert f"holds at {fine['holds']:.4g}, breaks at {fine['breaks']:.4g}" in text


@pytest.mark.slow
def test_the_motor_breaks_where_its_current_limit_is_reached(
    full: tuple[StressOptions, Any],
) -> None:
    """With 30 A the motor never reaches its limit; each run that breaks has a motor at its
    driver's limit (the peak current is the limit), and the bisection says so."""
    _, outcome = full
    e = outcome.report["effects"]["motor"]
    rows = db_rows(full[0].out / "motor")
    peak = {
        r["motor.current_limit"]: max(
            r["motor_current_peak_A_right"], r["motor_current_peak_A_left"]
        )
        for r in rows
    }
    assert peak[30.0] < 30.0
    broken = [c for c in e["runs"]["asmc"] if c["broken"] is not None]
    assert broken
    for c in broken:
        assert peak[c["severity"]] == pytest.approx(c["severity"], rel=1e-6)
    fine = e["refined"]["asmc"]
    assert fine is not None and fine["runs"] == 3
    assert "A at the" in fine["why"] or fine["kind"] == "diverged"


@pytest.mark.slow
def test_the_payload_costs_error_while_carried_and_none_after_the_release(
    full: tuple[StressOptions, Any],
) -> None:
    """The payload effect is judged over two windows: the 10 s before the last (carried,
    released 10 s before the end) and the last 10 s (after the release). 80 kg behind the
    axle raises the error while it is carried; once released the error is the unloaded
    run's again."""
    options, outcome = full
    e = outcome.report["effects"]["payload"]
    assert list(e["windows"]) == ["position_error_rms_before_last10s_m",
                                  "position_error_rms_last10s_m"]  # fmt: skip
    line = {c["severity"]: c for c in e["runs"]["asmc"]}
    none, heavy = line[0.0], line[80.0]
    carried = "position_error_rms_before_last10s_m"
    assert heavy[carried] > 1.1 * none[carried]
    after = "position_error_rms_last10s_m"
    assert heavy[after] == pytest.approx(none[after], rel=0.02)
    text = (options.out / "STRESS.md").read_text("utf-8")
    assert "the 10 s before the last 10 s (`position_error_rms_before_last10s_m`)" in text
