"""Measure every figure of docs/physics.md, draw its pictures, and write them into the page.

    python scripts/physics_figures.py                  # everything (the longest: every measurement)
    python scripts/physics_figures.py support contact  # some sections; the rest as they were
    python scripts/physics_figures.py --render         # only rewrite the page from the JSON
    python scripts/physics_figures.py --check          # exit 1 if the page is not the JSON's

Each section (:data:`SECTIONS`) runs the bundled scenarios or the measurement scripts
(``scripts/support_loads.py``, ``scripts/contact_settings.py``; ``wmr stress`` for the
stress tables), draws its PNG into docs/ and returns its numbers; they are stored in
``docs/physics_figures.json`` ({section: {name: value}}). In ``docs/physics.md`` every
measured number sits in a mark, ``<!--f:section.name:format-->text<!--/f-->`` (the text is
the value in that Python format), every generated table between ``<!--t:section.name-->``
and ``<!--/t-->`` (docs/mujoco.md's native motor too): :func:`render` rewrites them from
the JSON, and
``tests/integration/test_physics.py`` checks that the page is the JSON's and that a
sample of the JSON matches a fresh computation.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from matplotlib.figure import Figure

from wmr_mujoco import config, runner
from wmr_mujoco.analysis.compare import compare_log
from wmr_mujoco.model import CONTACT, build_model, caster_supports
from wmr_mujoco.model.ground import GRAVITY, OUTER, FrictionRegion, Ground, terrain_heights
from wmr_mujoco.model.mjcf import CASTER_RADIUS_FRACTION
from wmr_mujoco.model.support import SPRING_SAG, spring_damping, spring_stiffness
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant import MujocoPlant
from wmr_mujoco.plant.motor import steady_torque
from wmr_mujoco.signals import Signals
from wmr_mujoco.sim import simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
import contact_settings  # (the measurement scripts beside this one)
import native_motor
import support_loads

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGE = DOCS / "physics.md"
PAGES = (PAGE, DOCS / "mujoco.md")
"""The pages with marks: this page, and mujoco.md's native motor."""
JSON = DOCS / "physics_figures.json"
PAPER = RobotParams()
DPI = 80
Numbers = dict[str, Any]


def _save(fig: Figure, path: Path) -> None:
    fig.savefig(path, dpi=DPI, pil_kwargs={"optimize": True})
    print(f"wrote {path}")


def _run(name: str, sets: list[str] | None = None, plant: str = "mujoco") -> Signals:
    res = runner.run(config.load(name, sets or []), plant=plant).result
    assert res.signals is not None
    return res.signals


# --------------------------------------------------------------------------- support
def support(out: Path) -> Numbers:
    """The caster supports measured by scripts/support_loads.py, and the chosen springs."""
    rows = {}
    for name, cand in support_loads.CANDIDATES.items():
        rows[name] = support_loads.measure(
            cand, with_fidelity=name in ("rigid, 2 casters", support_loads.CHOSEN)
        )
    front = caster_supports(PAPER, "ball")[0]
    supports = caster_supports(PAPER, "ball")
    k = spring_stiffness(PAPER)
    chosen = rows[support_loads.CHOSEN]
    rigid = rows["rigid, 2 casters"]
    return {
        "candidates": rows,
        "wheel_N": (PAPER.m * GRAVITY - front.load) / 2.0,
        "front_N": front.load,
        "weight_N": PAPER.m * GRAVITY,
        "x_front_m": front.contact,
        "bound_per_Nm": 1.0 / front.contact,
        "sag_cm": 100 * SPRING_SAG,
        "stiffness_N_m": k,
        "damping_N_s_m": spring_damping(PAPER, supports, 1e-3),
        "preload_mm": 1e3 * front.preload / k,
        "rigid_rest_N": rigid["rest_load_N"],
        "rigid_loads_N": [d["load"] for d in rigid["mu=1"]["demand"]],
        "rigid_fidelity": rigid["fidelity"],
        "fidelity": chosen["fidelity"],
        "traction_1_5": max(chosen[f"mu={mu:g}"]["demand"][2]["traction"] for mu in (0.3, 1.0)),
        "jump_1_5_mm": max(chosen[f"mu={mu:g}"]["demand"][2]["jump_mm"] for mu in (0.3, 1.0)),
        "tip_deg": rows["rigid, 1 caster"]["tipping_pitch_deg"],
        "pitch_deg": chosen["tipping_pitch_deg"],
    }


