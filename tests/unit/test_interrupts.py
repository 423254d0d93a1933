"""Ctrl-C while a run steps is noted and acted on between chunks (wmr_mujoco/interrupts.py)."""

from __future__ import annotations

import json
import os
import signal

from wmr_mujoco import config, runner
from wmr_mujoco.interrupts import begin_process, held_interrupts, pass_on, stop_on_first


def test_a_signal_inside_the_block_is_noted_not_raised() -> None:
    with held_interrupts() as interrupt:
        assert interrupt() is None
        os.kill(os.getpid(), signal.SIGINT)  # delivered at once to this (the main) thread
        assert interrupt() == signal.SIGINT  # noted; no KeyboardInterrupt
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_blocks_nest_and_share_what_they_noted() -> None:
    with held_interrupts() as outer:
        os.kill(os.getpid(), signal.SIGTERM)
        with held_interrupts() as inner:
            assert inner() == signal.SIGTERM  # noted before the inner block opened
        assert outer() == signal.SIGTERM


def test_an_interrupt_during_set_up_stops_the_run_before_its_first_step() -> None:
    """Noted while the run was being prepared: the run starts, sees it, and stops at once."""
    scn = config.load("paper-disturbance", ["sim.duration=5"])
    with held_interrupts():
        os.kill(os.getpid(), signal.SIGINT)
        result = runner.run(scn, log=False).result
    assert result.interrupted and len(result) == 0
    assert result.summary.interrupted is True


class _CtrlCAt:
    """A recorder that gets a Ctrl-C as it takes row ``steps`` of the run."""

    def __init__(self, steps: int) -> None:
        self.steps = steps
        self.rows = 0

    def record_rows(self, rows: object) -> None:
        self.rows += len(rows)  # type: ignore[arg-type]
        if self.rows == self.steps:
            os.kill(os.getpid(), signal.SIGINT)


def test_an_interrupt_mid_run_keeps_the_steps_run_so_far() -> None:
    # The Ctrl-C lands as the third chunk's rows are taken, whatever the machine's speed
    # (a timer at 1.5 s once fired before a loaded machine had run the first chunk).
    scn = config.load("paper-disturbance", ["sim.duration=600"])
    mid = _CtrlCAt(3000)
    result = runner.run(scn, log=False, extra_recorders=[mid]).result
    assert result.interrupted and not result.diverged
    # Whole chunks: the interrupt is taken between them, before the fourth.
    assert len(result) == mid.rows == 3000
    assert result.summary.duration_s == len(result) * 1e-3


def test_an_interrupt_after_the_last_step_keeps_the_run_and_reaches_the_caller(
    tmp_path: object,
) -> None:
    """Noted after the last step (as its last rows are recorded): the run is whole and
    its summary written, and the Ctrl-C is not lost: it reaches the caller (a batch run in
    this process stops there instead of going on)."""
    from pathlib import Path

    out = Path(str(tmp_path)) / "run"
    late = _CtrlCAt(500)  # the last row
    scn = config.load("paper-disturbance", ["sim.duration=0.5"])
    try:
        runner.run(scn, out, log=False, extra_recorders=[late])
    except KeyboardInterrupt:
        pass
    else:
        raise AssertionError("the Ctrl-C noted after the last step was lost")
    assert late.rows == 500
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is False and summary["duration_s"] == 0.5


def test_under_stop_on_first_one_ctrl_c_stops_and_the_ones_after_it_are_dropped() -> None:
    """A key held down: with ``wmr``'s handler the first Ctrl-C raises, the next ones (which
    used to raise in the cleanup, or in a finaliser as "Exception ignored") do not; a
    signal noted by a run counts as the first."""
    previous = signal.signal(signal.SIGINT, stop_on_first)
    try:
        begin_process()
        raised = 0
        for _ in range(3):
            try:
                os.kill(os.getpid(), signal.SIGINT)
            except KeyboardInterrupt:
                raised += 1
        assert raised == 1
        begin_process()
        with held_interrupts() as interrupt:
            os.kill(os.getpid(), signal.SIGINT)
        assert interrupt() == signal.SIGINT
        os.kill(os.getpid(), signal.SIGINT)  # after the run that acted on it: dropped
        try:
            pass_on(signal.SIGINT)  # noted but not acted on: it stops the caller after all
        except KeyboardInterrupt:
            pass
        else:
            raise AssertionError("pass_on did not deliver the signal")
    finally:
        signal.signal(signal.SIGINT, previous)
        begin_process()
