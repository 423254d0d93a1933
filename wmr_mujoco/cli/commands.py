"""The ``wmr`` commands: one function per command, ``args -> exit code``.

Bad input raises :class:`~wmr_mujoco.cli.errors.UserError` (or the package's own
``ScenarioError`` and ``LogError``); the top-level handler (:mod:`wmr_mujoco.cli.handler`)
turns it into one line and the exit code.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

from wmr_mujoco.cli import parser
from wmr_mujoco.cli.errors import UserError
from wmr_mujoco.cli.parser import Command
from wmr_mujoco.exit_codes import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return ", ".join(f"{k}={_fmt(x)}" for k, x in v.items())
    return str(v)


SUMMARY_ROWS = (
    ("position_error_rms_m", "position error RMS (m)"),
    ("position_error_rms_last10s_m", "position error RMS, last 10 s (m)"),
    ("heading_error_rms_last10s_rad", "heading error RMS, last 10 s (rad)"),
    ("velocity_error_rms", "velocity error RMS (u m/s, w rad/s)"),
    ("tau_d_hat_error_rms_last10s_Nm", "tau_d estimate error RMS, last 10 s [R, L] (N m)"),
    ("d_hat_final_m", "d_hat at the end (m)"),
    ("torque_peak_Nm", "peak torque [R, L] (N m)"),
    ("chattering_index", "chattering index [R, L] (N m/step)"),
    ("real_time_factor", "real-time factor"),
)


def print_summary(summary: dict[str, Any], file: Any = None) -> None:
    file = file or sys.stdout
    width = max(len(label) for _, label in SUMMARY_ROWS)
    status = (
        "FAILED: " + str(summary["plugin_failure"])
        if summary.get("plugin_failure")
        else "DIVERGED: " + str(summary.get("divergence_reason"))
        if summary.get("diverged")
        else "ok"
    )
    print(
        f"{'scenario':<{width}}  {summary.get('scenario')} ({summary.get('plant')}, "
        f"{_fmt(summary.get('duration_s'))} s simulated) {status}",
        file=file,
    )
    for key, label in SUMMARY_ROWS:
        print(f"{label:<{width}}  {_fmt(summary.get(key))}", file=file)


def limits_of(args: argparse.Namespace) -> Any:
    """The :class:`~wmr_mujoco.config.Limits` of ``--max-memory GIB`` (default: the machine's)."""
    from wmr_mujoco import config

    gib = getattr(args, "max_memory", None)
    if gib is None:
        return config.Limits(flag="--max-memory")
    if not (0 < gib < 1e9):  # NaN fails this too
        raise UserError(f"--max-memory {gib}: expected a size in GiB > 0")
    return config.Limits(max_memory_bytes=int(gib * 1024**3), flag="--max-memory")


def check_live_address(host: str, port: int) -> None:
    """Refuse a live-server address that cannot be bound, before the run starts (the server
    itself starts once the model is built)."""
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise UserError(f"output.live_host {host!r}: cannot resolve: {exc}") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server does
        try:
            sock.bind(address)
        except OSError as exc:
            raise UserError(
                f"output.live_port {port} on {host}: cannot listen: {exc.strerror} "
                "(choose another with --set output.live_port=N)"
            ) from None


def check_camera(scn: Any) -> None:
    """Refuse ``output.video`` where the run cannot be filmed (no OpenGL, no encoder, a
    frame beyond the model's buffer), in one line, before the run starts."""
    import mujoco

    from wmr_mujoco import model as model_mod
    from wmr_mujoco.recording import VideoError, VideoOptions, check_video

    o = scn.output
    options = VideoOptions(o.video_rate_hz, o.video_width, o.video_height)
    try:
        check_video(mujoco.MjModel.from_xml_string(model_mod.to_xml(scn.robot)), options)
    except VideoError as exc:
        raise UserError(str(exc)) from None


def disk_full_line(out: Path) -> str:
    """The one line for a run stopped by a full disk: what is kept and how to read it."""
    kept = [p.name for p in (out / "run.mcap", out / "summary.json") if p.exists()]
    line = f"--out {out}: no space left on the device; the run stopped"
    if "run.mcap" in kept:
        line += (
            f"; the log so far is {out / 'run.mcap'} "
            f"(make room, then: wmr recover {out / 'run.mcap'} -o FIXED.mcap)"
        )
    return line


def cmd_run(args: argparse.Namespace) -> int:
    from wmr_mujoco import recording

    # The log writer's interpreter starts now, on the other core, while the scenario is
    # checked (about half a second each here); the run adopts it, or ends it.
    writer = None if args.live else recording.start_writer_process()
    try:
        return _run(args, writer)
    finally:
        # Unless the run was reached (it ends the writer, or its log closes it): a bad
        # scenario, a folder in use, Ctrl-C meanwhile.
        if writer is not None and writer.returncode is None and not writer.stdin.closed:
            recording.end_writer(writer, at_once=True)


def _run(args: argparse.Namespace, writer: Any) -> int:
    from wmr_mujoco import config, outputs, runner
    from wmr_mujoco.analysis.figures import plot_run

    sets = [
        *args.sets,
        *(["output.video=true"] if args.video else []),
        # --plant is validated with the scenario (the analytic plant refuses what it cannot
        # show)
        *([f"sim.plant={args.plant}"] if args.plant else []),
    ]
    scn = config.load(args.scenario, sets, limits=limits_of(args))
    refuse_inert(scn)
    plant = scn.plant
    _, _, text = config.read_table(args.scenario)
    if args.live:
        check_live_address(scn.output.live_host, scn.output.live_port)
    if scn.output.video:
        check_camera(scn)
    created = not args.out or not outputs.exists(args.out)
    if args.out:
        lock = outputs.open_run_dir(args.out, force=args.force)
    else:
        lock = outputs.FolderLock(outputs.default_out_dir(scn.name, plant)).acquire()
    out = lock.folder
    with lock, outputs.removed_if_empty(out, created):
        if args.live:
            host, port = scn.output.live_host, scn.output.live_port
            print(
                f"live: Foxglove WebSocket server on ws://{host}:{port} at real-time pace "
                "(Foxglove: Open connection -> Foxglove WebSocket)",
                file=sys.stderr,
            )
        try:
            outcome = runner.run(
                scn,
                out,
                plant=plant,
                live=args.live,
                progress=None,
                scenario_text=text,
                compiled=False if args.plain_loop else None,
                writer=writer,
            )
            log = out / "run.mcap"
            if scn.output.plots and not args.no_plots and log.is_file() and len(outcome.result) > 1:
                plot_run(log, out / "plots")
        except Exception:
            # A full disk shows up as whatever failed first (the log writer's pipe, a
            # write): say what happened rather than how.
            if outputs.disk_full(out):
                raise outputs.OutputError(disk_full_line(out)) from None
            raise
    print_summary(outcome.summary)
    print(f"outputs in {out}/")
    if failure := outcome.summary.get("plugin_failure"):
        print(f"wmr run: {failure}; the log and summary hold the steps before it", file=sys.stderr)
    if outcome.result.interrupted:
        print("interrupted: the log and summary hold the steps run so far", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_FAILED if outcome.result.diverged else EXIT_OK


def refuse_inert(scn: Any) -> None:
    """Refuse a scenario, run as given, one of whose values cannot act in its run (a
    payload released at or after the end): the validation lets it pass, for a scenario
    shortened on purpose to look at its first seconds."""
    from wmr_mujoco import config

    if (why := config.after_the_end(scn.physics.payload, scn.sim.duration)) is not None:
        raise UserError(why)


def base_of(scenario: str | Path, sets: list[str], plant: str | None) -> Any:
    """The base scenario of a batch or a study as its command loads it (``--set``,
    ``--plant``), for the checks the command makes before it starts."""
    from wmr_mujoco import config

    return config.load(str(scenario), [*sets, *([f"sim.plant={plant}"] if plant else [])])


def cmd_model(args: argparse.Namespace) -> int:
    from wmr_mujoco import config, outputs
    from wmr_mujoco import model as model_mod

    sets = {}
    for item in args.sets:
        key, value = config.parse_set(item)
        if not key.startswith("robot."):
            raise UserError(f"--set {key}: `wmr model` takes only robot.* keys")
        sets[key] = value
    # --caster and --wheel before validation: the plausibility of the robot depends on them.
    if args.caster:
        sets["robot.caster"] = args.caster
    if args.wheel:
        sets["robot.wheel"] = args.wheel
    scn = config.from_table({}).with_overrides(sets)
    output = outputs.prepare_file(args.output)
    caster, wheel = scn.caster, scn.wheel
    xml = model_mod.to_xml(scn.robot, caster=caster, wheel=wheel)  # type: ignore[arg-type]
    import mujoco

    mujoco.MjModel.from_xml_string(xml)  # it compiles: checked before anything is written
    outputs.write_text(output, xml)  # whole or not at all
    p = scn.robot
    print(f"wrote {output} (caster={caster}, wheel={wheel})")
    rows = [("m = m_c + 2 m_w (kg)", p.m), ("I about P0 (kg m^2), eq. 2", p.I)]
    m = mujoco.MjModel.from_xml_path(str(output))
    total, yaw = model_mod.mass_properties(m)
    print(f"{'quantity':<30} {'eq. 2':>12} {'MuJoCo':>12}")
    for (label, val), mj in zip(rows, (total, yaw), strict=True):
        print(f"{label:<30} {val:>12.6f} {mj:>12.6f}")
    print(f"nq={m.nq} nv={m.nv} nu={m.nu} timestep={m.opt.timestep}")
    return EXIT_OK


def cmd_scenarios(args: argparse.Namespace) -> int:
    from wmr_mujoco import config
    from wmr_mujoco.control import available_controllers

    if args.show:
        scn = config.load(args.show)
        print(f"# {scn.name}: {scn.description}")
        print(scn.to_toml(), end="")
        return EXIT_OK
    descs = config.describe_bundled()
    width = max(len(n) for n in descs)
    print("Bundled scenarios (wmr run NAME):")
    for name, desc in descs.items():
        print(f"  {name:<{width}}  {desc}")
    print("\nControllers (controller.type):")
    ctrls = available_controllers()
    width = max(len(n) for n in ctrls)
    for name, desc in ctrls.items():
        print(f"  {name:<{width}}  {desc}")
    return EXIT_OK


def cmd_layout(args: argparse.Namespace) -> int:
    from wmr_mujoco import outputs
    from wmr_mujoco.recording import layout_text

    output = outputs.prepare_file(args.output)
    if output.exists():
        raise UserError(f"-o {output}: exists already; refusing to overwrite it")
    outputs.write_text(output, layout_text(args.kind))  # whole or not at all
    print(f"wrote {output}")
    return EXIT_OK


def existing_log(path: str) -> Path:
    """``path`` as a readable, non-empty regular file that starts like an MCAP file.

    These are the checks that need no reader; the reader's own (``LogError``) follow.
    """
    from wmr_mujoco import outputs

    p = Path(path)
    try:
        if not p.exists():
            raise UserError(f"{path}: file not found")
        if (kind := outputs.special_kind(p)) is not None:
            raise UserError(f"{path}: is {kind}, not a log file")
        if not p.is_file():
            raise UserError(f"{path}: not a file")
        with p.open("rb") as f:
            head = f.read(8)
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror}") from None
    if not head:
        raise UserError(f"{path}: empty file, not a wmr log")
    if head != b"\x89MCAP0\r\n":
        raise UserError(f"{path}: not an MCAP file (no MCAP magic bytes at the start)")
    return p


def readable_log(path: str) -> Path:
    """``path`` as a complete, readable log of this project, or :class:`UserError`.

    Reads the whole file once with the independent ``mcap`` reader, chunk CRCs checked and
    chunks decompressed in bounded memory (:func:`~wmr_mujoco.recording.reader.chunk_bytes`),
    so that a file cut short, a flipped bit, a chunk that would decompress to gigabytes or
    another program's MCAP is refused in one line before any figure or comparison is
    computed.
    """
    from mcap.reader import make_reader

    from wmr_mujoco.recording import LogError
    from wmr_mujoco.recording.reader import iter_messages
    from wmr_mujoco.signals import STEP

    p = existing_log(path)
    hint = f"an indexed copy of what it holds: wmr recover {path} -o FIXED.mcap"
    try:
        with p.open("rb") as f:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            if summary is None:
                raise UserError(f"{path}: not a finalised log (no summary section); {hint}")
            topics = sorted({c.topic for c in summary.channels.values()})
            # /wmr/step, or /wmr/state in logs of the formats that had a topic per group
            step = next((t for t in (STEP, "/wmr/state") if t in topics), None)
            if step is None:
                raise UserError(
                    f"{path}: not a wmr-mujoco log (no {STEP} channel; it has "
                    f"{topics[:5]}{' ...' if len(topics) > 5 else ''})"
                )
            if "scenario" not in {m.name for m in reader.iter_metadata()}:
                raise UserError(f"{path}: not a wmr-mujoco log (no scenario in its metadata)")
            ids = {cid for cid, c in summary.channels.items() if c.topic == step}
            n = sum(1 for _ in iter_messages(f, summary, ids))
    except UserError:
        raise
    except LogError as exc:  # what the bounded reader found wrong with the file
        raise UserError(f"{path}: {exc}") from None
    except Exception as exc:  # any failure to read untrusted bytes is the file's
        text = str(exc).splitlines()[0][:160] if str(exc) else type(exc).__name__
        raise UserError(f"{path}: unreadable log ({text}); {hint}") from None
    if n == 0:
        raise UserError(f"{path}: the log holds no steps")
    return p


def cmd_plot(args: argparse.Namespace) -> int:
    from wmr_mujoco import outputs
    from wmr_mujoco.analysis.figures import plot_run

    log = readable_log(args.log)
    out = outputs.prepare_dir(args.out if args.out else log.parent / "plots")
    for f in plot_run(log, out):
        print(f)
    return EXIT_OK


def cmd_recover(args: argparse.Namespace) -> int:
    from wmr_mujoco import outputs
    from wmr_mujoco.recording import recover

    log = existing_log(args.log)
    output = outputs.prepare_file(args.output)
    if output.exists() and output.resolve() == log.resolve():
        raise UserError(f"-o {output}: is the log being recovered; write to another file")
    n = recover(log, output)
    if n == 0:
        raise UserError(f"{log}: no message could be recovered; nothing written to {output}")
    print(f"wrote {output}: {n} messages recovered from {log}")
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    from wmr_mujoco import outputs
    from wmr_mujoco.analysis.compare import compare_log

    log = readable_log(args.log)
    out = outputs.prepare_dir(args.out if args.out else log.parent / "compare")
    compare_log(log, out, echo=True)
    return EXIT_OK


def folder_kind(folder: Path) -> str:
    """What ``folder`` holds: ``missing``, ``empty``, ``tune`` (a study), ``batch``, ``stress``
    (a stress run: a batch per effect), ``run`` (a run's log and summary) or ``other``."""
    from wmr_mujoco.sweep.store import StoreError, inspect_store
    from wmr_mujoco.sweep.stress import EFFECTS

    if not folder.is_dir():
        return "missing"
    names = {p.name for p in folder.iterdir()}
    if not names:
        return "empty"
    if "study.db" in names:
        return "tune"
    if "results.sqlite" in names:
        try:
            kind = inspect_store(folder / "results.sqlite")["definition"].get("kind")
        except StoreError:
            return "batch"  # the batch's own checks say what is wrong with it
        return "tune" if kind == "tune" else "batch"
    if names & {"STRESS.md", "stress.json"} or any(
        (folder / n / "results.sqlite").is_file() for n in names & set(EFFECTS)
    ):
        return "stress"
    if names & {"run.mcap", "summary.json"}:
        return "run"
    return "other"


_KINDS = {
    "tune": "a wmr tune study",
    "batch": "a wmr batch",
    "stress": "a wmr stress run",
    "run": "a wmr run",
    "other": "something else",
}


def check_resume(folder: Path, want: str, *, empty_ok: bool = False) -> None:
    """``--resume --out folder`` of a ``want`` command: refused, naming what the folder
    holds, unless it holds one (an empty or missing folder only with ``empty_ok``)."""
    kind = folder_kind(folder)
    if kind == want or (empty_ok and kind in ("missing", "empty")):
        return
    if kind in ("missing", "empty"):
        return  # the command says what is missing
    raise UserError(
        f"--resume: {folder} holds {_KINDS[kind]}, not {_KINDS[want]}; use the folder of "
        f"the {want} to complete, or a new --out without --resume"
    )


def cmd_identify(args: argparse.Namespace) -> int:
    from wmr_mujoco.analysis.identify import IdentifyError, parse_params, parse_window
    from wmr_mujoco.analysis.identify_report import identify_log

    try:
        params, window = parse_params(args.params), parse_window(args.window)
        log = readable_log(args.log)
        identify_log(log, args.out, params=params, window=window,
                     refinement=not args.no_refine, echo=True)  # fmt: skip
    except IdentifyError as exc:
        raise UserError(str(exc)) from None
    return EXIT_OK


def cmd_batch(args: argparse.Namespace) -> int:
    from wmr_mujoco.sweep import BatchOptions, run_batch

    if args.resume and args.out:
        check_resume(Path(args.out), "batch")
    refuse_inert(base_of(args.scenario, args.sets, args.plant))
    options = BatchOptions(
        scenario=args.scenario,
        vary=args.vary,
        sets=args.sets,
        samples=args.samples,
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
        out=Path(args.out) if args.out else None,
        resume=args.resume,
        save_logs=args.save_logs,
        plant=args.plant,
        echo=True,
        identify=args.identify,
        **({} if args.max_runs is None else {"max_runs": args.max_runs}),
    )
    # One process at a time in a batch folder: run_batch's store holds it (and removes a
    # folder it made for a batch that never started).
    return run_batch(options, plotter=args.early).exit_code


def start_plotter(args: argparse.Namespace) -> AbstractContextManager[Any]:
    """``wmr batch``'s plotter, forked before the command's imports: matplotlib loads in
    it on the other core while MuJoCo and the package load here (about a second each)."""
    from wmr_mujoco.plotter import Plotter

    return Plotter()


def in_held_folder(folder: Path, work: Callable[[], int]) -> int:
    """``work()`` while this process holds ``folder`` (``wmr tune``; ``wmr batch``'s store
    holds its folder itself).

    One process at a time in a batch or study folder (two --resume of one would both run):
    held from before the work looks at it; a folder made here for a plan that turns out
    invalid is removed again, so bad input leaves nothing behind.
    """
    from wmr_mujoco import outputs

    created = not folder.exists()
    outputs.prepare_dir(folder)
    try:
        with outputs.FolderLock(folder):
            return work()
    except BaseException:
        if created and folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()
        raise


def cmd_stress(args: argparse.Namespace) -> int:
    from wmr_mujoco import outputs
    from wmr_mujoco.sweep import stress

    def names(text: str | None, default: tuple[str, ...]) -> tuple[str, ...]:
        return default if text is None else tuple(n.strip() for n in text.split(",") if n.strip())

    kwargs: dict[str, Any] = {}
    if args.duration is not None:
        kwargs["duration"] = args.duration
    if args.max_error is not None:
        kwargs["max_error"] = args.max_error
    common = {
        "scenario": args.scenario,
        "effects": names(args.effects, tuple(stress.EFFECTS)),
        "controllers": names(args.controllers, stress.CONTROLLERS),
        "sets": args.sets,
        "workers": args.workers,
        "scheduler": args.scheduler,
        "resume": args.resume,
        "echo": True,
        **kwargs,
        **({} if args.max_runs is None else {"max_runs": args.max_runs}),
    }
    # Bad options and scenarios are refused before a folder is made.
    stress.validate(stress.StressOptions(out=Path(args.out or "stress"), **common))
    if args.resume and not args.out:
        raise UserError("--resume needs --out DIR (the folder of the stress run to complete)")
    if args.resume:
        check_resume(Path(args.out), "stress", empty_ok=True)
    if args.out:
        folder = outputs.prepare_dir(args.out)
        if not args.resume and any(folder.iterdir()):
            raise UserError(f"--out {folder}: folder exists and is not empty (add --resume)")
    else:
        folder = outputs.default_out_dir(Path(args.scenario).stem, "mujoco", root="stress")
    with outputs.FolderLock(folder):
        return stress.run_stress(stress.StressOptions(out=folder, **common)).exit_code


def cmd_tune(args: argparse.Namespace) -> int:
    from wmr_mujoco.sweep.space import DEFAULT_OBJECTIVE
    from wmr_mujoco.sweep.tune import DEFAULT_STUDY, TuneOptions, read_study, run_tune

    source = args.scenario or DEFAULT_STUDY
    study = read_study(source) or {}
    scenario = study.get("scenario", source)
    if study and Path(source).suffix == ".toml" and not Path(scenario).is_absolute():
        # A scenario file named by a study file is found next to it.
        beside = Path(source).parent / scenario
        scenario = str(beside) if beside.is_file() else scenario

    def pick(name: str, given: Any, default: Any) -> Any:
        return given if given not in (None, []) else study.get(name, default)

    options = TuneOptions(
        scenario=scenario,
        params=pick("params", args.params, []),
        over=pick("over", args.over, []),
        holdout=pick("holdout", args.holdout, []),
        objectives=pick("objectives", args.objectives, [DEFAULT_OBJECTIVE]),
        sets=[*study.get("sets", []), *args.sets],
        trials=pick("trials", args.trials, 50),
        seed=pick("seed", args.seed, 0),
        batch=pick("batch", args.batch, 4),
        sampler=pick("sampler", args.sampler, "auto"),
        workers=args.workers,
        scheduler=args.scheduler,
        out=Path(args.out) if args.out else None,
        resume=args.resume,
        plant=args.plant,
        report=not args.no_report,
        echo=True,
        study=source if study else None,
        **({} if args.max_runs is None else {"max_runs": args.max_runs}),
    )
    if options.resume and options.out is not None:
        check_resume(options.out, "tune")
    refuse_inert(base_of(options.scenario, list(options.sets), options.plant))
    if options.out is None:  # a new folder of its own under tuning/
        code = run_tune(options).exit_code
    else:
        code = in_held_folder(options.out, lambda: run_tune(options).exit_code)
    return code


def cmd_reproduce(args: argparse.Namespace) -> int:
    from wmr_mujoco import outputs
    from wmr_mujoco.analysis.report import reproduce

    with outputs.FolderLock(outputs.prepare_dir(args.out)) as lock:
        try:
            reproduce(lock.folder, echo=True, resume=args.resume)
        except KeyboardInterrupt:
            print(
                f"wmr reproduce: the finished runs are kept; complete it with: wmr reproduce "
                f"--out {lock.folder} --resume",
                file=sys.stderr,
            )
            raise
    return EXIT_OK


REGISTRY: tuple[Command, ...] = (
    Command(
        "run",
        "run one scenario",
        parser.run_arguments,
        cmd_run,
        imports=(
            "wmr_mujoco.recording",
            "wmr_mujoco.runner",
            "wmr_mujoco.config",
            "wmr_mujoco.analysis.figures",
        ),
    ),
    Command(
        "batch",
        "sweep scenario keys (grid or Monte-Carlo)",
        parser.batch_arguments,
        cmd_batch,
        # folder_kind (the --resume check) reads stores and knows the stress effects
        imports=("wmr_mujoco.sweep", "wmr_mujoco.sweep.store", "wmr_mujoco.sweep.stress"),
        early=start_plotter,
    ),
    Command(
        "tune",
        "tune gains over a set of plants (Optuna), validate them, report",
        parser.tune_arguments,
        cmd_tune,
        imports=(
            "wmr_mujoco.sweep.space",
            "wmr_mujoco.sweep.tune",
            "wmr_mujoco.sweep.store",
            "wmr_mujoco.sweep.stress",
        ),
        description="Tune scenario keys with Optuna so that the controller does well on every "
        "plant of the --over set at once; without arguments, run the bundled study "
        "robust-asmc. A study (bundled name or TOML file with a [study] table) supplies "
        "every option; --param, --over, --holdout and --objective given here replace its own.",
    ),
    Command(
        "compare",
        "compare a logged run with the analytic models",
        parser.compare_arguments,
        cmd_compare,
        imports=("wmr_mujoco.analysis.compare",),
    ),
    Command(
        "identify",
        "estimate the plant's m, I and d from a log, with 95 % intervals",
        parser.identify_arguments,
        cmd_identify,
        imports=(
            "wmr_mujoco.analysis.identify",
            "wmr_mujoco.analysis.identify_report",
            "wmr_mujoco.analysis.identify_sysid",
        ),
        description="Fit eq. 2 to the logged wheel torques and motion by least squares: the "
        "plant's mass m, yaw inertia I about P0 and centre-of-mass offset d (optionally wheel "
        "damping and a torque bias), each with a 95 % interval, beside the logged truth and "
        "the controller's adaptive d_hat. Writes identify.json, identify.md and figures.",
    ),
    Command(
        "plot",
        "the paper's figures from a log",
        parser.plot_arguments,
        cmd_plot,
        imports=("wmr_mujoco.analysis.figures",),
    ),
    Command(
        "recover",
        "rebuild an indexed log from a truncated one",
        parser.recover_arguments,
        cmd_recover,
        imports=(
            "wmr_mujoco.recording",
            "wmr_mujoco.recording.recover",
        ),
    ),
    Command(
        "reproduce",
        "run the paper's cases and write REPORT.md",
        parser.reproduce_arguments,
        cmd_reproduce,
        imports=("wmr_mujoco.analysis.report",),
    ),
    Command(
        "layout",
        "write the Foxglove layout file",
        parser.layout_arguments,
        cmd_layout,
        imports=("wmr_mujoco.recording",),
    ),
    Command(
        "model",
        "write the robot's MJCF",
        parser.model_arguments,
        cmd_model,
        imports=("mujoco", "wmr_mujoco.config", "wmr_mujoco.model"),
    ),
    Command(
        "stress",
        "every built-in controller over graded severities of each physical effect",
        parser.stress_arguments,
        cmd_stress,
        imports=(
            "wmr_mujoco.sweep",
            "wmr_mujoco.sweep.stress",
        ),
    ),
    Command(
        "scenarios",
        "list bundled scenarios and controllers",
        parser.scenarios_arguments,
        cmd_scenarios,
        imports=("wmr_mujoco.config", "wmr_mujoco.control"),
    ),
)
"""Every ``wmr`` command, in the order ``wmr --help`` lists them."""

COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {c.name: c.run for c in REGISTRY}
"""``{name: its function}``, the handler's table (tests replace a command in it)."""


def build_parser() -> argparse.ArgumentParser:
    """The ``wmr`` argument parser."""
    return parser.build_parser(REGISTRY)
