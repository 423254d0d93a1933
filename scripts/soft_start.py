"""The stress map and the bundled tune study, each without and with the soft start.

    python scripts/soft_start.py [--out DIR] [--soft-start S] [--effects A,B]
                                 [--controllers A,B] [--trials N] [--json FILE]

The paper's initial error met with a step of the reference speed asks the wheels for a
torque beyond their grip at t = 0 (docs/physics.md#spin-up); ``reference.soft_start``
starts the reference robot from rest over ``S`` seconds instead (default 2 s, the start-up
window of the ``start_up_slip_time_s`` metric). This script runs, each twice (without the
key, then with ``--set reference.soft_start=S``):

- ``wmr stress`` over ``--effects`` and ``--controllers`` (default: all of both), at the
  default 60 s per run, with its bisection;
- the bundled study (``robust-asmc``) with ``--trials`` trials (default its own 100), its
  report validating both sets of gains on the robust and the held-out set.

It writes ``SOFT_START.md`` and ``soft_start.json`` in ``--out``: the breakdown tables side
by side, and per study the feasible trials, why the infeasible ones failed, the held-out
divergences of the paper's and the tuned gains with why, their objective on each held-out
plant and their chattering under velocity noise. The full run is long (hundreds of 60 s
runs); docs/physics.md#soft-start states the reduced configuration it quotes.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from wmr_mujoco.sweep import failure
from wmr_mujoco.sweep.store import flatten_summary
from wmr_mujoco.sweep.stress import CONTROLLERS, EFFECTS, StressOptions, breakdown_table, run_stress
from wmr_mujoco.sweep.study import DEFAULT_STUDY, TuneOptions, read_study
from wmr_mujoco.sweep.tune import run_tune

SOFT_START_S = 2.0
"""The soft start compared (s): the length of the start-up window."""


def _stress(out: Path, effects: list[str], controllers: list[str], sets: list[str]) -> Any:
    options = StressOptions(
        effects=effects, controllers=controllers, sets=sets, out=out, progress=False
    )
    return run_stress(options).report


def _tune(out: Path, trials: int, sets: list[str]) -> dict[str, Any]:
    study = read_study(DEFAULT_STUDY)
    assert study is not None
    options = TuneOptions(
        scenario=study["scenario"],
        params=study["params"],
        over=study.get("over", []),
        holdout=study.get("holdout", []),
        objectives=study["objectives"],
        sets=[*study.get("sets", []), *sets],
        trials=trials,
        seed=study.get("seed", 0),
        out=out,
        progress=False,
        study=DEFAULT_STUDY,
    )
    outcome = run_tune(options)
    path = out / "report.json"  # written when a trial is feasible
    report = json.loads(path.read_text("utf-8")) if path.is_file() else {"holdout": {}}
    infeasible: dict[str, int] = {}
    for t in outcome.trials:
        if t.infeasible:
            kinds = ("start-up wheel spin", "diverged", "failed")
            kind = next((k for k in kinds if f"): {k}" in t.infeasible), t.infeasible[:40])
            infeasible[kind] = infeasible.get(kind, 0) + 1
    held: dict[str, Any] = {}
    for gains, v in report["holdout"].items():
        rows = []
        for plant, summary, obj in zip(
            v["plants"], v["summaries"], report["holdout_objective"][gains], strict=True
        ):
            status = "diverged" if summary.get("diverged") else "ok"
            why = failure.why_failed({**flatten_summary(summary), "status": status})
            chatter = summary.get("chattering_index") or [math.nan]
            rows.append(
                {
                    "plant": plant,
                    "diverged": bool(summary.get("diverged")),
                    "why": why.text if why else None,
                    "objective": obj,
                    "chattering_index": max(chatter),
                }
            )
        held[gains] = rows
    return {
        "trials": len(outcome.trials),
        "feasible": sum(t.feasible for t in outcome.trials),
        "best": None if outcome.best is None else outcome.best.values[0],
        "infeasible_by_why": infeasible,
        "holdout": held,
    }


def _held_table(held: dict[str, Any]) -> list[str]:
    if not held:
        return ["No feasible trial: no gains to validate on the held-out plants."]
    lines = [
        "| plant | paper's gains | tuned gains | objective, paper's / tuned | "
        "chattering (N m/step), paper's / tuned |",
        "|---|---|---|---|---|",
    ]
    for own, tuned in zip(held["scenario"], held["tuned"], strict=True):

        def state(r: dict[str, Any]) -> str:
            return r["why"] if r["diverged"] else "ok"

        def num(v: Any, fmt: str = ".3g") -> str:
            return "-" if v is None or not math.isfinite(v) else format(v, fmt)

        label = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in own["plant"].items())
        lines.append(
            f"| {label} | {state(own)} | {state(tuned)} | {num(own['objective'])} / "
            f"{num(tuned['objective'])} | {num(own['chattering_index'])} / "
            f"{num(tuned['chattering_index'])} |"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("soft-start"))
    parser.add_argument("--soft-start", type=float, default=SOFT_START_S)
    parser.add_argument("--effects", default=",".join(EFFECTS))
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--trials", type=int, default=None, help="default: the study's own")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = parser.parse_args(argv)
    effects, controllers = args.effects.split(","), args.controllers.split(",")
    trials = args.trials or int(read_study(DEFAULT_STUDY)["trials"])  # type: ignore[index]
    args.out.mkdir(parents=True, exist_ok=False)
    result: dict[str, Any] = {
        "soft_start_s": args.soft_start,
        "effects": effects,
        "controllers": controllers,
        "trials": trials,
    }
    for name, sets in (("off", []), ("on", [f"reference.soft_start={args.soft_start}"])):
        print(f"soft_start.py: soft start {name}: stress", file=sys.stderr)
        report = _stress(args.out / f"stress-{name}", effects, controllers, sets)
        print(f"soft_start.py: soft start {name}: tune, {trials} trials", file=sys.stderr)
        result[name] = {
            "breakdown_table": breakdown_table(report),
            "breakdown": {n: e["breakdown"] for n, e in report["effects"].items()},
            "refined": {n: e["refined"] for n, e in report["effects"].items()},
            "tune": _tune(args.out / f"tune-{name}", trials, sets),
        }
    lines = [
        "# The soft start: stress map and bundled study without and with it",
        "",
        f"`python scripts/soft_start.py --effects {','.join(effects)} --controllers "
        f"{','.join(controllers)} --trials {trials} --soft-start {args.soft_start:g}`",
        "",
    ]
    for name in ("off", "on"):
        r = result[name]
        t = r["tune"]
        title = "without" if name == "off" else f"with `reference.soft_start = {args.soft_start:g}`"
        lines += [
            f"## {title}",
            "",
            r["breakdown_table"],
            "",
            f"Study `{DEFAULT_STUDY}`, {t['trials']} trials: {t['feasible']} feasible, "
            + (f"best objective {t['best']:.4g}" if t["best"] is not None else "none feasible")
            + "; infeasible, by why: "
            + (", ".join(f"{k} ({n})" for k, n in t["infeasible_by_why"].items()) or "none")
            + ". Held-out plants:",
            "",
            *_held_table(t["holdout"]),
            "",
        ]
    text = "\n".join(lines)
    (args.out / "SOFT_START.md").write_text(text, "utf-8")
    (args.out / "soft_start.json").write_text(json.dumps(result, indent=1), "utf-8")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1), "utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
