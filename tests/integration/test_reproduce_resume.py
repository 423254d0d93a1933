"""An interrupted ``wmr reproduce`` can be completed: ``--resume`` keeps every whole run,
runs the others again and writes the report a run through would have written.

A real SIGINT to a real reproduction (12 s runs, the shortest the claims allow), then the
resume, compared number for number with a reproduction that ran through.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from wmr_mujoco import cli
from wmr_mujoco.analysis import report as rep

DURATION = 12.0
#: What differs between two reproductions of the same cases: when, by what, how fast.
MACHINE = ("date", "versions", "command", "wall_time_s", "real_time_factor")


def comparable(x: Any) -> Any:
    """``x`` without the entries of :data:`MACHINE` (recursively)."""
    if isinstance(x, dict):
        return {k: comparable(v) for k, v in x.items() if k not in MACHINE}
    if isinstance(x, list):
        return [comparable(v) for v in x]
    return x


def test_an_interrupted_reproduction_is_completed_by_resume(tmp_path: Path):
    cut = tmp_path / "cut"
    code = (
        "from pathlib import Path; from wmr_mujoco.analysis.report import reproduce; "
        f"reproduce(Path({str(cut)!r}), duration={DURATION})"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    third = cut / "runs" / f"{rep.CASES[1].label}-mujoco"
    deadline = time.monotonic() + 300
    while not (third / "run.mcap").exists():  # two runs done, the third one running
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=300)
    assert proc.returncode != 0 and not (cut / "REPORT.md").exists()
    first = cut / "runs" / "i-mujoco" / "run.mcap"
    stamp = first.stat().st_mtime_ns
    assert (
        json.loads((cut / "runs" / "i-mujoco" / "summary.json").read_text())["interrupted"] is False
    )

    report = rep.reproduce(cut, duration=DURATION, resume=True)
    assert report == cut / "REPORT.md"
    assert first.stat().st_mtime_ns == stamp  # kept, not run again
    assert json.loads((third / "summary.json").read_text())["duration_s"] == DURATION

    through = tmp_path / "through"
    rep.reproduce(through, duration=DURATION)
    resumed = json.loads((cut / "reproduce.json").read_text())
    whole = json.loads((through / "reproduce.json").read_text())
    assert comparable(resumed) == comparable(whole)  # every number, every verdict


def test_an_earlier_reproduction_is_refused_naming_resume(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    (tmp_path / "r" / "runs").mkdir(parents=True)
    assert cli.main(["reproduce", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"wmr reproduce: error: refusing to overwrite an earlier reproduction: "
        f"{tmp_path / 'r' / 'runs'} exists (complete one cut short with --resume)\n"
    )
