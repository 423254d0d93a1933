"""``wmr stress`` (issue 14, point 7): every built-in controller over graded severities of
each effect, on the batch engine, and its report.

Known truths: the report is what the batches' databases hold (a run's error and status
cell by cell), the breakdown is the first severity whose run diverged or missed the stated
error, a resumed stress run runs nothing again, and the same plan runs on a real Dask
cluster with the same numbers as on the local pool.
"""

from __future__ import annotations

import json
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
    TRACKING,
    Breakdown,
    Cell,
    StressOptions,
    _breakdown,
    batch_options,
    figure_names,
    run_stress,
)

# Short runs on the MuJoCo plant: a stress run's numbers, not its conclusions.
SHORT = 3.0


def test_the_breakdown_is_the_first_severity_that_diverges_or_misses_the_error() -> None:
    err = TRACKING.name
    ok = ("ok", {err: 0.05}, None)
    bad = ("ok", {err: 0.2}, None)
    div = ("diverged", {err: math.nan}, None)
    late = ("diverged", {err: math.nan}, 12.5)

    def line(*cells: tuple[str, dict[str, float], float | None]) -> list[Cell]:
        return [Cell(i, status, values, None, at) for i, (status, values, at) in enumerate(cells)]

    assert _breakdown(line(ok, ok, ok), 0.1) == Breakdown(None, "holds")
    assert _breakdown(line(ok, bad, div), 0.1) == Breakdown(1, "error > 0.1 m")
    assert _breakdown(line(ok, div, bad), 0.1) == Breakdown(1, "diverged")
    assert _breakdown(line(late), 0.1) == Breakdown(0, "diverged at 12.5 s")
    assert _breakdown(line(ok, bad), 0.3) == Breakdown(None, "holds")
    nan = ("ok", {err: math.nan}, None)
    assert _breakdown(line(nan), 0.1).severity == 0  # no number is no pass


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
        report = outcome.report.effects[name]
        for r in rows:
            line = report.runs[r["controller.type"]]
            (cell,) = [c for c in line if c.severity == r[effect.key]]
            assert cell.status == r["status"]
            want = r["position_error_rms_last10s_m"]
            if r["status"] == "ok":
                assert cell.tracking == want
                peak = max(r["torque_peak_Nm_right"], r["torque_peak_Nm_left"])
                assert cell.values["torque_peak_Nm"] == peak
                assert cell.values["torque_energy_N2m2_s"] == r["torque_energy_N2m2_s"]
        for ctrl, line in report.runs.items():
            assert report.breakdown[ctrl] == _breakdown(line, options.max_error)
    held = json.loads((options.out / "stress.json").read_text("utf-8"))
    for name, e in outcome.report.effects.items():  # stress.json is the report
        want_b = {c: {"severity": b.severity, "how": b.how} for c, b in e.breakdown.items()}
        assert held["effects"][name]["breakdown"] == want_b
    text = (options.out / "STRESS.md").read_text("utf-8")
    assert "## First severity at which each controller breaks" in text
    assert "| `asmc` |" in text and "## encoder:" in text


def test_the_slope_reaches_the_wheels_and_the_encoder_quantization_the_torques(
    small: tuple[StressOptions, Any],
) -> None:
    """The grading acts: peak torque grows with the slope (gravity's pull), and the
    coarsest encoder chatters more than exact velocities."""
    _, outcome = small
    slope = outcome.report.effects["slope"].runs["asmc"]
    ok = [c for c in slope if c.status == "ok"]
    assert ok[-1].values["torque_peak_Nm"] > ok[0].values["torque_peak_Nm"]
    enc = outcome.report.effects["encoder"].runs["asmc"]
    assert enc[-1].values["chattering_index"] > 5 * enc[0].values["chattering_index"]


def test_a_resumed_stress_run_runs_nothing_again(small: tuple[StressOptions, Any]) -> None:
    options, outcome = small
    ran: list[int] = []

    def counting(opts: BatchOptions) -> Any:
        result = run_batch(opts)
        ran.append(result.ran)
        return result

    again = run_stress(StressOptions(**{**vars(options), "resume": True}), batch=counting)
    assert ran == [0, 0]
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
