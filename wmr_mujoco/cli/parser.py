"""The ``wmr`` argument parser: each command's arguments and their help.

A command is declared once, as a :class:`Command` of ``wmr_mujoco.cli.commands.REGISTRY``:
its name, help, arguments (one function here), the function that runs it and the modules it
imports. :func:`build_parser` makes the parser of such declarations; this module imports
nothing of the package but the plain constants of ``wmr_mujoco.names`` (the defaults its
help states), so that ``wmr --help`` stays quick.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

from wmr_mujoco.names import STRESS_DURATION_S, STRESS_MAX_ERROR_M, STRESS_REFINE_STEPS


@dataclass(frozen=True)
class Command:
    """One ``wmr`` command.

    Attributes:
        name: ``wmr NAME``.
        help: one line, in ``wmr --help``.
        arguments: adds the command's arguments to its parser.
        run: ``args -> exit code``.
        imports: the modules ``run`` imports (inside the function, so that ``wmr --help``
            stays quick): the handler imports them first, with Ctrl-C held
            (``handler._command`` says why); ``tests/unit/test_layers.py`` holds them to the
            function's own imports.
        description: the paragraph of ``wmr NAME --help`` (default: the help).
        early: what the command starts before the handler imports its modules: the handler
            enters it, hands it to the command as ``args.early`` (None for the others) and
            leaves it after.
    """

    name: str
    help: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    imports: tuple[str, ...] = ()
    description: str | None = None
    early: Callable[[argparse.Namespace], AbstractContextManager[Any]] | None = None


def build_parser(commands: Iterable[Command]) -> argparse.ArgumentParser:
    """The ``wmr`` parser of ``commands``, in their order."""
    parser = argparse.ArgumentParser(
        prog="wmr",
        description="MuJoCo testbed for adaptive sliding-mode trajectory tracking "
        "of a nonholonomic wheeled mobile robot (Koubaa et al.).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for c in commands:
        # argparse expands a command's help as a %-format ("95 % intervals" would break it)
        help_ = c.help.replace("%", "%%")
        c.arguments(sub.add_parser(c.name, help=help_, description=c.description))
    return parser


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


def run_arguments(p: argparse.ArgumentParser) -> None:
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


def batch_arguments(p: argparse.ArgumentParser) -> None:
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


def tune_arguments(p: argparse.ArgumentParser) -> None:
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


def compare_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", help="RUN.mcap")
    p.add_argument("--out", default=None, help="output folder (default: next to the log)")


def identify_arguments(p: argparse.ArgumentParser) -> None:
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


def plot_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", help="RUN.mcap")
    p.add_argument("--out", default=None, help="output folder (default: plots/ next to the log)")


def recover_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", help="RUN.mcap (e.g. from a run that was killed)")
    p.add_argument("-o", "--output", required=True, help="FIXED.mcap to write")


def reproduce_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="reproduce", help="output folder")
    p.add_argument(
        "--resume", action="store_true", help="complete a reproduction in --out cut short"
    )


def layout_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", required=True, help="FILE.json")
    p.add_argument(
        "--kind",
        choices=("paper", "realism"),
        default="paper",
        help="paper: the paper's questions (default); realism: slip, attitude, payload, motors",
    )


def model_arguments(p: argparse.ArgumentParser) -> None:
    _add_set(p)
    p.add_argument("--caster", choices=("ball", "swivel"), default=None)
    p.add_argument("--wheel", choices=("ideal", "wide"), default=None)
    p.add_argument("-o", "--output", required=True, help="FILE.xml")


def stress_arguments(p: argparse.ArgumentParser) -> None:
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


def scenarios_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--show", metavar="NAME", help="print a scenario fully resolved (TOML)")
