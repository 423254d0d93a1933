"""Save, then check, the rows and summaries of every bundled scenario on both plants.

    python scripts/same_numbers.py save DIR     # before a change: writes DIR/*.npz, *.json
    python scripts/same_numbers.py check DIR    # after it: compares, prints the largest
                                                # difference of each case, exits 1 if any
                                                # exceeds the tolerance
    python scripts/same_numbers.py fingerprint  # rewrites tests/data/same_numbers.json, the
                                                # short fingerprint that
                                                # tests/integration/test_same_numbers.py
                                                # holds every bundled scenario to

A refactoring of the step loop must not change a number. "Save" runs every bundled
scenario at its own duration on the MuJoCo and the analytic plant, plus controller and
sensor variants (every torque law and realisation, sensor noise and delay, a control period
of two physics steps), and stores every logged signal and the summary (wall-clock fields
aside). "Check" runs the same cases with the code of the working tree and compares them
signal by signal with the tolerance ``|a - b| <= 1e-12 max(1, |a|)``, NaN equal to NaN.
Signals that exist on only one side are listed, not compared: later work may add signals.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from wmr_mujoco import config, runner

TOLERANCE = 1e-12
TIMING = ("wall_time_s", "real_time_factor")

VARIANTS: dict[str, tuple[str, list[str]]] = {
    "smc": ("paper-disturbance", ["controller.type=smc"]),
    "smc_boundary-printed": (
        "paper-disturbance",
        ["controller.type=smc_boundary", "controller.kinematic.d_hat_law=printed"],
    ),
    "computed_torque": ("paper-disturbance", ["controller.type=computed_torque"]),
    "computed_torque-ki-saturated": (
        "paper-uncertain",
        [
            "controller.type=computed_torque",
            "controller.torque.ki=[2.0, 2.0]",
            "controller.torque.tau_max=8",
        ],
    ),
    "drop-saturated": (
        "paper-nominal",
        ["controller.torque.realisation=drop", "controller.torque.tau_max=3"],
    ),
    "filtered": ("circle", ["controller.torque.realisation=filtered"]),
    "naive-diverges": ("paper-disturbance", ["controller.torque.realisation=naive"]),
    "fixed-d_hat": ("paper-disturbance", ["controller.kinematic.d_hat_law=fixed"]),
    "sensor-noise": (
        "paper-disturbance",
        ["sim.sensor.pose_noise=[0.001, 0.001, 0.002]", "sim.sensor.velocity_noise=[0.01, 0.02]"],
    ),
    "sensor-delay": ("paper-disturbance", ["sim.sensor.delay=0.003"]),
    "sensor-delay-noise-smc": (
        "figure-eight",
        [
            "controller.type=smc",
            "sim.sensor.delay=0.002",
            "sim.sensor.velocity_noise=[0.01, 0.01]",
        ],
    ),
    "control-period-2": ("paper-disturbance", ["sim.control_dt=0.002"]),
    "swivel-wide": ("paper-uncertain", ["robot.caster=swivel", "robot.wheel=wide"]),
    "position-bound": ("paper-disturbance", ["sim.max_position_error=0.2"]),
}
VARIANT_DURATION = 10.0


def cases() -> dict[str, tuple[str, list[str], str]]:
    """Case name -> (scenario, --set items, plant)."""
    out: dict[str, tuple[str, list[str], str]] = {}
    for name in config.bundled_names():
        for plant in ("mujoco", "analytic"):
            out[f"{name}-{plant}"] = (name, [], plant)
    for name, (base, sets) in VARIANTS.items():
        for plant in ("mujoco", "analytic"):
            if plant == "analytic" and any(s.startswith("robot.caster") for s in sets):
                continue  # an MJCF variant: the analytic plant has no casters
            out[f"{name}-{plant}"] = (base, [f"sim.duration={VARIANT_DURATION}", *sets], plant)
    return out


def run_case(name: str, sets: list[str], plant: str) -> tuple[dict[str, np.ndarray], dict]:
    scn = config.load(name, sets)
    outcome = runner.run(scn, None, plant=plant, log=False)
    signals = {k: np.asarray(v) for k, v in outcome.result.signals.items()}
    summary = {k: v for k, v in outcome.summary.as_json().items() if k not in TIMING}
    return signals, summary


def _flat(x: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(x, dict):
        for k, v in x.items():
            _flat(v, f"{prefix}.{k}" if prefix else k, out)
    elif isinstance(x, list):
        for i, v in enumerate(x):
            _flat(v, f"{prefix}[{i}]", out)
    else:
        out[prefix] = x


def _diff(a: np.ndarray, b: np.ndarray) -> float:
    """Largest ``|a - b| / max(1, |a|)``, NaN where exactly one side is NaN."""
    if a.shape != b.shape:
        return math.inf
    both_nan = np.isnan(a) & np.isnan(b)
    err = np.abs(a - b) / np.maximum(1.0, np.abs(a))
    err = np.where(both_nan, 0.0, err)
    return float(np.nanmax(np.where(np.isnan(err), math.inf, err))) if err.size else 0.0


def save(folder: Path) -> int:
    folder.mkdir(parents=True, exist_ok=True)
    for case, (name, sets, plant) in cases().items():
        signals, summary = run_case(name, sets, plant)
        np.savez_compressed(folder / f"{case}.npz", **signals)
        (folder / f"{case}.json").write_text(json.dumps(summary, indent=1) + "\n")
        print(f"saved {case}: {len(signals['t'])} steps", flush=True)
    return 0


def check(folder: Path) -> int:
    worst = 0.0
    failed = []
    for case, (name, sets, plant) in cases().items():
        old_file = folder / f"{case}.npz"
        if not old_file.exists():
            print(f"{case}: no saved case, skipped")
            continue
        signals, summary = run_case(name, sets, plant)
        with np.load(old_file) as old:
            names = sorted(set(old.files) & set(signals))
            only_old = sorted(set(old.files) - set(signals))
            only_new = sorted(set(signals) - set(old.files))
            diffs = {k: _diff(old[k], signals[k]) for k in names}
        old_summary: dict[str, Any] = {}
        new_summary: dict[str, Any] = {}
        _flat(json.loads((folder / f"{case}.json").read_text()), "", old_summary)
        _flat(summary, "", new_summary)
        summary_bad = []
        for key, a in old_summary.items():
            b = new_summary.get(key, "<missing>")
            if isinstance(a, float) and isinstance(b, float):
                if _diff(np.array([a]), np.array([b])) > TOLERANCE:
                    summary_bad.append(key)
            elif a != b:
                summary_bad.append(key)
        case_worst = max(diffs.values(), default=0.0)
        worst = max(worst, case_worst)
        status = "same" if case_worst <= TOLERANCE and not summary_bad else "DIFFERENT"
        if status != "same":
            failed.append(case)
        extra = ""
        if only_old or only_new:
            extra = f"; only before: {only_old}; only after: {only_new}"
        if summary_bad:
            extra += f"; summary keys differ: {summary_bad}"
        print(
            f"{case}: {status}, {len(signals['t'])} steps, {len(names)} signals, "
            f"largest difference {case_worst:.3g}{extra}",
            flush=True,
        )
    print(f"largest difference over every case: {worst:.3g} (tolerance {TOLERANCE:g})")
    if failed:
        print(f"different: {failed}")
        return 1
    return 0


FINGERPRINT = Path(__file__).resolve().parents[1] / "tests" / "data" / "same_numbers.json"
FINGERPRINT_DURATION = 5.0
FINGERPRINT_TIMES = (0.5, 1.0, 2.0, 3.0, 4.0, 4.999)


def fingerprint(name: str, plant: str) -> dict[str, Any]:
    """A bundled scenario's first 5 s on ``plant``: the rows at a few times and the summary."""
    signals, summary = run_case(name, [f"sim.duration={FINGERPRINT_DURATION}"], plant)
    t = signals["t"]
    picks = [int(np.searchsorted(t, s - 1e-9)) for s in FINGERPRINT_TIMES]
    return {
        "rows": {k: [signals[k][i].tolist() for i in picks] for k in sorted(signals)},
        "summary": summary,
        "mujoco": mujoco.__version__,  # the release whose solver gave these bits
    }


def write_fingerprint() -> int:
    data = {
        f"{name}-{plant}": fingerprint(name, plant)
        for name in scenario_names()
        for plant in ("mujoco", "analytic")
    }
    FINGERPRINT.parent.mkdir(parents=True, exist_ok=True)
    FINGERPRINT.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(f"wrote {FINGERPRINT}: {len(data)} cases")
    return 0


def scenario_names() -> list[str]:
    """The bundled scenarios the paper's numbers are kept on (the first version's seven)."""
    return ["circle", "collision", "figure-eight", "paper-disturbance", "paper-nominal",
            "paper-uncertain", "waypoints"]  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("save", "check", "fingerprint"))
    parser.add_argument("folder", type=Path, nargs="?")
    args = parser.parse_args()
    if args.action == "fingerprint":
        return write_fingerprint()
    if args.folder is None:
        parser.error(f"{args.action} needs a folder")
    return save(args.folder) if args.action == "save" else check(args.folder)


if __name__ == "__main__":
    sys.exit(main())
