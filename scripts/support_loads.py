"""Does a wheel's load grow with the traction demand? Measure the candidate caster supports.

    python scripts/support_loads.py [--json FILE]     # the table of docs/physics.md#support

The paper's robot on a floor of friction ``mu`` (dt = 1 ms), each wheel driven by the
torque ``f mu N0 r`` (``N0`` its load at rest, so ``f`` is the traction demand in grips),
for the candidate supports (:data:`CANDIDATES`): the casters rigid on the chassis (two, the
model before the suspension, and one), and sprung (:mod:`wmr_mujoco.model.support`) with
springs of three stiffnesses. Measured, with the wheels' normal forces read from MuJoCo's
contact forces (``mj_contactForce``):

- **rest**: the wheel's load ``N0`` and the statics of the paper's robot (two drive wheels
  and one free front wheel) it should equal;
- **demand**: the wheel's load (mean over 0.3-0.6 s after the torque step) at 0.9, 1.2 and
  1.5 grips, the slip speed, how high the chassis is thrown, and the traction the wheels
  gave (the robot's mean acceleration over 0.1-0.6 s, times ``m / (2 mu N0)``: 1 is
  Coulomb's ``mu N0``);
- **breakaway**: the torque ramped from 0.8 to 1.6 grips over 2 s; the demand at which the
  wheel starts to slip (``|r omega - v| > 1 cm/s``) and its load just before (mean over the
  20 ms before), against what the chassis' balance explains (``support.transfer_bound``);
- **tipping** with the centre of mass on the axle (``d = 0``): a forward torque of 15 N m
  on each wheel for 0.5 s, the largest pitch of the chassis;
- **fidelity** (``--fidelity``): the largest Pc position error against ``physical_wheels``
  over the seven open-loop cases of ``scripts/model_fidelity.py``, relative to the
  distance travelled.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any
from unittest import mock

import mujoco
import numpy as np

from wmr_mujoco.analysis import fidelity as fidelity_mod
from wmr_mujoco.model import build_mjcf, build_model, caster_supports
from wmr_mujoco.model.ground import GRAVITY, Ground
from wmr_mujoco.model.support import SPRING_SAG, load_transfer, transfer_bound
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant import MujocoPlant

PAPER = RobotParams()
FRICTIONS = (0.3, 1.0)
DEMANDS = (0.9, 1.2, 1.5)
SLIP_ONSET = 0.01
"""Slip speed (m/s) from which a wheel counts as slipping."""


@dataclasses.dataclass(frozen=True)
class Candidate:
    """A support to measure: the builder's caster options."""

    suspension: str = "sprung"
    casters: int = 2
    spring_sag: float = SPRING_SAG
    caster: str = "ball"

    def model(self, params: RobotParams, mu: float) -> mujoco.MjModel:
        root = build_mjcf(
            params, ground=Ground(friction=mu), caster=self.caster,  # type: ignore[arg-type]
            suspension=self.suspension, casters=self.casters,  # type: ignore[arg-type]
            spring_sag=self.spring_sag,
        )  # fmt: skip
        return mujoco.MjModel.from_xml_string(root.to_xml_string(precision=17))


CANDIDATES = {
    "rigid, 2 casters": Candidate("rigid"),
    "rigid, 1 caster": Candidate("rigid", casters=1),
    "sprung, 0.5 cm sag": Candidate(spring_sag=0.005),
    "sprung, 2 cm sag": Candidate(),
    "sprung, 5 cm sag": Candidate(spring_sag=0.05),
    "sprung, 2 cm sag, swivel": Candidate(caster="swivel"),
}
CHOSEN = "sprung, 2 cm sag"


def wheel_load(plant: MujocoPlant, side: str = "right") -> float:
    """Normal force (N) on the ``side`` wheel now: the sum over its contacts."""
    m, d = plant.model, plant.data
    wheel = m.geom(f"wheel_{side}_collision").id
    f = np.zeros(6)
    total = 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        if wheel in (c.geom1, c.geom2):
            mujoco.mj_contactForce(m, d, i, f)
            total += float(f[0])
    return total


