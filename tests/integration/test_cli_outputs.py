"""What the CLI writes: `wmr model`, `wmr run` logs and figures, Ctrl-C, `wmr layout`, `wmr plot`.

Logs are checked with the independent `mcap` reader; when the Foxglove-compatibility
checker of shared/tools/mcap-check is installed (CI does it and sets WMR_MCAP_CHECK), the
log must pass it too.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import pytest
from mcap.reader import make_reader

from wmr_mujoco.model import mass_properties
from wmr_mujoco.params import RobotParams

WMR = [sys.executable, "-m", "wmr_mujoco.cli"]


def wmr(
    *args: str, cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*WMR, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout, check=False
    )


def test_wmr_model_writes_loadable_mjcf_with_eq2_mass(tmp_path: Path):
    out = tmp_path / "robot.xml"
    proc = wmr("model", "--set", "robot.m_c=45", "--set", "robot.d=0.1", "--caster", "swivel",
               "-o", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    model = mujoco.MjModel.from_xml_path(str(out))  # plain MuJoCo, no dm_control
    params = RobotParams(m_c=45.0, d=0.1)
    total, yaw = mass_properties(model)
    assert total == pytest.approx(params.m, rel=1e-9)
    assert yaw == pytest.approx(params.I, rel=1e-9)
    assert "eq. 2" in proc.stdout  # the mass-property table


def test_wmr_model_rejects_bad_keys(tmp_path: Path):
    proc = wmr("model", "--set", "robot.mc=45", "-o", str(tmp_path / "x.xml"))
    assert proc.returncode == 2 and "robot.mc" in proc.stderr and "Traceback" not in proc.stderr
    proc = wmr("model", "--set", "sim.dt=0.002", "-o", str(tmp_path / "x.xml"))
    assert proc.returncode == 2 and "robot." in proc.stderr
    assert not (tmp_path / "x.xml").exists()


def mcap_counts(path: Path) -> dict[str, int]:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None, "no summary: the file is not indexed"
    assert summary.chunk_indexes, "no chunk indexes"
    assert summary.statistics is not None
    by_id = {cid: ch.topic for cid, ch in summary.channels.items()}
    return {by_id[c]: n for c, n in summary.statistics.channel_message_counts.items()}


def foxglove_check(path: Path) -> None:
    checker = os.environ.get("WMR_MCAP_CHECK")
    if not checker or not shutil.which("node"):
        return
    proc = subprocess.run(["node", checker, str(path)], capture_output=True, text=True,
                          timeout=300, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:]


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run") / "out"
    proc = wmr("run", "paper-disturbance", "--set", "sim.duration=3", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def test_wmr_run_writes_an_indexed_log_with_every_channel(logged_run: Path):
    counts = mcap_counts(logged_run / "run.mcap")
    assert counts["/wmr/step"] == 3000  # control rate: 1 kHz for 3 s
    assert counts["/tf"] == 150  # display rate 50 Hz
    assert counts["/scene"] >= 1
    with (logged_run / "run.mcap").open("rb") as f:
        reader = make_reader(f)
        names = {m.name for m in reader.iter_metadata()}
        attachments = {a.name for a in reader.iter_attachments()}
    assert {"scenario", "robot", "controller", "versions"} <= names
    assert {"model.xml", "scenario.toml"} <= attachments
    foxglove_check(logged_run / "run.mcap")


def test_wmr_run_writes_the_figures_and_plot_redraws_them(logged_run: Path, tmp_path: Path):
    pngs = sorted((logged_run / "plots").glob("*.png"))
    assert len(pngs) >= 5
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    proc = wmr("plot", str(logged_run / "run.mcap"), "--out", str(tmp_path / "p"))
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (tmp_path / "p").glob("*.png")) == [p.name for p in pngs]


def test_wmr_plot_missing_log_exit_2(tmp_path: Path):
    proc = wmr("plot", str(tmp_path / "nope.mcap"))
    assert proc.returncode == 2 and "nope.mcap" in proc.stderr and "Traceback" not in proc.stderr


def test_wmr_layout_writes_json(tmp_path: Path):
    out = tmp_path / "layout.json"
    assert wmr("layout", "-o", str(out)).returncode == 0
    assert isinstance(json.loads(out.read_text()), dict)


def interrupted_run(out: Path, signum: int) -> tuple[subprocess.Popen[str], str]:
    """Start a long `wmr run`, send ``signum`` once it is writing its log, wait for it."""
    proc = subprocess.Popen(
        [*WMR, "run", "paper-disturbance", "--set", "sim.duration=600", "--no-plots",
         "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    log = out / "run.mcap"
    while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 300_000):
        time.sleep(0.1)
    assert log.exists(), "the run never started writing"
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=120)
    return proc, stderr


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl_c", "sigterm"])
def test_interrupt_keeps_an_indexed_log_and_a_summary(tmp_path: Path, signum: int):
    """Ctrl-C and SIGTERM: exit 130, summary.json says interrupted, log indexed and equal."""
    out = tmp_path / "interrupted"
    proc, stderr = interrupted_run(out, signum)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    steps = round(summary["duration_s"] * 1000)
    assert 0 < steps < 600_000
    counts = mcap_counts(out / "run.mcap")
    assert counts["/wmr/step"] == steps  # every recorded step, nothing half-written


def test_diverged_run_still_leaves_an_indexed_log(tmp_path: Path):
    out = tmp_path / "div"
    proc = wmr(
        "run", "paper-disturbance", "--plant", "analytic", "--set", "sim.duration=3",
        "--set", "controller.torque.realisation=naive", "--no-plots", "--out", str(out),
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] is True
    steps = round(summary["duration_s"] * 1000)
    assert 0 < steps < 3000
    assert mcap_counts(out / "run.mcap")["/wmr/step"] == steps


def test_wmr_recover_rebuilds_a_cut_log(logged_run: Path, tmp_path: Path):
    data = (logged_run / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])  # as if the disk filled up or power failed
    plot = wmr("plot", str(cut), "--out", str(tmp_path / "p"))
    assert plot.returncode == 2 and "wmr recover" in plot.stderr
    assert "Traceback" not in plot.stderr
    fixed = tmp_path / "fixed.mcap"
    proc = wmr("recover", str(cut), "-o", str(fixed))
    assert proc.returncode == 0, proc.stderr
    counts = mcap_counts(fixed)
    assert 0 < counts["/wmr/step"] < 3000
    assert wmr("plot", str(fixed), "--out", str(tmp_path / "q")).returncode == 0
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not a log")
    bad = wmr("recover", str(garbage), "-o", str(tmp_path / "g.mcap"))
    assert bad.returncode == 2 and "not an MCAP file" in bad.stderr
    assert not (tmp_path / "g.mcap").exists()


def test_wmr_run_plain_loop_gives_the_same_summary(tmp_path: Path):
    """--plain-loop runs the Python step loop; the summary's numbers are the compiled loop's."""
    args = ["run", "paper-disturbance", "--set", "sim.duration=1", "--no-plots"]
    fast = wmr(*args, "--out", str(tmp_path / "fast"))
    plain = wmr(*args, "--out", str(tmp_path / "plain"), "--plain-loop")
    assert fast.returncode == plain.returncode == 0, fast.stderr + plain.stderr
    a = json.loads((tmp_path / "fast" / "summary.json").read_text())
    b = json.loads((tmp_path / "plain" / "summary.json").read_text())
    timing = {"wall_time_s", "real_time_factor"}
    assert {k: v for k, v in a.items() if k not in timing} == {
        k: v for k, v in b.items() if k not in timing
    }


def test_every_help_page_prints() -> None:
    """``wmr --help`` and ``wmr COMMAND --help`` print their usage and exit 0 (argparse
    expands each help as a %-format: a bare ``%`` in one ended ``wmr --help`` in exit 3)."""
    from wmr_mujoco.cli.commands import REGISTRY

    top = wmr("--help")
    assert top.returncode == 0, top.stderr
    assert "usage: wmr" in top.stdout and "95 % intervals" in top.stdout
    for command in REGISTRY:
        page = wmr(command.name, "--help")
        assert page.returncode == 0, (command.name, page.stderr)
        assert page.stdout.startswith(f"usage: wmr {command.name}"), command.name
