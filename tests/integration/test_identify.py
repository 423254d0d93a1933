"""``wmr identify`` and ``wmr batch --identify`` on real MuJoCo runs, against the truth the
log holds (``truth``: m, I about P0, d per step).

Measured (``python scripts/identify_accuracy.py``, deterministic): on the bundled 60 s
paper runs on MuJoCo the errors are m 5.7e-6 and 5.4e-6 relative, I 1.5e-5 and 1.0e-6,
d 0.10 and 0.07 mm, against targets of 2 %, 5 % and 5 mm; the bounds below are the targets
and, beside them, ten times what is measured, so that a regression far inside the targets
still shows. Every command runs as a real process; the logs are real MCAP files.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.writer import Writer

from wmr_mujoco import config, runner
from wmr_mujoco.analysis import identify_sysid
from wmr_mujoco.analysis.identify import identify, quadrature_of
from wmr_mujoco.analysis.identify_report import FIGURES, identify_log
from wmr_mujoco.recording import McapRecorder, load
from wmr_mujoco.signals import COLUMNS
from wmr_mujoco.sweep import BatchOptions, run_batch

WMR = [sys.executable, "-m", "wmr_mujoco.cli"]
PNG = b"\x89PNG\r\n\x1a\n"


def wmr(*args: str | Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*WMR, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, check=False)  # fmt: skip


def one_error_line(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Exit 2, one line on stderr (``wmr identify: error: ...``) holding the needles."""
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wmr identify: error: "), proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def run_log(root: Path, name: str, scenario: str, *sets: str) -> Path:
    out = root / name
    overrides = [a for s in sets for a in ("--set", s)]
    proc = wmr("run", scenario, "--no-plots", "--out", out, *overrides)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out / "run.mcap"


@pytest.fixture(scope="module")
def paper_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Rigid casters: the refinement needs them (sprung ones: every state is not logged)."""
    return run_log(tmp_path_factory.mktemp("identify"), "paper", "paper-disturbance",
                   "sim.duration=20", "robot.suspension=rigid")  # fmt: skip


@pytest.fixture(scope="module")
def drop_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``payload-drop`` to 40 s: 20 kg carried 0.3 m behind the axle until 30 s."""
    return run_log(tmp_path_factory.mktemp("drop"), "drop", "payload-drop", "sim.duration=40",
                   "robot.suspension=rigid")  # fmt: skip


def within_target(name: str, estimate: float, truth: float) -> bool:
    return {
        "m": abs(estimate / truth - 1) <= 0.02,
        "I": abs(estimate / truth - 1) <= 0.05,
        "d": abs(estimate - truth) <= 0.005,
    }[name]


