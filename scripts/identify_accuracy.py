"""How well does ``wmr identify`` find a plant whose truth is known? Print the measurements.

    python scripts/identify_accuracy.py                   # everything below (a few minutes)
    python scripts/identify_accuracy.py --samples 20 --duration 30 --plant mujoco

1. The bundled paper runs (``paper-disturbance``, ``paper-uncertain``, 60 s, MuJoCo and the
   analytic plant): the error of ``m``, ``I`` and ``d`` against the logged truth, beside the
   targets (``m`` within 2 %, ``I`` within 5 %, ``d`` within 5 mm), the 95 % interval and
   the two-line model check of ``c``.
2. ``payload-drop``: a window before the release and one after find the two plants.
3. What the data cannot identify: a straight run (``d`` and ``I``), a 40 ms window.
4. A batch of ``--samples`` plants drawn over ``robot.m_c``, ``robot.I_c`` and ``robot.d``
   (``wmr batch paper-disturbance --identify``, the same engine): the largest errors and
   how often the 95 % intervals hold the truth, for the Newey-West (HAC) intervals the
   report gives and for ordinary least-squares ones.
5. With ``mujoco[sysid]``: the refinement on the MuJoCo model of the paper runs' logs and
   of the payload-drop windows (``wmr identify RUN.mcap``), rigid casters (the refinement
   does not run on sprung ones).

Deterministic (same scenario, same numbers); nothing here times anything.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wmr_mujoco import config, runner
from wmr_mujoco.analysis import identify_sysid
from wmr_mujoco.analysis.identify import Z95, Identification, identify, quadrature_of
from wmr_mujoco.analysis.identify_report import identify_log
from wmr_mujoco.sweep import BatchOptions, RunPlan, run_batch
from wmr_mujoco.sweep.executors import RunJob, measure_identify

TARGETS = {"m": (0.02, True), "I": (0.05, True), "d": (0.005, False)}
SWEEP = ("robot.m_c=uniform(20,45)", "robot.I_c=uniform(10,25)", "robot.d=uniform(0.05,0.4)")


def run_and_identify(
    name: str,
    sets: list[str],
    window: tuple[float | None, float | None] = (None, None),
    *,
    other_quadrature: bool = False,
) -> Identification:
    """Run ``name`` and identify its plant; with ``other_quadrature``, with the quadrature
    the plant does not call for (to show why each plant has its own)."""
    scn = config.load(name, sets)
    out = runner.run(scn, log=False, progress=False)
    assert out.result.signals is not None
    q = quadrature_of(out.result.plant, scn.sim.substeps())
    if other_quadrature:
        q = "trapezoid" if q == "left" else "left"
    return identify(out.result.signals, scn.robot, scn.sim.control_dt, window=window,
                    quadrature=q)  # fmt: skip


def line(label: str, ident: Identification) -> str:
    parts = []
    for name, e in ident.estimates.items():
        if e.truth is None or not e.identified:
            parts.append(f"{name} {e.estimate:.4g} NOT IDENTIFIED ({e.note})")
            continue
        err = e.estimate - e.truth
        limit, relative = TARGETS.get(name, (math.nan, False))
        shown = f"{err / e.truth:+.2e} rel" if relative else f"{err * 1e3:+.4f} mm"
        ok = abs(err) <= limit * (abs(e.truth) if relative else 1.0)
        half = 0.5 * (e.high - e.low)
        parts.append(f"{name} {e.estimate:.6g} (truth {e.truth:.6g}, {shown}, 95 % +-{half:.2g}, "
                     f"{'within' if ok else 'OUTSIDE'} target, covered {e.covered})")  # fmt: skip
    check = ident.coriolis_check or {}
    extra = "".join(f"; c on the {k.replace('_', ' ')} alone {v:.6g}" for k, v in check.items())
    return (f"{label}: window {ident.window[0]:g}-{ident.window[1]:g} s, condition "
            f"{ident.condition_number:.3g}{extra}\n    " + "\n    ".join(parts))  # fmt: skip


def measure_both(plan: RunPlan, outcome: runner.RunOutcome) -> Mapping[str, Any]:
    """The batch's identification entries, plus whether the OLS intervals cover."""
    out = dict(measure_identify(plan, outcome))
    sig = outcome.result.signals
    if sig is None or "identify_error" in out:
        return out
    scn = plan.scenario
    q = quadrature_of(outcome.result.plant, scn.sim.substeps())
    ident = identify(sig, scn.robot, scn.sim.control_dt, quadrature=q)
    for name, e in ident.estimates.items():
        if e.truth is not None:
            out[f"ols_{name}_covered"] = abs(e.estimate - e.truth) <= Z95 * e.se_ols
            out[f"hac_{name}_z"] = (e.estimate - e.truth) / e.se if e.se > 0 else math.inf
    return out


