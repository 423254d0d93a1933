"""Ctrl-C reaches a slow Python controller's run within a step, not at the end of its chunk.

A Python plugin that takes a few milliseconds a step runs interpreted; a chunk of the step
loop is a thousand steps. The run must stop at the step where Ctrl-C is noted, keep every
row run, and say it was interrupted. The test counts steps, not seconds: the controller
writes how many periods it has computed, the signal is sent once it has computed twenty.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

SLOW_RUN = """
import json, sys, time
from pathlib import Path
from wmr_mujoco import config, runner
from wmr_mujoco.sim import simulate

count = Path(sys.argv[1])

class Slow:
    name = "slow"

    def __init__(self, inner):
        self.inner, self.calls = inner, 0

    def reset(self, dt):
        self.inner.reset(dt)

    def compute(self, t, pose, v, ref):
        self.calls += 1
        count.write_text(str(self.calls))
        time.sleep(0.005)
        return self.inner.compute(t, pose, v, ref)

    def adaptive_state(self):
        return {}

scn = config.load("paper-disturbance", ["sim.duration=5"])
parts = runner.build(scn)
result = simulate(parts.plant, Slow(parts.controller), parts.reference, parts.disturbance,
                  scn.sim)
print(json.dumps({"steps": result.steps, "interrupted": result.interrupted,
                  "rows": len(result.signals.rows), "calls": int(count.read_text())}))
"""


def test_ctrl_c_stops_a_slow_python_controller_within_a_step(tmp_path: Path) -> None:
    count = tmp_path / "calls"
    proc = subprocess.Popen([sys.executable, "-c", SLOW_RUN, str(count)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        if count.exists() and count.read_text().strip() and int(count.read_text()) >= 20:
            break
        time.sleep(0.01)
    sent_at = int(count.read_text())
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    done = json.loads(out.strip().splitlines()[-1])
    assert done["interrupted"] is True
    # Stopped at the step where the signal was noted: a few periods after it was sent (the
    # one being computed, and the sleep), not at the chunk's thousandth.
    assert sent_at <= done["steps"] <= sent_at + 5, (sent_at, done)
    assert done["rows"] == done["steps"] == done["calls"]