def _support_table(rows: dict[str, Any]) -> str:
    head = (
        "| support | wheel at rest (N) | breakaway (grips), mu = 0.3 / 1 | load change to it "
        "(N) / what the balance explains | traction at 1.5 grips, mu = 0.3 / 1 | pitch at "
        "d = 0 under 15 N m |\n|---|---|---|---|---|---|\n"
    )
    lines = []
    for name in sorted(rows, key=list(support_loads.CANDIDATES).index):  # the script's order
        m = rows[name]
        a, b = (m[f"mu={mu:g}"]["breakaway"] for mu in (0.3, 1.0))
        brk = " / ".join(
            "none" if math.isinf(x["factor"]) else f"{x['factor']:.3f}" for x in (a, b)
        )
        change = " / ".join(
            f"{x['load'] - x['below_load']:+.1f} (&plusmn;{max(abs(v) for v in x['bound']):.1f})"
            for x in (a, b)
        )
        trac = " / ".join(f"{m[f'mu={mu:g}']['demand'][2]['traction']:.2f}" for mu in (0.3, 1.0))
        lines.append(
            f"| {name} | {m['rest_load_N']:.1f} | {brk} | {change} | {trac} | "
            f"{m['tipping_pitch_deg']:.2g} deg |"
        )
    return head + "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- contact
def contact(out: Path) -> Numbers:
    """scripts/contact_settings.py's table: each contact setting against Coulomb's law."""
    table = {}
    for name, settings in contact_settings.VARIANTS.items():
        cells = [contact_settings.measure(settings, mu) for mu in contact_settings.FRICTIONS]
        table[name] = {
            "slip": [c.slip_ratio for c in cells],
            "creep_mm_s": [c.creep_mm_s for c in cells],
            "spin_load": cells[1].spin_load,
            "spin_jump_mm": cells[1].spin_jump_mm,
        }
    default = table["default"]
    jumps = [c["spin_jump_mm"] for c in table.values()]
    return {
        "table": table,
        "load_N": support_loads.rest_load(support_loads.Candidate()),
        "creep_max_mm_s": max(default["creep_mm_s"]),
        "creep_margin": 10.0 / max(default["creep_mm_s"]),
        "jump_min_cm": min(jumps) / 10,
        "jump_max_cm": max(jumps) / 10,
    }


def _contact_table(table: dict[str, Any]) -> str:
    head = (
        "| setting | slip: f / (mu N), mu = 0.05 / 0.3 / 1 | grip creep (mm/s), mu = 0.05 / 0.3 "
        "/ 1 | spin-up: peak N / N0, jump (mm), mu = 0.3 |\n|---|---|---|---|\n"
    )
    lines = [
        f"| {name} | {' / '.join(f'{x:.4f}' for x in c['slip'])} | "
        f"{' / '.join(f'{x:.2g}' for x in c['creep_mm_s'])} | "
        f"{c['spin_load']:.0f}, {c['spin_jump_mm']:.0f} |"
        for name, c in sorted(
            table.items(), key=lambda kv: list(contact_settings.VARIANTS).index(kv[0])
        )
    ]
    return head + "\n".join(lines) + "\n"


