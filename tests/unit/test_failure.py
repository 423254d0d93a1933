"""Why a run failed, read off its result row: each of the four kinds from rows whose
numbers say it, and the run that did not fail."""

from __future__ import annotations

import math

from wmr_mujoco.sweep.failure import SPIN_HORIZON_S, SPIN_S, START_UP_S, why_failed


def test_a_divergence_after_start_up_wheel_spin_says_so() -> None:
    row = {
        "status": "diverged",
        "duration_s": 1.278,
        "divergence_reason": "position error",
        "slip_ratio_time_above_s_right": 1.265,
        "slip_ratio_time_above_s_left": 0.845,
    }
    why = why_failed(row)
    assert why is not None and why.kind == "start-up wheel spin"
    assert (
        "1.26 s in the first 2 s" in why.text and "diverged at 1.28 s: position error" in why.text
    )
    # within the horizon, only the start-up window's own metric says it
    soon = {**row, "duration_s": SPIN_HORIZON_S}
    assert why_failed(soon).kind == "diverged"  # type: ignore[union-attr]
    spun = {**soon, "start_up_slip_time_s_right": 0.5, "start_up_slip_time_s_left": 0.0}
    assert why_failed(spun).kind == "start-up wheel spin"  # type: ignore[union-attr]
    gripped = {**soon, "start_up_slip_time_s_right": SPIN_S / 2, "start_up_slip_time_s_left": 0.0}
    assert why_failed(gripped).kind == "diverged"  # type: ignore[union-attr]
    # a divergence later in the run is the tracking's, whatever the start did
    late = why_failed({**spun, "duration_s": 40.0})
    assert late is not None and late.kind == "diverged"
    assert late.text.endswith("(the start spun a wheel 0.5 s too)"), late.text
    assert START_UP_S == 2.0


def test_the_error_bound_and_the_motor_limit() -> None:
    row = {"status": "ok", "position_error_rms_last10s_m": 0.25,
           "motor_current_peak_A_right": 8.0, "motor_current_peak_A_left": 7.2}  # fmt: skip
    assert why_failed(row) is None  # no bound given: only divergences fail
    assert why_failed(row, max_error=0.3) is None
    why = why_failed(row, max_error=0.1)
    assert why is not None and why.kind == "error bound"
    assert why.text == "error bound: position_error_rms_last10s_m 0.25 m > 0.1 m"
    at_limit = why_failed(row, max_error=0.1, current_limit=8.0)
    assert at_limit is not None and at_limit.kind == "motor limit"
    assert at_limit.text.startswith("motor limit (8 A at the 8 A limit)")
    assert why_failed({**row, "motor.current_limit": 10.0}, max_error=0.1).kind == "error bound"  # type: ignore[union-attr]


def test_the_worst_window_counts_and_a_missing_one_is_skipped() -> None:
    row = {"status": "ok", "position_error_rms_last10s_m": 0.05,
           "position_error_rms_before_last10s_m": 0.12}  # fmt: skip
    windows = ("position_error_rms_before_last10s_m", "position_error_rms_last10s_m")
    why = why_failed(row, max_error=0.1, error_metrics=windows)
    assert why is not None and "position_error_rms_before_last10s_m 0.12 m" in why.text
    short = {**row, "position_error_rms_before_last10s_m": None}  # a run of 10 s or less
    assert why_failed(short, max_error=0.1, error_metrics=windows) is None
    none = {"status": "ok", "position_error_rms_last10s_m": math.nan}
    assert why_failed(none, max_error=0.1).kind == "error bound"  # type: ignore[union-attr]
    failed = why_failed({"status": "error", "error": "ValueError: x"}, max_error=0.1)
    assert failed is not None and failed.kind == "failed" and "ValueError: x" in failed.text


def test_a_run_s_summary_reads_as_its_row() -> None:
    """A summary holds pairs as ``[right, left]`` lists, a result row as two columns."""
    summary = {"diverged": True, "duration_s": 1.5, "divergence_reason": "torque bound",
               "slip_ratio_time_above_s": [0.0, 0.9]}  # fmt: skip
    why = why_failed(summary)
    assert why is not None and why.kind == "start-up wheel spin" and "0.9 s" in why.text
