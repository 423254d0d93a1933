"""Run a scenario end to end: build the plant, controller, reference and disturbance,
simulate, and write ``run.mcap``, ``summary.json`` and the figures to an output folder.

This is what ``wmr run`` and each batch job call; the Python example in the README too::

    from wmr_mujoco import config, runner
    outcome = runner.run(config.load("paper-disturbance"), out_dir="runs/example")
    print(outcome.summary["position_error_rms_last10s_m"])
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco

from wmr_mujoco import __version__
from wmr_mujoco import model as model_mod
from wmr_mujoco.config import Scenario, reference_for
from wmr_mujoco.control import Controller, make_controller
from wmr_mujoco.disturbances import Constant, Disturbance, Scaled, Sum, make_disturbance
from wmr_mujoco.interrupts import held_interrupts, pass_on
from wmr_mujoco.outputs import write_json
from wmr_mujoco.plant import AnalyticPlant, MujocoPlant, Plant
from wmr_mujoco.recording import (
    BackgroundMcapRecorder,
    LiveOptions,
    LiveStreamer,
    McapRecorder,
    VideoOptions,
    end_writer,
    start_writer_process,
)
from wmr_mujoco.reference import PathReference
from wmr_mujoco.sim import (
    Member,
    Recorder,
    RecorderError,
    SimResult,
    simulate,
    simulate_population,
)


@dataclass(frozen=True)
class Parts:
    """The objects a scenario is made of, ready for :func:`wmr_mujoco.sim.simulate`."""

    plant: Plant
    controller: Controller
    reference: PathReference
    disturbance: Disturbance
    model_xml: str


def build_disturbance(scn: Scenario) -> Disturbance:
    """The scenario's summed, scaled disturbance; noise terms seeded from ``sim.seed``."""
    terms = []
    for i, term in enumerate(scn.disturbance_terms):
        opts = {k: v for k, v in term.items() if k != "kind"}
        terms.append(make_disturbance(term["kind"], seed=scn.sim.seed * 1000 + i, **opts))
    if not terms:
        return Constant((0.0, 0.0))
    total: Disturbance = terms[0] if len(terms) == 1 else Sum(terms)
    return total if scn.disturbance_scale == 1.0 else Scaled(total, scn.disturbance_scale)