# --------------------------------------------------------------------------- 1. the report
def test_identify_writes_the_estimates_beside_truth_and_d_hat(paper_log: Path, tmp_path: Path):
    out = tmp_path / "id"
    proc = wmr("identify", paper_log, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "sysid" in proc.stdout and "excitation sufficient" in proc.stdout
    report = json.loads((out / "identify.json").read_text())
    truth = load(paper_log).signals()["truth"][0]
    d_hat_end = float(load(paper_log).signals()["d_hat"][-1])
    for i, name in enumerate(("m", "I", "d")):
        e = report[name]
        assert e["truth"] == pytest.approx(truth[i], rel=1e-12)
        assert e["identified"] and within_target(name, e["estimate"], e["truth"]), e
        low, high = e["ci95"]
        assert low < e["estimate"] < high
    assert report["d"]["adaptive"] == pytest.approx(d_hat_end, rel=1e-12)
    assert report["m"]["adaptive"] is None
    assert report["condition_number"] < 10 and report["excitation"]["sufficient"]
    assert set(report["d"]["by_line"]) == {"force_line", "moment_line"}
    assert report["window_s"] == [0.0, pytest.approx(19.999)]
    md = (out / "identify.md").read_text()
    assert "| d (m) |" in md and "condition number" in md
    for name in FIGURES:
        data = (out / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000, name
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]
    refined = report["refinement"]
    if identify_sysid.SYSID is None:
        assert refined["line"] == identify_sysid.UNAVAILABLE and not refined["ran"]
        return
    # On the MuJoCo model itself the departure of the plant from eq. 2 is gone: measured
    # errors m 8e-9 kg, I 4e-7 kg m^2, d 2e-8 m on 60 s (against 2e-4, 3e-4, 1e-4 m linear).
    assert refined["ran"] and len(refined["segments_s"]) >= 5, refined["line"]
    for name, limit in (("m", 1e-5), ("I", 1e-5), ("d", 1e-6)):
        e = refined["estimates"][name]
        assert abs(e["error"]) < limit, (name, e)
        assert abs(e["error"]) < abs(report[name]["error"]), name
    assert "open-loop segments" in proc.stdout


def test_without_the_sysid_extra_the_report_says_so_in_one_line(
    paper_log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(identify_sysid, "SYSID", None)  # as an install without the extra
    report = identify_log(paper_log, tmp_path / "id")
    assert report["refinement"]["line"] == identify_sysid.UNAVAILABLE
    assert not report["refinement"]["ran"] and report["refinement"]["estimates"] == {}
    assert identify_sysid.UNAVAILABLE in (tmp_path / "id" / "identify.md").read_text()
    assert report["d"]["identified"]  # the linear fit alone


@pytest.mark.skipif(identify_sysid.SYSID is None, reason="needs pip install 'wmr-mujoco[sysid]'")
def test_the_refinement_says_why_it_does_not_run(drop_log: Path, tmp_path: Path) -> None:
    analytic = run_log(tmp_path, "analytic", "paper-disturbance", "sim.plant=analytic",
                       "sim.duration=3")  # fmt: skip
    for log, why in ((analytic, "the log is of the analytic plant"),
                     (drop_log, "the model has bodies beyond the robot's")):  # fmt: skip
        line = identify_log(log, tmp_path / log.parent.name)["refinement"]["line"]
        assert line.startswith("refinement with mujoco.sysid: not run (") and why in line, line
    sprung = run_log(tmp_path, "sprung", "paper-disturbance", "sim.duration=3")
    line = identify_log(sprung, tmp_path / "s")["refinement"]["line"]
    assert identify_sysid.SPRUNG in line, line
    log = run_log(tmp_path, "short", "paper-disturbance", "sim.duration=3",
                  "robot.suspension=rigid")  # fmt: skip
    asked = identify_log(log, tmp_path / "x", params=("m", "I"))["refinement"]["line"]
    assert "it adjusts m, I and d together" in asked


@pytest.mark.parametrize("scenario", ["paper-disturbance", "paper-uncertain"])
def test_the_bundled_paper_runs_meet_the_targets(scenario: str) -> None:
    scn = config.load(scenario)
    outcome = runner.run(scn, log=False, progress=False)
    sig = outcome.result.signals
    assert sig is not None
    q = quadrature_of(outcome.result.plant, scn.sim.substeps())
    result = identify(sig, scn.robot, scn.sim.control_dt, quadrature=q)
    m, inertia, d = (result.estimates[k] for k in ("m", "I", "d"))
    assert m.truth == scn.robot.m
    assert inertia.truth == pytest.approx(scn.robot.I, rel=1e-12)
    for e in (m, inertia, d):
        assert e.identified and within_target(e.name, e.estimate, e.truth), e
    # Ten times the measured errors (module docstring).
    assert abs(m.estimate / m.truth - 1) < 1e-4
    assert abs(inertia.estimate / inertia.truth - 1) < 2e-4
    assert abs(d.estimate - d.truth) < 1e-3
    # The adaptive estimate of eq. 10 does not converge to d; the identification does.
    assert abs(d.adaptive - d.truth) > 0.3  # type: ignore[operator]


# --------------------------------------------------------------------------- 2. not identifiable
def test_a_path_that_never_turns_does_not_identify_d_and_the_report_says_so(tmp_path: Path):
    straight = ("reference.kind=line", "reference.start=[0.0, 0.0]", "reference.heading=0.0")
    log = run_log(tmp_path, "straight", "paper-nominal", *straight, "sim.duration=8")
    proc = wmr("identify", log, "--out", tmp_path / "id")
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "id" / "identify.json").read_text())
    assert report["m"]["identified"] and within_target("m", report["m"]["estimate"], 32.0)
    for name in ("I", "d"):
        e = report[name]
        assert not e["identified"] and e["estimate"] is None, e
        assert "not identifiable: the data do not excite it" in e["note"]
    assert not report["excitation"]["sufficient"] and report["condition_number"] > 1e6
    assert "INSUFFICIENT" in proc.stdout
    assert "not identifiable" in (tmp_path / "id" / "identify.md").read_text()


