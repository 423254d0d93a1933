"""The ``wmr`` argument parser: every command, its arguments and their help."""

from __future__ import annotations

import argparse

from wmr_mujoco.names import STRESS_DURATION_S, STRESS_MAX_ERROR_M, STRESS_REFINE_STEPS


def _add_set(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a dotted scenario key with a TOML value, e.g. --set robot.m_c=45",
    )


def _add_executors(p: argparse.ArgumentParser) -> None:
    """Where the runs of a batch, a study or a stress run go: ``--workers``, ``--scheduler``."""
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: CPU count)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address tcp://HOST:PORT (needs pip install 'wmr-mujoco[dask]')",
    )


def _add_max_runs(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--max-runs",
        type=int,
        default=None,
        metavar="N",
        # The default is wmr_mujoco.sweep.MAX_RUNS (a test holds the two equal); the parser
        # does not import the package, so that `wmr --help` stays quick.
        help=f"refuse {what} of more than N runs (default: 100,000)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wmr",
        description="MuJoCo testbed for adaptive sliding-mode trajectory tracking "
        "of a nonholonomic wheeled mobile robot (Koubaa et al.).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run one scenario")
    p.add_argument("scenario", help="bundled scenario name (see `wmr scenarios`) or FILE.toml")
    _add_set(p)
    p.add_argument("--out", help="output folder (default: a new folder under runs/)")
    p.add_argument("--plant", choices=("mujoco", "analytic"), help="override sim.plant")
    p.add_argument("--live", action="store_true", help="stream to Foxglove over WebSocket")
    p.add_argument(
        "--video",
        action="store_true",
        help="film the run into the log (/camera) and video.mp4 (sets output.video)",
    )
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")
    p.add_argument("--force", action="store_true", help="allow writing into a non-empty --out")
    p.add_argument(
        "--max-memory",
        type=float,
        metavar="GIB",
        help="refuse a run estimated to need more memory than this (default: the machine's)",
    )
    p.add_argument(
        "--plain-loop",
        action="store_true",
        help="step in plain Python instead of the compiled loop (the same numbers, ~4x slower)",
    )

    p = sub.add_parser("batch", help="sweep scenario keys (grid or Monte-Carlo)")
    p.add_argument("scenario")
    p.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=SPEC",
        help="START:STOP:N, v1,v2,..., uniform(A,B) or normal(MU,SIGMA)",
    )
    _add_set(p)
    p.add_argument("--samples", type=int, default=None, help="Monte-Carlo sample count")
    p.add_argument("--seed", type=int, default=0, help="batch seed")
    _add_executors(p)
    p.add_argument("--out", default=None, help="output folder")
    p.add_argument("--resume", action="store_true", help="run only what results.sqlite lacks")
    p.add_argument("--save-logs", action="store_true", help="write one MCAP log per run")
    p.add_argument("--plant", choices=("mujoco", "analytic"), help="override sim.plant")
    p.add_argument(
        "--identify",
        action="store_true",
        help="add the plant's m, I and d identified from each run (as wmr identify) to its row",
    )
    _add_max_runs(p, "a plan")

    p = sub.add_parser(
        "tune",
        help="tune gains over a set of plants (Optuna), validate them, report",
        description="Tune scenario keys with Optuna so that the controller does well on every "
        "plant of the --over set at once; without arguments, run the bundled study "
        "robust-asmc. A study (bundled name or TOML file with a [study] table) supplies "
        "every option; --param, --over, --holdout and --objective given here replace its own.",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default=None,
        metavar="SCENARIO|STUDY",
        help="bundled scenario or FILE.toml, or a study (default: the bundled robust-asmc)",
    )
    p.add_argument(
        "--param",
        dest="params",
        action="append",
        default=[],
        metavar="KEY=SPACE",
        help="loguniform(A,B), uniform(A,B), int(A,B) or choice(v1,v2,...)",
    )
    p.add_argument(
        "--over",
        action="append",
        default=[],
        metavar="KEY=VALUES",
        help="the robust set (cross product): START:STOP:N, v1,v2,... or K1,K2=[a1,a2],[b1,b2]",
    )
    p.add_argument(
        "--holdout",
        action="append",
        default=[],
        metavar="KEY=VALUES",
        help="held-out plants for validation only, each value a plant of its own",
    )
    p.add_argument(
        "--objective",
        dest="objectives",
        action="append",
        default=[],
        metavar="W*TERM+...",
        help="weighted sum of metrics at their worst over the set; repeat for several",
    )
    _add_set(p)
    p.add_argument("--trials", type=int, default=None, help="trials in the study (default 50)")
    p.add_argument("--seed", type=int, default=None, help="study seed (default 0)")
    p.add_argument(
        "--batch", type=int, default=None, help="trials run together per round (default 4)"
    )
    p.add_argument(
        "--sampler",
        choices=("auto", "tpe", "nsga2", "random"),
        default=None,
        help="Optuna sampler (auto: TPE for one objective, NSGA-II for several)",
    )
    _add_executors(p)
    p.add_argument("--out", default=None, help="output folder (default: a new one under tuning/)")
    p.add_argument("--resume", action="store_true", help="continue the study in --out")
    p.add_argument("--plant", choices=("mujoco", "analytic"), help="override sim.plant")
    p.add_argument(
        "--no-report", action="store_true", help="skip the validation runs and REPORT.md"
    )
    _add_max_runs(p, "a study (trials x plants, and the report's validation runs)")

    p = sub.add_parser("compare", help="compare a logged run with the analytic models")
    p.add_argument("log", help="RUN.mcap")
    p.add_argument("--out", default=None, help="output folder (default: next to the log)")

    p = sub.add_parser(
        "identify",
        help="estimate the plant's m, I and d from a log, with 95 % intervals",
        description="Fit eq. 2 to the logged wheel torques and motion by least squares: the "
        "plant's mass m, yaw inertia I about P0 and centre-of-mass offset d (optionally wheel "
        "damping and a torque bias), each with a 95 % interval, beside the logged truth and "
        "the controller's adaptive d_hat. Writes identify.json, identify.md and figures.",
    )
    p.add_argument("log", help="RUN.mcap")
    p.add_argument(
        "--params",
        default=None,
        metavar="m,I,d,...",
        help="what to estimate, of m, I, d, damping, bias (default m,I,d); the rest are held "
        "at the logged scenario's values",
    )
    p.add_argument(
        "--window",
        default=None,
        metavar="T0:T1",
        help="the part of the log to fit, in s (default: all of it; 10: or :30 leave one end)",
    )
    p.add_argument("--out", default=None, help="output folder (default: identify/ next to the log)")
    p.add_argument(
        "--no-refine",
        action="store_true",
        help="skip the refinement with mujoco.sysid on the log's MuJoCo model",
    )

    p = sub.add_parser("plot", help="the paper's figures from a log")
    p.add_argument("log", help="RUN.mcap")
    p.add_argument("--out", default=None, help="output folder (default: plots/ next to the log)")

    p = sub.add_parser("recover", help="rebuild an indexed log from a truncated one")
    p.add_argument("log", help="RUN.mcap (e.g. from a run that was killed)")
    p.add_argument("-o", "--output", required=True, help="FIXED.mcap to write")

    p = sub.add_parser("reproduce", help="run the paper's cases and write REPORT.md")
    p.add_argument("--out", default="reproduce", help="output folder")
    p.add_argument(
        "--resume", action="store_true", help="complete a reproduction in --out cut short"
    )

    p = sub.add_parser("layout", help="write the Foxglove layout file")
    p.add_argument("-o", "--output", required=True, help="FILE.json")
    p.add_argument(
        "--kind",
        choices=("paper", "realism"),
        default="paper",
        help="paper: the paper's questions (default); realism: slip, attitude, payload, motors",
    )

    p = sub.add_parser("model", help="write the robot's MJCF")
    _add_set(p)
    p.add_argument("--caster", choices=("ball", "swivel"), default=None)
    p.add_argument("--wheel", choices=("ideal", "wide"), default=None)
    p.add_argument("-o", "--output", required=True, help="FILE.xml")

    p = sub.add_parser(
        "stress", help="every built-in controller over graded severities of each physical effect"
    )
    p.add_argument(
        "scenario", nargs="?", default="paper-disturbance", help="scenario (default: paper case i)"
    )
    p.add_argument(
        "--effects",
        default=None,
        metavar="NAME,...",
        help="effects to grade: friction, slope, terrain, payload, motor, encoder (default: all)",
    )
    p.add_argument(
        "--controllers", default=None, metavar="NAME,...", help="default: every built-in one"
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help=f"simulated s per run (default {STRESS_DURATION_S:g})",
    )
    p.add_argument(
        "--max-error",
        type=float,
        default=None,
        metavar="M",
        help="tracking error (m, RMS over each window of the effect's) beyond which a controller "
        f"breaks (default {STRESS_MAX_ERROR_M:g})",
    )
    _add_set(p)
    _add_executors(p)
    p.add_argument("--out", default=None, help="output folder (default: a new one under stress/)")
    p.add_argument("--resume", action="store_true", help="complete the stress run in --out")
    _add_max_runs(
        p,
        "a stress run (effects x controllers x severities and "
        f"{STRESS_REFINE_STEPS} bisection runs)",
    )

    p = sub.add_parser("scenarios", help="list bundled scenarios and controllers")
    p.add_argument("--show", metavar="NAME", help="print a scenario fully resolved (TOML)")
    return parser