def build(scn: Scenario, *, plant: str | None = None) -> Parts:
    """Build every part of ``scn``; ``plant`` overrides ``sim.plant``."""
    kind = plant or scn.plant
    ph = scn.physics
    xml = model_mod.to_xml(
        scn.robot,
        caster=scn.caster,  # type: ignore[arg-type]
        wheel=scn.wheel,  # type: ignore[arg-type]
        timestep=scn.sim.dt,
        ground=ph.ground,
        contact=ph.contact,
        payload=ph.payload,
        casters=ph.casters,
        suspension=ph.suspension,
    )
    if kind == "mujoco":
        the_plant: Plant = MujocoPlant(
            mujoco.MjModel.from_xml_string(xml), d=scn.robot.d, payload=ph.payload
        )
    elif kind == "analytic":
        the_plant = AnalyticPlant(
            scn.robot,
            scn.analytic_model,  # type: ignore[arg-type]
            timestep=scn.sim.dt,
            payload=ph.payload,
        )
    else:
        raise ValueError(f"--plant: expected mujoco or analytic, got {kind!r}")
    reference = reference_for(scn)
    return Parts(the_plant, make_controller(scn.controller), reference, build_disturbance(scn), xml)


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`run` produced."""

    result: SimResult
    summary: dict[str, Any]
    out_dir: Path | None
    files: list[Path]


def metadata(scn: Scenario, plant: str) -> dict[str, dict[str, str]]:
    """MCAP metadata records: the resolved scenario, parameters, gains, seed, versions."""
    from importlib.metadata import version

    c = scn.controller
    return {
        "scenario": {
            "name": scn.name,
            "description": scn.description,
            "plant": plant,
            "toml": scn.to_toml(),
        },
        "robot": {k: repr(v) for k, v in scn.robot.as_dict().items()},
        "controller": {
            "type": c.type,
            "model": c.model,
            **{f"nominal.{k}": repr(v) for k, v in c.nominal.as_dict().items()},
            **{f"kinematic.{k}": repr(v) for k, v in vars(c.kinematic).items()},
            **{f"torque.{k}": repr(v) for k, v in vars(c.torque).items()},
        },
        "sim": {
            "seed": str(scn.sim.seed),
            "dt": repr(scn.sim.dt),
            "control_dt": repr(scn.sim.control_dt),
            "duration": repr(scn.sim.duration),
        },
        "versions": {
            "wmr-mujoco": __version__,
            "mujoco": version("mujoco"),
            "numpy": version("numpy"),
        },
    }


def run(
    scn: Scenario,
    out_dir: str | Path | None = None,
    *,
    plant: str | None = None,
    log: bool | None = None,
    live: bool = False,
    progress: bool | None = False,
    extra_recorders: Sequence[Recorder] = (),
    scenario_text: str | None = None,
    background_log: bool = True,
    compiled: bool | None = None,
    writer: Any = None,
) -> RunOutcome:
    """Run ``scn``; with ``out_dir`` write ``run.mcap`` and ``summary.json`` there.

    ``log`` defaults to the scenario's ``output.log``; ``output.video`` films the run into
    the log and ``video.mp4`` (:mod:`wmr_mujoco.recording.video`). The log is written by a separate
    process (``background_log``, see :class:`~wmr_mujoco.recording.BackgroundMcapRecorder`)
    unless ``live`` is on. ``compiled`` chooses the step loop as in
    :func:`~wmr_mujoco.sim.simulate`. The paper's figures are drawn from the log by
    :func:`wmr_mujoco.analysis.figures.plot_run` (``wmr run`` does). ``writer``: a log
    writer process the caller started earlier (:func:`~wmr_mujoco.recording.start_writer_process`,
    so that its interpreter starts while the caller loads the scenario); this function owns
    it from the call on: the log adopts it, or it is ended.

    Whatever happens once the log is open, the log is closed (indexed) and
    ``summary.json`` is written before this returns or raises: Ctrl-C, SIGTERM and SIGHUP
    (however many) are only noted while the run steps and shuts down, and end the run at
    the next chunk (``interrupted: true``); a log writer that dies ends the run there too,
    the summary says so (``log_error``), and the error is raised after the summary is
    written.
    """
    kind = plant or scn.plant
    out = Path(out_dir) if out_dir is not None else None
    logging = out is not None and (scn.output.log if log is None else log)
    writer_process = None
    if logging and not live and background_log:
        # The writer's interpreter starts while the model and the reference are built.
        writer_process = writer or start_writer_process()
    elif writer is not None:
        end_writer(writer, at_once=True)  # no log for it to write
    try:
        parts = build(scn, plant=kind)
    except BaseException:
        if writer_process is not None:
            end_writer(writer_process)
        raise
    files: list[Path] = []
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    log_error: RecorderError | None = None
    result: SimResult | None = None
    with held_interrupts() as noted:
        try:
            with ExitStack() as stack:
                if writer_process is not None:
                    stack.callback(end_writer, writer_process)  # unless a recorder adopts it
                recorders = list(extra_recorders)
                o = scn.output
                live_opts = (
                    LiveOptions(host=o.live_host, port=o.live_port, rate_hz=o.live_rate_hz)
                    if live
                    else None
                )
                video = None
                if o.video and (logging or live):
                    mp4 = out / "video.mp4" if logging and out is not None else None
                    video = VideoOptions(
                        rate_hz=o.video_rate_hz, width=o.video_width,
                        height=o.video_height, mp4=None if mp4 is None else str(mp4),
                    )  # fmt: skip
                    if mp4 is not None:
                        files.append(mp4)
                if logging and out is not None:
                    mcap_path = out / "run.mcap"
                    log_args = _log_args(scn, parts, kind, scenario_text, video)
                    # Encoding the log costs about what the simulation does; a writer process
                    # does it on another core unless the same recorder serves a live view.
                    recorder: McapRecorder | BackgroundMcapRecorder
                    if live_opts is not None or writer_process is None:
                        recorder = McapRecorder(mcap_path, live=live_opts, **log_args)
                    else:
                        stack.pop_all()  # adopted: the recorder ends the writer itself
                        recorder = BackgroundMcapRecorder(
                            mcap_path, process=writer_process, **log_args
                        )
                    stack.enter_context(recorder)
                    recorders.append(recorder)
                    files.append(mcap_path)
                elif live_opts is not None:
                    scene = _recording_options(scn, parts, video)
                    recorders.append(stack.enter_context(LiveStreamer(live=live_opts, **scene)))
                result = simulate(
                    parts.plant,
                    parts.controller,
                    parts.reference,
                    parts.disturbance,
                    scn.sim,
                    recorders=recorders,
                    progress=progress,
                    compiled=compiled,
                )
                log_error = result.recorder_error
        except RecorderError as exc:  # opening or closing the log: not the run's fault
            if result is None:
                raise
            log_error = log_error or exc
        summary = _summary(scn, result, log_error)
        if out is not None:
            write_json(out / "summary.json", summary)
            files.append(out / "summary.json")
    if log_error is not None:
        raise log_error
    late = noted()
    if late is not None and not result.interrupted:
        # Noted after the last step (closing the log, writing the summary): the run is
        # whole and kept, and the signal goes on to whoever runs it now, so that a batch or
        # a study run in this process stops instead of losing the Ctrl-C.
        pass_on(late)
    return RunOutcome(result, summary, out, files)


def _recording_options(
    scn: Scenario, parts: Parts, video: VideoOptions | None = None
) -> dict[str, Any]:
    """What the log and the live view draw the scene with (the reference path costs 500
    samples of the reference), and the camera's ``video`` if any."""
    return {
        **({"video": video} if video is not None else {}),
        "model_xml": parts.model_xml,
        # The scene's shapes come from the compiled model: the MuJoCo plant's own, or (the
        # analytic plant) the recorder compiles the same MJCF.
        "model": parts.plant.model if isinstance(parts.plant, MujocoPlant) else None,
        "display_rate_hz": scn.output.display_rate_hz,
        "scene_rate_hz": scn.output.scene_rate_hz,
        "d": scn.robot.d,
        "reference_path": parts.reference.path(scn.sim.duration),
        "tau_max": scn.controller.torque.tau_max,
    }