def _settled(model: mujoco.MjModel, params: RobotParams) -> MujocoPlant:
    plant = MujocoPlant(model, d=params.d)
    plant.reset()
    plant.step(300)
    return plant


def rest_load(cand: Candidate, mu: float = 1.0, params: RobotParams = PAPER) -> float:
    """The wheel's load (N) at rest, after 0.3 s."""
    return wheel_load(_settled(cand.model(params, mu), params))


@dataclasses.dataclass(frozen=True)
class Demand:
    """What a step of the wheel torques to ``factor`` grips did (module docstring)."""

    factor: float
    load: float
    slip: float
    jump_mm: float
    traction: float


def demand(cand: Candidate, mu: float, factor: float, params: RobotParams = PAPER) -> Demand:
    """Both wheels driven by ``factor mu N0 r`` for 0.6 s from rest."""
    model = cand.model(params, mu)
    plant = _settled(model, params)
    n0 = wheel_load(plant)
    plant.reset()
    plant.step(300)
    z0 = float(plant.data.qpos[2])
    plant.set_torques((factor * mu * n0 * params.r,) * 2)
    loads, slips, jump, u = [], [], 0.0, []
    for _ in range(600):
        plant.step()
        r = plant.read()
        loads.append(wheel_load(plant))
        slips.append(abs(r.slip_velocity_r))
        jump = max(jump, float(plant.data.qpos[2]) - z0)
        u.append(r.u)
    accel = (u[599] - u[99]) / 0.5
    return Demand(
        factor,
        float(np.mean(loads[300:])),
        float(np.mean(slips[300:])),
        1e3 * jump,
        accel * params.m / (2.0 * mu * n0),
    )


@dataclasses.dataclass(frozen=True)
class Breakaway:
    """Where a slowly rising wheel torque starts to slip (module docstring)."""

    rest_load: float
    below_load: float
    """Load (N) at 0.9 grips on the ramp."""
    factor: float
    """Demand (grips) at the onset of slip; inf: no slip up to the ramp's end."""
    load: float
    """Load (N) just before the onset (or at the ramp's end)."""
    bound: tuple[float, float]
    """The change of the load from 0.9 grips to the onset that the chassis' balance explains
    (N): ``(low, high)``, ``transfer_bound`` times the torque change."""
    predicted: float
    """The sprung support's own prediction of that change (N); nan for a rigid pair."""

    @property
    def change(self) -> float:
        """Load at the onset less the load at 0.9 grips (N)."""
        return self.load - self.below_load

    @property
    def within(self) -> bool:
        """Whether the wheel slipped, and its load changed within the bound (0.5 N slack)."""
        low, high = self.bound
        return math.isfinite(self.factor) and low - 0.5 <= self.change <= high + 0.5


def breakaway(
    cand: Candidate,
    mu: float,
    params: RobotParams = PAPER,
    *,
    ramp: tuple[float, float] = (0.8, 1.6),
) -> Breakaway:
    """Ramp both wheel torques from ``ramp[0]`` to ``ramp[1]`` grips over 2 s."""
    model = cand.model(params, mu)
    plant = _settled(model, params)
    n0 = wheel_load(plant)
    grip = mu * n0 * params.r
    plant.reset()
    plant.step(300)
    steps = 2000
    loads: list[float] = []
    below = math.nan
    onset, factor = steps, math.inf
    for k in range(steps):
        f = ramp[0] + (ramp[1] - ramp[0]) * k / steps
        plant.set_torques((f * grip,) * 2)
        plant.step()
        loads.append(wheel_load(plant))
        if math.isnan(below) and f >= 0.9:
            below = float(np.mean(loads[-20:]))
        if abs(plant.read().slip_velocity_r) > SLIP_ONSET:
            onset, factor = k, f
            break
    load = float(np.mean(loads[max(0, onset - 20) : onset]))
    supports = caster_supports(params, cand.caster, cand.casters, cand.suspension)  # type: ignore[arg-type]
    low, high = transfer_bound(supports)
    dtau = ((factor if math.isfinite(factor) else ramp[1]) - 0.9) * grip
    rigid_pair = cand.suspension == "rigid" and cand.casters == 2
    predicted = math.nan if rigid_pair else load_transfer(supports) * dtau
    return Breakaway(n0, below, factor, load, (low * dtau, high * dtau), predicted)