def spinup(out: Path) -> Numbers:
    """The paper's start: torque peaks against the grip; a bare sphere spun on a plane."""
    sig = _run("paper-disturbance", ["sim.duration=0.5"])
    early = sig.t < 0.1
    peaks = np.abs(sig.tau[early]).max(axis=0)
    wheel = (PAPER.m * GRAVITY - caster_supports(PAPER, "ball")[0].load) / 2.0
    spinning = np.abs(sig["slip_velocity"][:, :2]).max(axis=1) > 1e-3
    # A bare sphere (the wheel's radius and mass) on the floor, spun about a horizontal axis.
    xml = f"""<mujoco><option timestep="0.001" integrator="implicitfast" cone="elliptic"
      impratio="{CONTACT.impratio}"/><worldbody><geom name="floor" type="plane" size="0 0 1"/>
      <body pos="0 0 {PAPER.r}"><freejoint/><geom type="sphere" size="{PAPER.r}"
      mass="{PAPER.m_w}" solref="0.002 1" solimp="0.9 0.95 0.001"/></body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, 200)
    peak = 0.0
    f = np.zeros(6)
    for _ in range(600):
        d.qfrc_applied[4] = 100.0  # N m about y
        mujoco.mj_step(m, d)
        for i in range(d.ncon):
            mujoco.mj_contactForce(m, d, i, f)
            peak = max(peak, f[0])
    return {
        "tau_peak_min_Nm": float(peaks.min()),
        "tau_peak_max_Nm": float(peaks.max()),
        "grip_Nm": wheel * PAPER.r,
        "casters_N": PAPER.m * GRAVITY - 2 * wheel,
        "weight_N": PAPER.m * GRAVITY,
        "spin_ms": 1e3 * float(sig.t[spinning].max()) if spinning.any() else 0.0,
        "spin_periods": int(spinning.sum()),
        "spin_peak_m_s": float(np.abs(sig["slip_velocity"][:, :2]).max()),
        "tau_peak_at_ms": 1e3 * float(sig.t[np.argmax(np.abs(sig.tau[:, 0]) * early)]),
        "sphere_load": peak / (PAPER.m_w * GRAVITY),
    }


# --------------------------------------------------------------------------- ground
def ice(out: Path) -> Numbers:
    """Slip on the ice patch: slip ratio of each wheel, lateral slip, Pc's x."""
    scn = config.load("ice-patch")
    mu = scn.physics.ground.regions[0].friction
    x0, x1 = scn.physics.ground.regions[0].x
    sig = _run("ice-patch", ["sim.duration=40"])
    calm = _run("ice-patch", ["sim.duration=40", "ground.regions=[]"])
    fig = Figure(figsize=(7.5, 4.6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    t = sig.t
    p0 = sig["pose"][:, 0] - PAPER.d * np.cos(sig["pose"][:, 2])
    on = (p0 > x0) & (p0 < x1)
    for ax in (ax1, ax2):
        ax.fill_between(t, 0, 1, where=on, color="tab:blue", alpha=0.12,
                        transform=ax.get_xaxis_transform(), label="P0 over the patch")  # fmt: skip
    ax1.plot(t, np.abs(calm["slip_ratio"][:, 0]), color="grey", lw=0.8, label="right, no patch")
    ax1.plot(t, np.abs(sig["slip_ratio"][:, 0]), color="tab:red", lw=0.8, label="right wheel")
    ax1.plot(t, np.abs(sig["slip_ratio"][:, 1]), color="tab:orange", lw=0.8, label="left wheel")
    ax1.set_yscale("log")
    ax1.set_ylim(1e-6, 3)
    ax1.set_ylabel("|slip ratio|")
    ax1.legend(fontsize=7, loc="upper left", ncol=2)
    ax2.plot(t, np.abs(sig["slip_velocity"][:, 0]), color="tab:red", lw=0.8,
             label="longitudinal, right (m/s)")  # fmt: skip
    ax2.plot(t, np.abs(sig["slip"]), color="k", lw=0.8, label="constraint residual (m/s)")
    ax2.set_yscale("log")
    ax2.set_ylim(1e-7, 10)
    ax2.set_xlabel("time (s)")
    ax2.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"ice-patch: paper case i across friction {mu:g} (x = {x0:g}-{x1:g} m)",
                 fontsize=10)  # fmt: skip
    _save(fig, out / "physics_ice.png")
    slip = np.abs(sig["slip_velocity"][on, :2])
    return {
        "friction": mu,
        "on_patch_s": [float(t[on].min()), float(t[on].max())],
        "slip_peak_mm_s": 1e3 * float(slip.max()),
        "slip_rms_mm_s": 1e3 * float(np.sqrt(np.mean(slip**2))),
        "slip_above_s": 1e-3 * float(np.sum(np.abs(sig["slip_ratio"][on]).max(axis=1) > 0.1)),
        "calm_slip_peak_mm_s": 1e3 * float(np.abs(calm["slip_velocity"][on, :2]).max()),
    }


def slope(out: Path) -> Numbers:
    """Steady torque per wheel climbing slopes at 0.2 m/s against m g sin(slope) r / 2."""
    slopes = np.array([0.0, 0.05, 0.1, 0.15, 0.2, 0.25])
    measured = []
    for a in slopes:
        sig = _run("paper-nominal", [
            f"ground.slope={a}", "reference.kind=line", "reference.start=[0.3, 0.0]",
            "reference.speed=0.2", "sim.pose0=[0.3, 0.0, 0.0]", "sim.v0=[0.2, 0.0]",
            "sim.duration=12",
        ])  # fmt: skip
        measured.append(sig.tau[sig.t > 5.0].mean(axis=0))
    m = np.array(measured)
    want = PAPER.m * GRAVITY * np.sin(slopes) * PAPER.r / 2
    fig = Figure(figsize=(5.5, 3.6), layout="constrained")
    ax = fig.subplots()
    s = np.linspace(0, slopes[-1], 50)
    ax.plot(s, PAPER.m * GRAVITY * np.sin(s) * PAPER.r / 2, color="k", lw=1,
            label="m g sin(slope) r / 2")  # fmt: skip
    ax.plot(slopes, m[:, 0], "o", color="tab:red", label="MuJoCo, right wheel")
    ax.plot(slopes, m[:, 1], "x", color="tab:blue", label="MuJoCo, left wheel")
    ax.set_xlabel("slope (rad)")
    ax.set_ylabel("steady wheel torque (N m)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title("climbing at 0.2 m/s: the torque of statics", fontsize=10)
    _save(fig, out / "physics_slope.png")
    rel = np.abs(m[1:] - want[1:, None]) / want[1:, None]
    return {"max_error_pct": 100 * float(rel.max()), "max_slope_rad": float(slopes[-1])}


def terrain(out: Path) -> Numbers:
    """The seeded terrain of rough-terrain and the chassis's pitch and roll on it."""
    scn = config.load("rough-terrain", ["sim.duration=60"])
    sig = _run("rough-terrain", ["sim.duration=60"])
    t = scn.physics.ground.terrain
    h = terrain_heights(t)
    fig = Figure(figsize=(8.0, 5.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, height_ratios=[1.3, 1])
    x0, x1, y0, y1 = t.area
    im = ax1.imshow(h * 100, origin="lower", extent=(x0, x1, y0, y1), cmap="terrain")
    ax1.plot(sig.pose[:, 0], sig.pose[:, 1], color="k", lw=1, label="Pc")
    fig.colorbar(im, ax=ax1, label="height (cm)")
    ax1.set_xlabel("x (m)")
    ax1.set_ylabel("y (m)")
    ax1.legend(fontsize=8, loc="upper left")
    att = sig["attitude"]
    ax2.plot(sig.t, np.degrees(att[:, 2]), lw=0.8, label="pitch")
    ax2.plot(sig.t, np.degrees(att[:, 1]), lw=0.8, label="roll")
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("chassis (deg)")
    ax2.legend(fontsize=8)
    fig.suptitle(f"rough-terrain: {100 * t.amplitude:g} cm peak to peak, {t.wavelength:g} m "
                 f"wavelength, seed {t.seed}", fontsize=10)  # fmt: skip
    _save(fig, out / "physics_terrain.png")
    return {
        "pitch_max_deg": float(np.degrees(np.abs(att[:, 2]).max())),
        "roll_max_deg": float(np.degrees(np.abs(att[:, 1]).max())),
    }


def casters(out: Path) -> Numbers:
    """A 1 cm bump at x = 3 m under the front caster: two casters against one."""
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    numbers: Numbers = {}
    front = caster_supports(PAPER, "ball")[0].mount
    for n, suspension, color in ((2, "rigid", "grey"), (2, "sprung", "tab:red"),
                                 (1, "sprung", "tab:green")):  # fmt: skip
        res = runner.run(config.load("paper-nominal", [
            "sim.duration=16", f"robot.casters={n}", "ground.bumps=[{x = 3.0, height = 0.01}]",
            f"robot.suspension={suspension}",
        ])).result  # fmt: skip
        sig = res.signals
        assert sig is not None
        heading = sig.pose[:, 2]
        x_front = sig.pose[:, 0] + (front - PAPER.d) * np.cos(heading)
        meets = float(sig.t[np.argmax(x_front > 3.0 - CASTER_RADIUS_FRACTION * PAPER.r)])
        keep = sig.t > 11.0
        label = f"{n} {suspension} caster{'s' if n > 1 else ''}" + (
            " (diverged)" if res.diverged else ""
        )
        ax1.plot(sig.t[keep], sig.pose[keep, 0], color=color, lw=1, label=label)
        ax2.plot(sig.t[keep], np.abs(sig["slip_ratio"][keep, 1]), color=color, lw=0.8,
                 label=label)  # fmt: skip
        after = sig.t > meets
        numbers[f"casters_{n}" + ("_rigid" if suspension == "rigid" else "")] = {
            "diverged": bool(res.diverged),
            "diverged_s": float(sig.t[-1]) if res.diverged else None,
            "meets_s": meets,
            "slip_peak": float(np.abs(sig["slip_ratio"][after]).max()),
            "pitch_max_deg": float(np.degrees(np.abs(sig["attitude"][after, 2]).max())),
        }
    ax1.set_ylabel("x of Pc (m)")
    ax1.legend(fontsize=8)
    ax2.set_yscale("log")
    ax2.set_ylabel("|slip ratio|, left")
    ax2.set_xlabel("time (s)")
    fig.suptitle(f"a 1 cm bump at x = 3 m meets the front caster at t = "
                 f"{numbers['casters_2']['meets_s']:.1f} s", fontsize=10)  # fmt: skip
    _save(fig, out / "physics_casters.png")
    rc = CASTER_RADIUS_FRACTION * PAPER.r
    edge = 0.03
    c = (rc - edge) / rc
    numbers["edge_cm"] = 100 * edge
    numbers["edge_force_ratio"] = math.sqrt(1 - c * c) / c  # horizontal / vertical at the edge
    return numbers


def slip(out: Path) -> Numbers:
    """The slip ratio under 2 N m per wheel from rest on the floor and on ice (0.05)."""

    def run(ground: Ground) -> float:
        plant = MujocoPlant(build_model(ground=ground), d=PAPER.d)
        plant.reset()
        plant.set_torques((2.0, 2.0))
        ratio = 0.0
        for k in range(1000):
            plant.step()
            if k > 200:
                r = plant.read()
                ratio = max(ratio, abs(r.slip_ratio_r), abs(r.slip_ratio_l))
        return ratio

    ice_floor = Ground(regions=(FrictionRegion((-OUTER, OUTER), (-OUTER, OUTER), 0.05),))
    return {"floor": run(Ground()), "ice": run(ice_floor)}


# --------------------------------------------------------------------------- payload, motors
def payload(out: Path) -> Numbers:
    """The payload's truth beside d_hat: dropped at 30 s, and sliding."""
    fig = Figure(figsize=(7.5, 4.6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    numbers: Numbers = {}
    for name, color in (("payload-drop", "tab:red"), ("payload-slide", "tab:blue")):
        sig = _run(name)
        truth = sig["truth"]
        ax1.plot(sig.t, truth[:, 0], color=color, lw=1, label=f"{name}: m")
        ax2.plot(sig.t, truth[:, 2], color=color, lw=1, label=f"{name}: true d")
        ax2.plot(sig.t, sig.d_hat, color=color, lw=1, ls="--", label=f"{name}: d_hat")
        pose = sig["payload_pose"]
        numbers[name] = {
            "m_start_kg": float(truth[0, 0]),
            "m_end_kg": float(truth[-1, 0]),
            "d_start_m": float(truth[0, 2]),
            "d_end_m": float(truth[-1, 2]),
            "d_range_mm": 1e3 * float(np.ptp(truth[sig.t > 5.0, 2])),
            "d_hat_end_m": float(sig.d_hat[-1]),
        }
        if name == "payload-slide":
            # How far it slid back on the deck in the start-up (chassis frame, along x).
            c, s = np.cos(sig.pose[:, 2]), np.sin(sig.pose[:, 2])
            p0x = sig.pose[:, 0] - PAPER.d * c
            p0y = sig.pose[:, 1] - PAPER.d * s
            along = (pose[:, 0] - p0x) * c + (pose[:, 1] - p0y) * s
            numbers[name]["slid_cm"] = 100 * float(along[0] - along[sig.t < 5.0].min())
    ax1.set_ylabel("mass (kg)")
    ax1.legend(fontsize=7)
    ax2.set_ylabel("d (m)")
    ax2.set_xlabel("time (s)")
    ax2.legend(fontsize=7, ncol=2)
    fig.suptitle("the moving truth beside the adaptive estimate d_hat (eq. 10)", fontsize=10)
    _save(fig, out / "physics_payload.png")
    return numbers


class _FullVoltage:
    """Asks for more torque than the motors give: the driver applies its full voltage."""

    name = "full-voltage"

    def reset(self, dt: float) -> None:
        pass

    def compute(self, t: float, pose: object, v: object, ref: object) -> object:
        from wmr_mujoco.control import ControlOutput

        z = (0.0, 0.0)
        return ControlOutput((500.0, 500.0), z, z, z, (0.0, 0.0, 0.0), z, z, z, 0.0, z)

    def adaptive_state(self) -> dict[str, float]:
        return {}


def motor(out: Path) -> Numbers:
    """The motors' steady speed and torque at full voltage on slopes: on the line."""
    volts = 6.0
    pts = []
    for a in (0.0, 0.05, 0.1, 0.15, 0.2):
        scn = config.load("paper-nominal", [
            "motor.enabled=true", f"motor.voltage_limit={volts}", f"ground.slope={a}",
            "sim.duration=3", "sim.max_position_error=1000",
        ])  # fmt: skip
        parts = runner.build(scn)
        res = simulate(parts.plant, _FullVoltage(), parts.reference, parts.disturbance, scn.sim)  # type: ignore[arg-type]
        sig = res.signals
        assert sig is not None
        late = sig.t > 2.0
        pts.append((sig["wheel_speed"][late, 0].mean(), sig["tau_motor"][late, 0].mean()))
    p = scn.sim.motor
    assert p is not None
    w = np.linspace(0, volts / (p.back_emf_constant * p.gear_ratio), 50)
    fig = Figure(figsize=(5.5, 3.6), layout="constrained")
    ax = fig.subplots()
    ax.plot(w, [steady_torque(p, volts, x) for x in w], color="k", lw=1,
            label=f"(N k_t / R)(V - k_e N omega), V = {volts:g} V")  # fmt: skip
    pts_a = np.array(pts)
    ax.plot(pts_a[:, 0], pts_a[:, 1], "o", color="tab:red", label="MuJoCo, slopes 0 to 0.2 rad")
    ax.set_xlabel("wheel speed (rad/s)")
    ax.set_ylabel("wheel torque (N m)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title("DC motor: the steady states lie on its speed-torque line", fontsize=10)
    _save(fig, out / "physics_motor.png")
    off = [abs(tq - steady_torque(p, volts, om)) for om, tq in pts]
    return {"line_error_Nm": float(max(off)), "torque_limit_Nm": p.torque_limit}


def encoders(out: Path) -> Numbers:
    """Encoder speed error against its bound, and the mismatched odometry."""
    fig = Figure(figsize=(7.5, 4.6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1)
    dt = 1e-3
    worst = 0.0
    for cpr, color in ((4096, "tab:blue"), (1024, "tab:orange")):
        sig = _run("paper-disturbance", ["sim.duration=4", f"sim.sensor.encoder_cpr={cpr}"])
        err = sig["wheel_speed_est"][1:, 0] - np.diff(sig["wheel_angle"][:, 0]) / dt
        bound = 2 * math.pi / (cpr * dt)
        worst = max(worst, float(np.abs(err).max() / bound))
        ax1.plot(sig.t[1:], err, color=color, lw=0.5, label=f"{cpr} counts/rev")
        ax1.axhline(bound, color=color, ls="--", lw=0.8)
        ax1.axhline(-bound, color=color, ls="--", lw=0.8)
    ax1.set_ylabel("speed error (rad/s)")
    ax1.set_xlabel("time (s); dashed: one count per period, 2 pi / (cpr T)")
    ax1.legend(fontsize=7, loc="upper right")
    scn = config.load("kinematic-mismatch")
    sig = _run("kinematic-mismatch", ["sim.duration=20"])
    ax2.plot(sig.t, sig.v[:, 0], color="k", lw=1, label="true u")
    ax2.plot(sig.t, sig["v_meas"][:, 0], color="tab:red", lw=0.5, alpha=0.7,
             label=f"u from the encoders, nominal r = {scn.controller.nominal.r:g} m "
                   f"(plant {scn.robot.r:g})")  # fmt: skip
    ax2.set_ylabel("u (m/s)")
    ax2.set_xlabel("time (s)")
    ax2.legend(fontsize=7)
    fig.suptitle("encoders: quantization bound, and odometry with the wrong radius", fontsize=10)
    _save(fig, out / "physics_encoders.png")
    moving = np.abs(sig.v[:, 0]) > 0.05
    ratio = float(np.mean(sig["v_meas"][moving, 0]) / np.mean(sig.v[moving, 0]))
    return {
        "worst_over_bound": worst,
        "resolution_rad_s": 2 * math.pi / (4096 * dt),
        "resolution_m_s": PAPER.r * 2 * math.pi / (4096 * dt),
        "radius_pct": 100 * (scn.robot.r / scn.controller.nominal.r - 1),
        "u_low_pct": 100 * (1 - ratio),
    }


def validity(out: Path) -> Numbers:
    """compare's validity report for a patch of friction 0.1, and for the bundled patch."""
    numbers: Numbers = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, sets in (("low", ["ground.regions.0.friction=0.1"]), ("bundled", [])):
            scn = config.load("ice-patch", ["sim.duration=26", *sets])
            outcome = runner.run(scn, Path(tmp) / name)
            report = compare_log(Path(tmp) / name / "run.mcap", Path(tmp) / f"{name}-compare")
            v = report["validity"]
            ol = v["open_loop"]
            first = ol["first_exceeded_s"]
            before = int(first) if first is not None else len(ol["position_error_m"])
            numbers[name] = {
                "first_exceeded_s": first,
                "before_mm": 1e3 * float(max(ol["position_error_m"][: max(before - 1, 1)])),
                "departs_1cm_s": v["closed_loop"]["first_exceeded_s"].get("0.01"),
                "diverged_s": float(outcome.summary["duration_s"])
                if outcome.summary["diverged"]
                else None,
            }
            if name == "low":
                data = (Path(tmp) / "low-compare" / "validity.png").read_bytes()
    (out / "physics_validity.png").write_bytes(data)
    print(f"wrote {out / 'physics_validity.png'}")
    return numbers


# --------------------------------------------------------------------------- native motor
def native(out: Path) -> Numbers:
    """scripts/native_motor.py: MuJoCo's dcmotor and sensor delay against the hand-written."""
    numbers: Numbers = {
        name: native_motor.compare(case) for name, case in native_motor.CASES.items()
    }
    numbers["sensor_delay"] = native_motor.delay()
    return numbers


def _native_table(numbers: dict[str, Any]) -> str:
    head = (
        "| case | command and motor | largest torque difference (N m) | largest current "
        "difference (A) | final wheel speed, hand-written / native (rad/s) |\n"
        "|---|---|---|---|---|\n"
    )
    numbers = {k: v for k, v in numbers.items() if k != "sensor_delay"}
    lines = [
        f"| {name} | {r['what']} | {r['torque_diff_Nm']:.2g} (of {r['torque_peak_Nm']:.3g}) | "
        f"{r['current_diff_A']:.2g} | "
        f"{r['speed_end_rad_s'][0]:.4g} / {r['speed_end_rad_s'][1]:.4g} |"
        for name, r in sorted(numbers.items(), key=lambda kv: list(native_motor.CASES).index(kv[0]))
    ]
    return head + "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- stress
def stress(out: Path) -> Numbers:
    """``wmr stress`` with its defaults: the breakdown table and the heat maps."""
    from wmr_mujoco.sweep.stress import EFFECTS, breakdown_table

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "wmr_mujoco.cli", "stress", "--out", f"{tmp}/stress"]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        report = json.loads(Path(f"{tmp}/stress/stress.json").read_text("utf-8"))
        for png in ("stress_outcome.png", "stress_position_error_rms_last10s_m.png"):
            shutil.copyfile(f"{tmp}/stress/{png}", out / png)
            print(f"wrote {out / png}")
    effects = [
        {"name": e.name, "key": e.key, "label": e.label, "unit": e.unit,
         "severities": list(e.severities)}
        for e in EFFECTS.values()
    ]  # fmt: skip
    runs = sum(len(e["severities"]) for e in effects) * len(report["controllers"])
    breakdown = {n: e["breakdown"] for n, e in report["effects"].items()}
    return {"breakdown_table": breakdown_table(report), "effects": effects, "runs": runs,
            "duration_s": report["duration_s"], "max_error_m": report["max_error_m"],
            "breakdown": breakdown}  # fmt: skip


def _effects_table(effects: list[dict[str, Any]]) -> str:
    head = "| effect | key | what | severities, mildest first |\n|---|---|---|---|\n"
    return head + "\n".join(
        f"| {e['name']} | `{e['key']}` | {e['label']} | "
        f"{', '.join(f'{s:g}' for s in e['severities'])}{' ' + e['unit'] if e['unit'] else ''} |"
        for e in effects
    ) + "\n"  # fmt: skip


SECTIONS: dict[str, Callable[[Path], Numbers]] = {
    f.__name__: f
    for f in (support, contact, spinup, ice, slope, terrain, casters, slip, payload, motor,
              encoders, validity, native, stress)
}  # fmt: skip
TABLES: dict[str, Callable[[Any], str]] = {
    "support.candidates": _support_table,
    "contact.table": _contact_table,
    "native": _native_table,
    "stress.effects": _effects_table,
    "stress.breakdown_table": lambda text: text.rstrip("\n") + "\n",
}
"""Renderers of the generated tables, by the JSON entry they show."""

MARK = re.compile(r"<!--f:([\w.-]+)(?::([^>]*?))?-->(.*?)<!--/f-->", re.S)
TABLE = re.compile(r"<!--t:([\w.-]+)-->\n(.*?)<!--/t-->", re.S)


def lookup(figures: dict[str, Any], key: str) -> Any:
    """The entry ``section.name[.sub...]`` of the figures (list items by index)."""
    value: Any = figures
    for part in key.split("."):
        value = value[int(part)] if isinstance(value, list) else value[part]
    return value


def show(value: Any, spec: str | None) -> str:
    """``value`` as the page writes it: in the format ``spec``; a bool as yes/no."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if value is None:
        return "none"
    return format(value, spec or "")


def render(page: str, figures: dict[str, Any]) -> str:
    """``page`` with every mark and generated table filled from ``figures``."""
    page = MARK.sub(
        lambda m: (
            f"<!--f:{m[1]}{':' + m[2] if m[2] else ''}-->"
            f"{show(lookup(figures, m[1]), m[2])}<!--/f-->"
        ),
        page,
    )
    return TABLE.sub(lambda m: f"<!--t:{m[1]}-->\n{TABLES[m[1]](lookup(figures, m[1]))}<!--/t-->",
                     page)  # fmt: skip


def load_figures() -> dict[str, Any]:
    return json.loads(JSON.read_text("utf-8")) if JSON.exists() else {}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DOCS, help="where the PNGs go")
    parser.add_argument("--render", action="store_true", help="only rewrite the page")
    parser.add_argument("--check", action="store_true", help="exit 1 if the page is stale")
    parser.add_argument("names", nargs="*", help=f"some of {', '.join(SECTIONS)} (default: all)")
    args = parser.parse_args()
    unknown = set(args.names) - set(SECTIONS)
    if unknown:
        parser.error(f"unknown section(s) {sorted(unknown)}; expected some of {list(SECTIONS)}")
    figures = load_figures()
    pages = {path: path.read_text("utf-8") for path in PAGES}
    if args.check:
        stale = [p.name for p, text in pages.items() if render(text, figures) != text]
        if stale:
            print(f"{stale} differ from docs/physics_figures.json: run with --render")
        return int(bool(stale))
    if not args.render:
        for name in args.names or SECTIONS:
            figures[name] = SECTIONS[name](args.out)
            JSON.write_text(json.dumps(figures, indent=1) + "\n", "utf-8")
            print(f"measured {name}", flush=True)
    for path in PAGES:  # read again: the page may have been edited while the runs ran
        path.write_text(render(path.read_text("utf-8"), figures), "utf-8")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