def sweep(samples: int, duration: float, plant: str, workers: int | None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        outcome = run_batch(
            BatchOptions(
                scenario="paper-disturbance", vary=SWEEP, samples=samples, seed=0,
                sets=[f"sim.duration={duration}"], plant=plant,  # type: ignore[arg-type]
                out=Path(tmp) / "batch", workers=workers, plots=False, identify=True,
            ),
            job=RunJob(measure=measure_both),
        )  # fmt: skip
        import csv

        with (outcome.out / "results.csv").open() as f:
            rows = [r for r in csv.DictReader(f) if r["status"] == "ok"]
    print(f"\n4. sweep: {len(rows)} ok runs of {samples} ({plant}, {duration:g} s each), "
          f"{', '.join(SWEEP)}")  # fmt: skip
    units = {"m": "kg", "I": "kgm2", "d": "m"}
    for name, unit in units.items():
        err = np.array([float(r[f"identify_{name}_error_{unit}"]) for r in rows])
        truth = np.array([float(r[f"identify_{name}_{unit}"]) for r in rows]) - err
        hac = np.mean([r[f"identify_{name}_covered"] == "1" for r in rows])
        ols = np.mean([r[f"ols_{name}_covered"] == "1" for r in rows])
        z = np.array([abs(float(r[f"hac_{name}_z"])) for r in rows])
        rel = err / truth if TARGETS[name][1] else err * 1e3
        unit = "rel" if TARGETS[name][1] else "mm"
        shown = f"{np.max(np.abs(rel)):.2e} {unit} (from {np.min(rel):+.2e} to {np.max(rel):+.2e})"
        print(f"    {name}: largest error {shown}; 95 % coverage HAC {hac:.0%}, OLS {ols:.0%}; "
              f"|error| / se_HAC median {np.median(z):.2g}, max {np.max(z):.2g}")  # fmt: skip


def refinement() -> None:
    print("\n5. refinement with mujoco.sysid on the logs' MuJoCo model")
    if identify_sysid.SYSID is None:
        print("    " + identify_sysid.UNAVAILABLE)
        return
    cases = [("paper-disturbance", None), ("paper-uncertain", None),
             ("payload-drop", (1.0, 29.9)), ("payload-drop", (30.5, 60.0))]  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, window) in enumerate(cases):
            out = Path(tmp) / f"{i}"
            runner.run(config.load(name, ["robot.suspension=rigid"]), out, log=True, progress=False)
            report = identify_log(out / "run.mcap", out / "id", window=window or (None, None))
            ref = report["refinement"]
            print(f"  {name} {window or ''}: {ref['line']}")
            for key, e in ref["estimates"].items():
                lin, half = report[key]["error"], 0.5 * (e["ci95"][1] - e["ci95"][0])
                print(f"    {key}: error {e['error']:+.2e} (linear {lin:+.2e}), 95 % "
                      f"+-{half:.1e}, covered {e['covered']}")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--duration", type=float, default=30.0, help="s per sweep run")
    ap.add_argument("--plant", choices=("mujoco", "analytic"), default="mujoco")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--skip-sweep", action="store_true")
    args = ap.parse_args(argv)
    print("1. the bundled paper runs (60 s)")
    for name in ("paper-disturbance", "paper-uncertain"):
        for plant in ("mujoco", "analytic"):
            print(line(f"  {name} ({plant})", run_and_identify(name, [f"sim.plant={plant}"])))
    print("   the same with the quadrature the plant does not call for (Method, docs/identify.md)")
    for plant in ("mujoco", "analytic"):
        other = run_and_identify("paper-disturbance", [f"sim.plant={plant}"], other_quadrature=True)
        print(line(f"  paper-disturbance ({plant}, other quadrature)", other))
    print("2. payload-drop (the 20 kg payload released at 30 s)")
    for window in ((1.0, 29.9), (30.5, 60.0)):
        print(line("  payload-drop", run_and_identify("payload-drop", [], window)))
    print("3. what the data cannot identify")
    straight = ["reference.kind=line", "reference.start=[0.0, 0.0]", "reference.heading=0.0",
                "sim.duration=10"]  # fmt: skip
    print(line("  paper-nominal on a straight line", run_and_identify("paper-nominal", straight)))
    print(
        line(
            "  paper-disturbance, 40 ms",
            run_and_identify("paper-disturbance", ["sim.duration=12"], (10.0, 10.04)),
        )
    )
    if not args.skip_sweep:
        sweep(args.samples, args.duration, args.plant, args.workers)
    refinement()
    return 0


if __name__ == "__main__":
    sys.exit(main())