def test_a_window_too_short_identifies_nothing_and_says_why(paper_log: Path, tmp_path: Path):
    proc = wmr("identify", paper_log, "--window", "10:10.05", "--out", tmp_path / "id")
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "id" / "identify.json").read_text())
    for name in ("m", "I", "d"):
        assert not report[name]["identified"]
        assert report[name]["note"].startswith("window too short: 50 rolling control period(s)")


# --------------------------------------------------------------------------- 3. a change
def test_windows_before_and_after_the_release_find_both_plants(drop_log: Path, tmp_path: Path):
    found = {}
    for label, window in (("carried", "1:29.9"), ("released", "30.5:40")):
        out = tmp_path / label
        proc = wmr("identify", drop_log, "--window", window, "--out", out)
        assert proc.returncode == 0, proc.stderr
        found[label] = json.loads((out / "identify.json").read_text())
    carried, released = found["carried"], found["released"]
    assert carried["m"]["truth"] == pytest.approx(52.0) and released["m"]["truth"] == 32.0
    assert carried["d"]["truth"] == pytest.approx(0.06, abs=1e-3)
    assert released["d"]["truth"] == pytest.approx(0.3, abs=1e-9)
    for report in found.values():
        for name in ("m", "I", "d"):
            e = report[name]
            assert e["identified"] and within_target(name, e["estimate"], e["truth"]), e
    # The whole log mixes the two plants: the report says the truth changed inside it.
    whole = wmr("identify", drop_log, "--out", tmp_path / "whole")
    assert whole.returncode == 0, whole.stderr
    report = json.loads((tmp_path / "whole" / "identify.json").read_text())
    assert "the logged truth changes within the window (32 to 52)" in report["m"]["note"]


@pytest.mark.parametrize(
    ("window", "needle"),
    [("30:80", "outside the log; the log runs from 0 to 40 s"), ("-5:10", "outside the log"),
     ("12:12", "the window is of zero length"), ("20:10", "ends before it starts"),
     ("abc", "expected T0:T1")],
)  # fmt: skip
def test_a_window_outside_the_log_exits_2_and_writes_nothing(
    drop_log: Path, tmp_path: Path, window: str, needle: str
) -> None:
    out = tmp_path / "out"
    one_error_line(wmr("identify", drop_log, f"--window={window}", "--out", out), needle)
    assert not out.exists()


# --------------------------------------------------------------------------- 6. hostile logs
def other_programs_mcap(path: Path) -> Path:
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema(name="x", encoding="jsonschema", data=b"{}")
        cid = w.register_channel(topic="/foo", message_encoding="json", schema_id=sid)
        for i in range(20):
            w.add_message(cid, log_time=i, data=b'{"a": 1}', publish_time=i)
        w.finish()
    return path


def nan_rows_log(good: Path, path: Path) -> Path:
    """The log ``good`` written again, its velocity NaN over 10 steps at t = 5 s."""
    log = load(good)
    rows = log.rows.copy()
    rows[5000:5010, COLUMNS["v"]] = math.nan
    keep = {k: v for k, v in log.metadata.items() if k not in ("versions", "wmr.recording")}
    files = {k: v for k, v in log.attachments.items() if k != "model.xml"}
    with McapRecorder(path, model_xml=log.attachments["model.xml"].decode(), metadata=keep,
                      attachments=files) as rec:  # fmt: skip
        rec.record_rows(rows)
    return path


