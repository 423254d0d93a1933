"""MuJoCo's own DC motor against the hand-written one: the same commands, where they differ.

    python scripts/native_motor.py [--json FILE]      # the table of docs/mujoco.md

The paper's robot on a floor that grips (friction 5: up to 74 N m per wheel, so the motor
and not the contact limits), dt = control period = 1 ms, both wheels commanded the same
torque ``tau*`` from rest, driven two ways:

- **hand-written**: ideal torque actuators fed each period by
  :func:`wmr_mujoco.plant.motor.motor_step` (what the step loop does with ``motor.enabled``),
  the driver's back-EMF feedforward from the true wheel speed or from encoders;
- **native**: the builder's ``native_motor`` option
  (:func:`wmr_mujoco.model.actuators.with_native_motors`), ``ctrl = tau*``.

For each case (:data:`CASES`) the largest difference of the wheel torque (N m) and of the
motor current (A) over the run, and the final wheel speeds (rad/s). The native current is
MuJoCo's activation (with ``L > 0``) or ``actuator_force / K``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from wmr_mujoco.model import build_model
from wmr_mujoco.model.ground import Ground
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant import MujocoPlant
from wmr_mujoco.plant.motor import MotorParams, make_motor, motor_step, steady_torque
from wmr_mujoco.sim.sensor import NO_COUNTS, EncoderReading, encoders, make_sensor, sense

PAPER = RobotParams()
GRIP = Ground(friction=5.0)
DT = 1e-3


@dataclasses.dataclass(frozen=True)
class Case:
    """A command and a motor: ``torque`` (N m per wheel) held for ``seconds``."""

    what: str
    motor: MotorParams
    torque: float
    seconds: float
    encoder_cpr: int = 0


DC = MotorParams(inductance=1e-3, voltage_limit=12.0, current_limit=7.0)  # bundled dc-motor
CASES = {
    "below the limits": Case("5 N m, default motor (L = 0)", MotorParams(), 5.0, 1.0),
    "inductance": Case("5 N m, the dc-motor scenario's motor (L = 1 mH)", DC, 5.0, 0.05),
    "current limit": Case("100 N m, default motor: 30 A, 45 N m", MotorParams(), 100.0, 0.5),
    "speed-torque line": Case(
        "100 N m on a 6 V supply: back-EMF", MotorParams(voltage_limit=6.0), 100.0, 3.0
    ),
    "encoder feedforward": Case(
        "5 N m, the driver's back-EMF from 256-count encoders", MotorParams(), 5.0, 1.0, 256
    ),
    "k_t != k_e": Case(
        "100 N m on 6 V, k_t = 0.05, k_e = 0.06",
        MotorParams(voltage_limit=6.0, back_emf_constant=0.06),
        100.0,
        3.0,
    ),
}


@dataclasses.dataclass(frozen=True)
class Trace:
    t: np.ndarray
    torque: np.ndarray
    current: np.ndarray
    speed: np.ndarray


def hand_written(case: Case) -> Trace:
    """The step loop's way: motor_step each period, its torque into an ideal actuator."""
    plant = MujocoPlant(build_model(PAPER, ground=GRIP), d=PAPER.d)
    plant.reset()
    m = make_motor(case.motor)
    currents = (0.0, 0.0)
    n = round(case.seconds / DT)
    out = np.zeros((n, 3))
    sensor = make_sensor(0, False, cpr=case.encoder_cpr)  # the sensor model's encoders
    memory = NO_COUNTS
    for k in range(n):
        r = plant.read()
        omega = (r.wheel_speed_r, r.wheel_speed_l)
        angle = (r.wheel_angle_r, r.wheel_angle_l)
        enc, memory = encoders(sensor.encoders, memory, angle, omega, DT)
        command = (case.torque, case.torque)
        a, currents = motor_step(m, currents, command, (enc.omega_r, enc.omega_l), omega, DT)
        plant.set_torques((a.tau_r, a.tau_l))
        plant.step()
        out[k] = (a.tau_r, a.amp_r, plant.read().wheel_speed_r)
    return Trace(np.arange(1, n + 1) * DT, out[:, 0], out[:, 1], out[:, 2])