def tipping(cand: Candidate, torque: float = 15.0) -> float:
    """Largest pitch (deg) of the chassis with ``d = 0`` under ``torque`` (N m) per wheel."""
    params = PAPER.replace(d=0.0)
    plant = _settled(cand.model(params, 1.0), params)
    plant.set_torques((torque, torque))
    pitch = 0.0
    for _ in range(500):
        plant.step()
        pitch = max(pitch, abs(plant.read().pitch))
    return math.degrees(pitch)


def fidelity(cand: Candidate) -> float:
    """Largest relative Pc position error against ``physical_wheels`` (7 cases, 10 s)."""

    def build(*args: Any, **kwargs: Any) -> mujoco.MjModel:
        return build_model(*args, suspension=cand.suspension, casters=cand.casters, **kwargs)

    assert cand.spring_sag == SPRING_SAG and cand.caster == "ball"
    with mock.patch.object(fidelity_mod, "build_model", build):
        rows = fidelity_mod.fidelity(PAPER, models=("physical_wheels",))
    return max(r.relative_position_error for r in rows if np.isfinite(r.relative_position_error))


def measure(cand: Candidate, *, with_fidelity: bool = False) -> dict[str, Any]:
    """Every measurement of the module docstring for one candidate, as plain numbers."""
    supports = caster_supports(PAPER, cand.caster, cand.casters, cand.suspension)  # type: ignore[arg-type]
    statics = (PAPER.m * GRAVITY - sum(s.load for s in supports)) / 2.0
    out: dict[str, Any] = {"rest_load_N": rest_load(cand), "statics_N": statics}
    for mu in FRICTIONS:
        key = f"mu={mu:g}"
        out[key] = {
            "demand": [dataclasses.asdict(demand(cand, mu, f)) for f in DEMANDS],
            "breakaway": {**dataclasses.asdict(b := breakaway(cand, mu)), "within": b.within},
        }
    out["tipping_pitch_deg"] = tipping(cand)
    if with_fidelity and cand.caster == "ball" and cand.spring_sag == SPRING_SAG:
        out["fidelity"] = fidelity(cand)
    return out


def _print(name: str, m: dict[str, Any]) -> None:
    print(f"{name}: wheel at rest {m['rest_load_N']:.1f} N (statics {m['statics_N']:.1f} N), "
          f"pitch at d = 0 under 15 N m {m['tipping_pitch_deg']:.2f} deg"
          + (f", fidelity {m['fidelity']:.2e}" if "fidelity" in m else ""))  # fmt: skip
    for mu in FRICTIONS:
        cell = m[f"mu={mu:g}"]
        b = cell["breakaway"]
        dem = " | ".join(
            f"{d['factor']:g}: {d['load']:6.1f} N, slip {d['slip']:6.2f} m/s, "
            f"jump {d['jump_mm']:5.1f} mm, traction {d['traction']:4.2f}"
            for d in cell["demand"]
        )
        print(f"  mu = {mu:g}: {dem}")
        low, high = b["bound"]
        print(f"    breakaway at {b['factor']:.3f} grips, load {b['below_load']:.1f} -> "
              f"{b['load']:.1f} N (change {b['load'] - b['below_load']:+.1f} N; the balance "
              f"explains {low:+.1f} to {high:+.1f} N, the support predicts "
              f"{b['predicted']:+.1f} N): {'within' if b['within'] else 'OUTSIDE'}")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="also write the numbers to this JSON file")
    parser.add_argument("--fidelity", action="store_true", help="also the rolling fidelity")
    parser.add_argument("names", nargs="*", help=f"some of {list(CANDIDATES)} (default: all)")
    args = parser.parse_args(argv)
    results = {}
    for name in args.names or CANDIDATES:
        results[name] = measure(CANDIDATES[name], with_fidelity=args.fidelity)
        _print(name, results[name])
        sys.stdout.flush()
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