@pytest.mark.parametrize("kind", ["not_wmr", "cut_short", "empty", "nan_rows", "zero_window"])
def test_hostile_input_is_one_line_exit_2_and_nothing_written(
    kind: str, paper_log: Path, tmp_path: Path
) -> None:
    bad, extra = tmp_path / f"{kind}.mcap", []
    needles: list[str] = []
    if kind == "not_wmr":
        other_programs_mcap(bad)
        needles = ["not a wmr-mujoco log"]
    elif kind == "cut_short":
        data = paper_log.read_bytes()
        bad.write_bytes(data[: len(data) // 2])
        needles = ["wmr recover"]
    elif kind == "empty":
        bad.write_bytes(b"")
        needles = ["empty file"]
    elif kind == "nan_rows":
        nan_rows_log(paper_log, bad)
        needles = ["signal 'v' is not finite in 10 row(s)", "t = 5 s"]
    else:
        bad, extra, needles = paper_log, ["--window", "5:5"], ["zero length"]
    out = tmp_path / "out"
    one_error_line(wmr("identify", bad, "--out", out, *extra), str(bad) if kind != "zero_window"
                   else "--window", *needles)  # fmt: skip
    assert not out.exists()
    if kind == "nan_rows":  # a window without the NaN rows still identifies the plant
        ok = wmr("identify", bad, "--window", "6:20", "--out", out)
        assert ok.returncode == 0, ok.stderr
        assert json.loads((out / "identify.json").read_text())["m"]["identified"]


def test_unknown_parameters_are_refused(paper_log: Path, tmp_path: Path) -> None:
    one_error_line(wmr("identify", paper_log, "--params", "m,mass", "--out", tmp_path / "o"),
                   "unknown parameter 'mass'", "known: m,I,d,damping,bias")  # fmt: skip
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- 4. batch
VARY = ("--vary", "robot.m_c=25,40", "--vary", "robot.d=0.1,0.3")


def identify_columns(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k.startswith("identify_")} for r in rows]


def test_batch_identify_adds_the_estimates_to_each_row_and_to_the_heat_maps(tmp_path: Path):
    out = tmp_path / "batch"
    proc = wmr("batch", "paper-disturbance", *VARY, "--set", "sim.duration=4", "--identify",
               "--workers", "2", "--out", out)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    for r in rows:
        m_c, d = float(r["robot.m_c"]), float(r["robot.d"])
        assert float(r["identify_m_kg"]) == pytest.approx(m_c + 2.0, rel=1e-4)
        assert float(r["identify_d_m"]) == pytest.approx(d, abs=1e-3)
        assert abs(float(r["identify_d_error_m"])) < 1e-3
        assert r["identify_d_identified"] == "1" and float(r["identify_condition_number"]) < 10
    plots = {p.name for p in (out / "plots").iterdir()}
    assert {
        "heatmap_identify_d_error_m.png",
        "heatmap_identify_condition_number.png",
        "heatmap_identify_m_error_kg.png",
        "heatmap_position_error_rms_last10s_m.png",
    } <= plots


def test_a_batch_without_identify_has_no_identification(tmp_path: Path) -> None:
    opts = BatchOptions(scenario="paper-disturbance", vary=["robot.m_c=25,40"],
                        sets=["sim.duration=1"], out=tmp_path / "b", executor="inline",
                        plots=False)  # fmt: skip
    rows = run_batch(opts).summary
    with (tmp_path / "b" / "results.csv").open() as f:
        header = next(csv.reader(f))
    assert rows["counts"]["ok"] == 2 and not [c for c in header if c.startswith("identify_")]


def test_batch_identify_gives_the_same_rows_inline_and_on_dask(
    dask_cluster: str, tmp_path: Path
) -> None:
    rows = {}
    for where in ("inline", "dask"):
        opts = BatchOptions(
            scenario="paper-uncertain", vary=["robot.d=0.1,0.25"], sets=["sim.duration=2"],
            out=tmp_path / where, plots=False, identify=True,
            **({"scheduler": dask_cluster} if where == "dask" else {"executor": "inline"}),
        )  # fmt: skip
        run_batch(opts)
        with (tmp_path / where / "results.csv").open() as f:
            rows[where] = identify_columns(list(csv.DictReader(f)))
    assert rows["inline"] == rows["dask"]
    assert [float(r["identify_d_m"]) for r in rows["dask"]] == pytest.approx([0.1, 0.25], abs=1e-3)
    assert np.isfinite([float(r["identify_I_kgm2"]) for r in rows["dask"]]).all()
