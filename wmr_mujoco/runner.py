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
    end_writer,
    start_writer_process,
)
from wmr_mujoco.reference import PathReference
from wmr_mujoco.sim import Recorder, RecorderError, SimResult, simulate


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

    ``log`` defaults to the scenario's ``output.log``. The log is written by a separate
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
    logging = out is not None and (scn.output["log"] if log is None else log)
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
                live_opts = (
                    LiveOptions(host=scn.output["live_host"], port=scn.output["live_port"])
                    if live
                    else None
                )
                common = _recording_options(scn, parts) if logging or live else {}
                if logging and out is not None:
                    mcap_path = out / "run.mcap"
                    log_args: dict[str, Any] = {
                        "metadata": metadata(scn, kind),
                        "attachments": {
                            "model.xml": parts.model_xml.encode(),
                            "scenario.toml": (scenario_text or scn.to_toml()).encode(),
                            "scenario.resolved.toml": scn.to_toml().encode(),
                        },
                        **common,
                    }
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
                    recorders.append(stack.enter_context(LiveStreamer(live=live_opts, **common)))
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
        summary = {"scenario": scn.name, **result.summary}
        if log_error is not None:
            summary["log_error"] = str(log_error)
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


def _recording_options(scn: Scenario, parts: Parts) -> dict[str, Any]:
    """What the log and the live view draw the scene with (the reference path costs 500
    samples of the reference)."""
    return {
        "model_xml": parts.model_xml,
        # The scene's shapes come from the compiled model: the MuJoCo plant's own, or (the
        # analytic plant) the recorder compiles the same MJCF.
        "model": parts.plant.model if isinstance(parts.plant, MujocoPlant) else None,
        "display_rate_hz": scn.output["display_rate_hz"],
        "scene_rate_hz": scn.output["scene_rate_hz"],
        "d": scn.robot.d,
        "reference_path": parts.reference.path(scn.sim.duration),
    }