def native(case: Case) -> Trace:
    """MuJoCo's dcmotor: ``ctrl = tau*``; torque from actuator_force, current from act."""
    model = build_model(PAPER, ground=GRIP, native_motor=case.motor)
    plant = MujocoPlant(model, d=PAPER.d)
    plant.reset()
    act = model.actuator("motor_right")
    k_const = case.motor.gear_ratio * math.sqrt(
        case.motor.torque_constant * case.motor.back_emf_constant
    )
    n = round(case.seconds / DT)
    out = np.zeros((n, 3))
    for k in range(n):
        plant.set_torques((case.torque, case.torque))
        plant.step()
        d = plant.data
        force = float(d.actuator_force[act.id])
        current = float(d.act[model.actuator_actadr[act.id]]) if model.na else force / k_const
        out[k] = (force, current, plant.read().wheel_speed_r)
    return Trace(np.arange(1, n + 1) * DT, out[:, 0], out[:, 1], out[:, 2])


def compare(case: Case) -> dict[str, Any]:
    """The two traces of one case: their largest differences and their ends."""
    a, b = hand_written(case), native(case)
    p = case.motor
    return {
        "what": case.what,
        "torque_diff_Nm": float(np.abs(a.torque - b.torque).max()),
        "torque_peak_Nm": float(max(np.abs(a.torque).max(), np.abs(b.torque).max())),
        "current_diff_A": float(np.abs(a.current - b.current).max()),
        "speed_end_rad_s": [float(a.speed[-1]), float(b.speed[-1])],
        "torque_end_Nm": [float(a.torque[-1]), float(b.torque[-1])],
        "line_end_Nm": [
            steady_torque(p, p.voltage_limit, float(a.speed[-1])),
            float(b.torque[-1]),
        ],
        "first_ms_torque_Nm": [a.torque[:5].tolist(), b.torque[:5].tolist()],
    }


def delay(seconds: float = 0.005, duration: float = 1.0) -> dict[str, Any]:
    """The measured pose of Pc with a sensor delay: the sensor model's (sim/sensor.py)
    against MuJoCo's delayed sensors (``sensor_delay``), both at every step under 1 N m
    and 0.5 N m. Largest difference of x, y (m) after the first ``seconds`` and before."""
    model = build_model(PAPER, sensor_delay=seconds)
    plant = MujocoPlant(model, d=PAPER.d)
    plant.reset((1.0, 0.5, 0.2))  # off the origin: MuJoCo's empty history reads zeros
    sensor = make_sensor(round(seconds / DT), noisy=False)
    pos = model.sensor("Pc_pos").adr[0]
    late, early = 0.0, 0.0
    plant.set_torques((1.0, 0.5))
    for k in range(round(duration / DT)):
        r = plant.read()
        (x, y, _), _ = sense(
            sensor, k, r.x, r.y, r.phi, r.u, r.w, EncoderReading(0, 0, 0, 0), np.zeros(5)
        )
        mujoco.mj_forward(model, plant.data)  # the sensors of this state
        nx, ny = plant.data.sensordata[pos : pos + 2]
        diff = max(abs(nx - x), abs(ny - y))
        if k * DT >= seconds:
            late = max(late, diff)
        else:
            early = max(early, diff)
        plant.step()
    return {"delay_s": seconds, "after_m": late, "before_m": early}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="also write the numbers to this JSON file")
    args = parser.parse_args(argv)
    print(f"mujoco {mujoco.__version__}; dt = control period = {DT * 1e3:g} ms")
    results = {}
    for name, case in CASES.items():
        r = results[name] = compare(case)
        print(
            f"{name:<20} {r['what']}: max |d tau| {r['torque_diff_Nm']:.3g} N m "
            f"(peak {r['torque_peak_Nm']:.3g}), max |d i| {r['current_diff_A']:.3g} A, "
            f"final speed {r['speed_end_rad_s'][0]:.4g} / {r['speed_end_rad_s'][1]:.4g} rad/s, "
            f"final torque {r['torque_end_Nm'][0]:.4g} / {r['torque_end_Nm'][1]:.4g} N m"
        )
        print(f"{'':<20} first 5 ms of torque: hand {np.round(r['first_ms_torque_Nm'][0], 3)}"
              f", native {np.round(r['first_ms_torque_Nm'][1], 3)}")  # fmt: skip
        sys.stdout.flush()
    d = results["sensor delay"] = delay()
    print(f"sensor delay {d['delay_s'] * 1e3:g} ms: measured Pc differs by "
          f"{d['after_m']:.3g} m after it, {d['before_m']:.3g} m before (MuJoCo's history "
          "starts at zero, the sensor model repeats the first measurement)")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