def run_population(
    scenarios: Sequence[Scenario],
    out_dirs: Sequence[Path | None] | None = None,
    *,
    log: bool | None = None,
    keep_signals: bool = False,
    threads: int = 1,
    compiled: bool | None = None,
    progress: bool | None = False,
) -> list[RunOutcome | Exception]:
    """Run ``scenarios`` as one population (:func:`~wmr_mujoco.sim.simulate_population`):
    the runs whose compiled types agree are stepped by one call, on ``threads`` threads.

    With ``out_dirs[i]``, run ``i`` writes its ``run.mcap`` (in this process; ``log``
    defaults to the scenario's ``output.log``) and ``summary.json`` there, as :func:`run`
    does. ``keep_signals`` keeps every run's rows
    in its result (else only its summary: a population's memory then grows with its
    size, not with its runs' length). A run that cannot be built is its exception in the
    list, in its place; the others run.
    """
    dirs = list(out_dirs) if out_dirs is not None else [None] * len(scenarios)
    outcomes: list[RunOutcome | Exception | None] = [None] * len(scenarios)
    members: dict[int, Member] = {}
    files: dict[int, list[Path]] = {}
    with held_interrupts() as noted, ExitStack() as stack:
        for i, (scn, out) in enumerate(zip(scenarios, dirs, strict=True)):
            try:
                parts = build(scn)
                recorders: list[Recorder] = []
                files[i] = []
                if out is not None:
                    out.mkdir(parents=True, exist_ok=True)
                    if scn.output.log if log is None else log:
                        recorders.append(stack.enter_context(_log_recorder(scn, parts, out)))
                        files[i].append(out / "run.mcap")
                members[i] = Member(parts.plant, parts.controller, parts.reference,
                                    parts.disturbance, scn.sim, recorders=recorders,
                                    compiled=compiled, keep_signals=keep_signals)  # fmt: skip
            except Exception as exc:
                outcomes[i] = exc
        results = simulate_population(list(members.values()), threads=threads, progress=progress)
    for i, result in zip(members, results, strict=True):
        scn, out = scenarios[i], dirs[i]
        summary = _summary(scn, result, result.recorder_error)
        if out is not None:
            write_json(out / "summary.json", summary)
            files[i].append(out / "summary.json")
        outcomes[i] = RunOutcome(result, summary, out, files[i])
    late = noted()
    if late is not None and not any(r.interrupted for r in results):
        pass_on(late)  # noted after the last steps (closing the logs): as in :func:`run`
    return [o if o is not None else RuntimeError("not run") for o in outcomes]


def _log_recorder(scn: Scenario, parts: Parts, out: Path) -> McapRecorder:
    """The in-process log of a run of ``scn`` in ``out``."""
    return McapRecorder(out / "run.mcap", **_log_args(scn, parts, scn.plant, None))


def _log_args(
    scn: Scenario,
    parts: Parts,
    plant: str,
    scenario_text: str | None,
    video: VideoOptions | None = None,
) -> dict[str, Any]:
    """The metadata, attachments and scene of a run's log."""
    return {
        "metadata": metadata(scn, plant),
        "attachments": {
            "model.xml": parts.model_xml.encode(),
            "scenario.toml": (scenario_text or scn.to_toml()).encode(),
            "scenario.resolved.toml": scn.to_toml().encode(),
        },
        **_recording_options(scn, parts, video),
    }


def _summary(scn: Scenario, result: SimResult, log_error: BaseException | None) -> dict[str, Any]:
    """``summary.json`` of a run: the scenario's name, the result's summary, a log error."""
    summary = {"scenario": scn.name, **result.summary}
    if log_error is not None:
        summary["log_error"] = str(log_error)
    return summary
