"""Physics beyond the paper: support, ground, slip, payload, motors, encoders, new keys.

Each test has a known truth and a stated tolerance: a wheel's grip from the statics of its
load, Coulomb friction against the floor's grip, statics on a slope, the mass a released
payload takes with it, a DC motor's speed-torque line (hand-written and MuJoCo's own), the
quantization bound of an encoder, a one-line refusal for every new key out of its range,
and the figures of docs/physics.md against a fresh computation.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from foxglove.messages import FrameTransforms, SceneUpdate

from wmr_mujoco import config, runner
from wmr_mujoco.analysis.compare import VALIDITY_THRESHOLD_M, compare_log
from wmr_mujoco.config.schema import flat_keys
from wmr_mujoco.control import ControlOutput
from wmr_mujoco.model import build_model
from wmr_mujoco.model.ground import (
    GRAVITY,
    OUTER,
    FrictionRegion,
    Ground,
    Ramp,
    Terrain,
    floor_tiles,
    terrain_heights,
)
from wmr_mujoco.model.mjcf import CASTER_PRIORITY
from wmr_mujoco.model.payload import Payload, combined
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant import MujocoPlant
from wmr_mujoco.plant.motor import MotorParams, make_motor, motor_current, motor_step, steady_torque
from wmr_mujoco.recording.ground import MAX_TERRAIN_GRID, world_shapes
from wmr_mujoco.recording.scene import RobotGeometry, Scene, _message_class
from wmr_mujoco.signals import COLUMNS, WIDTH
from wmr_mujoco.sim import kernel, simulate
from wmr_mujoco.sim.metrics import SLIP_RATIO_THRESHOLD

PAPER = RobotParams()
ICE = Ground(regions=(FrictionRegion((-OUTER, OUTER), (-OUTER, OUTER), 0.05),))


# --------------------------------------------------------------------------- ground model
def test_friction_tiles_cover_the_floor_once_with_the_regions_friction() -> None:
    ground = Ground(
        regions=(
            FrictionRegion((4.0, 6.0), friction=0.05),
            FrictionRegion((5.0, 8.0), (-1.0, 1.0), 0.3),
        )
    )
    tiles = floor_tiles(ground)
    area = sum((b - a) * (d - c) for a, b, c, d, _ in tiles)
    assert area == pytest.approx((2 * OUTER) ** 2, rel=1e-12)  # no gap, no overlap

    def mu_at(x: float, y: float) -> float:
        (hit,) = [m for a, b, c, d, m in tiles if a < x < b and c < y < d]
        return hit

    assert mu_at(0.0, 0.0) == 1.0
    assert mu_at(4.5, 0.0) == 0.05
    assert mu_at(5.5, 0.0) == 0.3  # the later region wins where they overlap
    assert mu_at(5.5, 5.0) == 0.05
    assert mu_at(7.0, 5.0) == 1.0


def test_every_ground_geom_outranks_the_wheels_and_the_casters_outrank_the_ground() -> None:
    ground = Ground(
        regions=(FrictionRegion((4.0, 6.0)),),
        ramps=(Ramp((8, 10), 0.1, 0.5),),
        terrain=Terrain(0.02, 0.5),
    )
    m = build_model(ground=ground)
    world = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]
    assert len(world) >= 6
    for g in world:
        assert m.geom_priority[g] == 1
    for name in ("caster_front", "caster_rear"):
        assert m.geom(name).priority[0] == CASTER_PRIORITY > 1
    assert m.geom("wheel_left_collision").priority[0] == 0


def test_ramp_and_terrain_heights_are_what_mujoco_sees() -> None:
    """Ray casts down onto the compiled model meet the ramp's profile and the terrain's
    grid heights (the height field's row order, scale and placement)."""
    t = Terrain(0.05, 0.5)
    ground = Ground(ramps=(Ramp((20.0, 24.0), 0.1, 1.0),), terrain=t)
    m = build_model(ground=ground)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    heights = terrain_heights(t)

    def ray(x: float, y: float) -> float:
        gid = np.zeros(1, np.int32)
        return 1.0 - mujoco.mj_ray(
            m, d, np.array([x, y, 1.0]), np.array([0, 0, -1.0]), None, 1, -1, gid
        )

    # MuJoCo stores mesh vertices in single precision.
    assert ray(20.5, 0.0) == pytest.approx(0.05, abs=1e-6)
    assert ray(22.0, 3.0) == pytest.approx(0.1, abs=1e-6)
    assert ray(23.75, -2.0) == pytest.approx(0.025, abs=1e-6)
    for i, j in [(10, 20), (40, 7), (55, 100)]:
        x, y = t.area[0] + j * t.spacing, t.area[2] + i * t.spacing
        assert ray(x, y) == pytest.approx(heights[i, j], abs=1e-9)


def test_terrain_is_seeded_bounded_and_has_its_wavelength() -> None:
    t = Terrain(0.03, 0.5, (0.0, 20.0, 0.0, 20.0), seed=3)
    h = terrain_heights(t)
    assert np.array_equal(h, terrain_heights(t))
    assert not np.array_equal(h, terrain_heights(Terrain(0.03, 0.5, t.area, seed=4)))
    assert h.min() == 0.0 and h.max() <= 0.03 + 1e-15 and h.max() > 0.025
    # The power spectrum peaks within the stated band of the wavelength.
    inner = h[20:-20, 20:-20] - h[20:-20, 20:-20].mean()
    power = np.abs(np.fft.fft2(inner)) ** 2
    ky = 2 * np.pi * np.fft.fftfreq(inner.shape[0], t.spacing)
    kx = 2 * np.pi * np.fft.fftfreq(inner.shape[1], t.spacing)
    k = np.hypot(*np.meshgrid(ky, kx, indexing="ij"))
    k0 = 2 * np.pi / t.wavelength
    in_band = (k > 0.7 * k0) & (k < 1.3 * k0)
    assert power[in_band].sum() > 0.8 * power.sum()


def test_a_robot_is_not_placed_on_relief_or_inside_an_obstacle() -> None:
    with pytest.raises(config.ScenarioError, match=r"^ground: the robot's left wheel would start"):
        config.load(
            "paper-nominal",
            ["ground.terrain.area=[-2.0, 10.0, -3.0, 3.0]", "ground.terrain.amplitude=0.02"],
        )
    block = 'ground.obstacles=[{shape="box", pos=[0.5, 0.5], size=[0.2, 0.2, 0.2]}]'
    with pytest.raises(config.ScenarioError, match=r"^ground.obstacles.0: within"):
        config.load("paper-nominal", [block])


# --------------------------------------------------------------------------- slip
def _open_loop_slip(ground: Ground, tau: float, seconds: float = 1.0) -> tuple[float, float]:
    """Max |slip ratio| of the wheels and max |lateral slip| after 0.2 s of constant, equal
    wheel torques ``tau`` (N m) from rest."""
    plant = MujocoPlant(build_model(ground=ground), d=PAPER.d)
    plant.reset((0.0, 0.0, 0.0), (0.0, 0.0))
    plant.set_torques((tau, tau))
    ratio, lateral = 0.0, 0.0
    for k in range(round(seconds / plant.timestep)):
        plant.step()
        r = plant.read()
        if k * plant.timestep > 0.2:
            ratio = max(ratio, abs(r.slip_ratio_r), abs(r.slip_ratio_l))
            lateral = max(lateral, abs(r.slip_lateral))
    return ratio, lateral


def test_slip_is_near_zero_on_the_floor_and_large_on_ice_under_the_same_torques() -> None:
    """2 N m per wheel asks 13 N of traction of each: the floor's grip (friction 1, 98 N of
    load per wheel at rest, support.static_loads) gives it, ice (0.05, 4.9 N) does not."""
    floor, floor_lateral = _open_loop_slip(Ground(), 2.0)
    ice, ice_lateral = _open_loop_slip(ICE, 2.0)
    assert floor < 1e-3
    assert floor_lateral < 1e-3
    assert ice > 0.5 > SLIP_RATIO_THRESHOLD
    # Straight-line driving: no sideways slip even on ice.
    assert ice_lateral < 1e-3


def test_the_analytic_plant_never_slips_and_mujoco_slips_on_the_ice_patch() -> None:
    scn = config.load("ice-patch", ["sim.duration=25"])
    mj = runner.run(scn, plant="mujoco").summary
    an = runner.run(scn, plant="analytic").summary
    assert an["slip_ratio_peak"] == [0.0, 0.0] and an["lateral_slip_peak_m_s"] == 0.0
    assert an["constraint_residual_peak_m_s"] == 0.0
    assert max(mj["slip_ratio_time_above_s"]) > 0.1
    plain = runner.run(scn.with_overrides({"ground.regions": []}), plant="mujoco").summary
    assert max(mj["slip_ratio_time_above_s"]) > 3 * max(plain["slip_ratio_time_above_s"])


# --------------------------------------------------------------------------- support
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
import support_loads  # noqa: E402  (scripts/support_loads.py: the measurement of docs/physics.md)


@pytest.mark.parametrize("mu", [0.3, 1.0])
@pytest.mark.parametrize("caster", ["ball", "swivel"])
def test_a_wheel_slips_at_the_grip_of_its_load_which_the_demand_does_not_raise(
    caster: str, mu: float
) -> None:
    """Both wheel torques ramped from 0.8 to 1.6 grips (``mu N0 r``, ``N0`` the wheel's
    load at rest, read from mj_contactForce): the wheel starts to slip within 1 to 1.06
    grips (1.4 % of the torque spins the wheel up with the robot), and its load from 0.9
    grips to the slip changes by no more than the chassis' balance explains
    (``support.transfer_bound``: the casters' moment changes by twice the torque change;
    Pc at the axle's height adds no inertial moment), with 0.5 N of slack."""
    b = support_loads.breakaway(support_loads.Candidate(caster=caster), mu)
    assert 1.0 <= b.factor <= 1.06
    assert b.within, (b.change, b.bound)


@pytest.mark.parametrize("mu", [0.3, 1.0])
def test_with_the_casters_rigid_the_demand_raised_the_grip(mu: float) -> None:
    """The same ramp on the previous model (the casters fixed to the chassis, statically
    indeterminate): MuJoCo moves load from the casters onto the wheels as the torque rises,
    and the wheel does not slip up to 1.6 grips (what the test above fails on)."""
    b = support_loads.breakaway(support_loads.Candidate("rigid"), mu)
    assert b.factor == math.inf
    assert b.change > 25.0 and not b.within


def test_one_rigid_caster_shows_the_load_transfer_the_balance_predicts() -> None:
    """The determinate tripod (the wheels and one rigid front caster) takes the whole moment
    change on its front caster: the wheel's load rises by dtau / x_front, within 0.5 N."""
    b = support_loads.breakaway(support_loads.Candidate("rigid", casters=1), 1.0)
    assert b.change == pytest.approx(b.predicted, abs=0.5)
    assert b.predicted == pytest.approx(b.bound[1], rel=1e-12)
    assert b.predicted > 5.0


# --------------------------------------------------------------------------- native motor
import native_motor  # noqa: E402  (scripts/native_motor.py: MuJoCo's dcmotor against motor_step)


def test_mujoco_s_dcmotor_delivers_the_hand_written_motor_s_torque_below_its_limits() -> None:
    """The same 5 N m command for 1 s through motor_step and through the native dcmotor
    (L = 0, the driver's back-EMF from the true speed): the same wheel torque and current,
    to 1e-9."""
    r = native_motor.compare(native_motor.CASES["below the limits"])
    assert r["torque_diff_Nm"] < 1e-9 and r["current_diff_A"] < 1e-9


def test_both_dc_motors_end_on_their_speed_torque_line() -> None:
    """At full voltage (6 V) both motors drive the wheels to the no-load speed V / K: with
    k_t = k_e both to V / (k_e N); with k_t != k_e MuJoCo's K is the geometric mean
    N sqrt(k_t k_e) for torque and back-EMF alike, the hand-written motor's back-EMF k_e N
    (the difference docs/mujoco.md states), within 0.2 %."""
    same = native_motor.compare(native_motor.CASES["speed-torque line"])
    p = native_motor.CASES["speed-torque line"].motor
    no_load = p.voltage_limit / (p.back_emf_constant * p.gear_ratio)
    assert same["speed_end_rad_s"] == pytest.approx([no_load, no_load], rel=2e-3)
    diff = native_motor.compare(native_motor.CASES["k_t != k_e"])
    q = native_motor.CASES["k_t != k_e"].motor
    k_native = q.gear_ratio * math.sqrt(q.torque_constant * q.back_emf_constant)
    assert diff["speed_end_rad_s"] == pytest.approx(
        [q.voltage_limit / (q.back_emf_constant * q.gear_ratio), q.voltage_limit / k_native],
        rel=2e-3,
    )


def test_mujoco_s_sensor_delay_is_the_sensor_model_s_after_the_delay() -> None:
    """Pc measured 5 ms late by MuJoCo's delayed sensors and by the sensor model: equal to
    1e-12 m once the delay has passed; before it MuJoCo's history reads zeros."""
    d = native_motor.delay()
    assert d["after_m"] < 1e-12
    assert d["before_m"] > 0.5


# --------------------------------------------------------------------------- the page's figures
import physics_figures  # noqa: E402  (scripts/physics_figures.py: every figure of docs/physics.md)


def test_the_physics_page_shows_the_figures_of_its_json() -> None:
    """Every marked number and generated table of docs/physics.md is the one
    docs/physics_figures.json holds (``python scripts/physics_figures.py --render``)."""
    page = physics_figures.PAGE.read_text("utf-8")
    figures = physics_figures.load_figures()
    assert physics_figures.render(page, figures) == page
    assert len(physics_figures.MARK.findall(page)) >= 60
    tables = {
        m[0]
        for p in physics_figures.PAGES
        for m in physics_figures.TABLE.findall(p.read_text("utf-8"))
    }
    assert tables == set(physics_figures.TABLES)


def test_a_sample_of_the_physics_figures_matches_a_fresh_computation(tmp_path: Path) -> None:
    """A sample of docs/physics_figures.json computed again: the support's rest load and
    breakaway, the default contact setting at friction 0.3, the slip under 2 N m, the
    encoders' resolution. The computations are deterministic: rel 1e-6 leaves room only for
    the last bits of another platform's MuJoCo."""
    f = physics_figures.load_figures()
    chosen = f["support"]["candidates"][support_loads.CHOSEN]
    cand = support_loads.CANDIDATES[support_loads.CHOSEN]
    assert support_loads.rest_load(cand) == pytest.approx(chosen["rest_load_N"], rel=1e-6)
    b = support_loads.breakaway(cand, 1.0)
    assert b.factor == pytest.approx(chosen["mu=1"]["breakaway"]["factor"], rel=1e-9)
    assert b.load == pytest.approx(chosen["mu=1"]["breakaway"]["load"], rel=1e-6)
    m = physics_figures.contact_settings.measure(physics_figures.CONTACT, 0.3)
    default = f["contact"]["table"]["default"]
    assert m.slip_ratio == pytest.approx(default["slip"][1], rel=1e-6)
    assert m.creep_mm_s == pytest.approx(default["creep_mm_s"][1], rel=1e-6)
    assert physics_figures.slip(tmp_path) == pytest.approx(f["slip"], rel=1e-6)
    enc = f["encoders"]
    assert 2 * math.pi / (4096 * 1e-3) == pytest.approx(enc["resolution_rad_s"], rel=1e-12)


# --------------------------------------------------------------------------- slope
def test_on_a_slope_the_steady_torque_is_m_g_sin_slope_r_over_2_per_wheel() -> None:
    """Climbing a 0.1 rad slope at a constant 0.2 m/s, each wheel holds half the weight's
    component down the slope: ``m g sin(slope) r / 2`` (2.35 N m), within 1 %."""
    slope = 0.1
    scn = config.load(
        "paper-nominal",
        [
            f"ground.slope={slope}",
            "reference.kind=line",
            "reference.start=[0.3, 0.0]",
            "reference.speed=0.2",
            "sim.pose0=[0.3, 0.0, 0.0]",
            "sim.v0=[0.2, 0.0]",
            "sim.duration=15",
        ],
    )
    res = runner.run(scn).result
    assert res.signals is not None and not res.diverged
    steady = res.signals.t > 5.0
    want = PAPER.m * GRAVITY * math.sin(slope) * PAPER.r / 2
    tau = res.signals.tau[steady].mean(axis=0)
    np.testing.assert_allclose(tau, [want, want], rtol=0.01)
    assert np.abs(res.signals.v[steady, 0] - 0.2).max() < 1e-3  # it was steady


# --------------------------------------------------------------------------- payload
@pytest.mark.parametrize("plant", ["mujoco", "analytic"])
def test_a_released_payload_changes_the_logged_mass_by_exactly_its_mass(plant: str) -> None:
    scn = config.load("payload-drop", ["sim.duration=31", "payload.release=30"])
    res = runner.run(scn, plant=plant).result
    assert res.signals is not None and not res.diverged
    m, t = res.signals["truth"][:, 0], res.signals.t
    before, after = m[t < 30.0 - 1e-9], m[t >= 30.0 - 1e-9]
    assert np.all(before == before[0]) and np.all(after == after[0])
    assert before[0] - after[0] == 20.0  # exactly: the payload's mass
    assert after[0] == pytest.approx(PAPER.m, rel=1e-12)
    mp = combined(PAPER, Payload(20.0, (-0.3, 0.0)))
    d = res.signals["truth"][:, 2]
    assert d[0] == pytest.approx(mp.d, abs=1e-6) and d[-1] == pytest.approx(PAPER.d, abs=1e-9)
    if plant == "mujoco":  # it fell off: it ends on the floor, left behind
        pose = res.signals["payload_pose"]
        assert pose[-1, 2] == pytest.approx(0.1, abs=2e-3)  # its half height
        assert res.signals.pose[-1, 0] - pose[-1, 0] > 0.1


def test_a_sliding_payload_moves_on_the_deck_and_a_welded_one_does_not() -> None:
    slide = runner.run(config.load("payload-slide", ["sim.duration=10"])).result
    weld = runner.run(config.load("payload-drop", ["sim.duration=10"])).result
    assert slide.signals is not None and weld.signals is not None
    d_slide, d_weld = slide.signals["truth"][:, 2], weld.signals["truth"][:, 2]
    assert np.ptp(d_weld) < 1e-4  # the weld holds it (to its compliance)
    assert np.ptp(d_slide) > 0.005  # it slid: the centre of mass moved by millimetres
    assert np.all(slide.signals["truth"][:, 0] == PAPER.m + 15.0)  # still on board


# --------------------------------------------------------------------------- motors
def test_the_motor_current_settles_on_its_speed_torque_line() -> None:
    p = MotorParams(inductance=2e-3)
    m = make_motor(p)
    for volt, omega in [(12.0, 3.0), (-6.0, 1.0), (24.0, 10.0)]:
        i = 0.0
        for _ in range(200):  # 200 ms: 50 time constants L/R
            i, mean = motor_current(m, i, volt, omega, 1e-3)
        want = steady_torque(p, volt, omega)
        assert p.gear_ratio * p.torque_constant * mean == pytest.approx(want, rel=1e-9)
        # The line: (N k_t / R) (V - k_e N omega).
        line = (
            p.gear_ratio
            * p.torque_constant
            / p.resistance
            * (volt - p.back_emf_constant * p.gear_ratio * omega)
        )
        assert want == pytest.approx(np.clip(line, -p.torque_limit, p.torque_limit))


def test_without_motors_the_command_passes_unchanged() -> None:
    out, currents = motor_step(make_motor(None), (0.0, 0.0), (1.25, -3.5), (9.0, 9.0), (1.0, 1.0),
                               1e-3)  # fmt: skip
    assert (out.tau_r, out.tau_l) == (1.25, -3.5) and currents == (0.0, 0.0)


class FullVoltage:
    """A controller that always asks for far more torque than the motors give: the driver
    then applies its full supply voltage to both motors."""

    name = "full-voltage"

    def reset(self, dt: float) -> None:
        pass

    def compute(self, t: float, pose: Any, v: Any, ref: Any) -> ControlOutput:
        z = (0.0, 0.0)
        return ControlOutput((500.0, 500.0), z, z, z, (0.0, 0.0, 0.0), z, z, z, 0.0, z)

    def adaptive_state(self) -> dict[str, Any]:
        return {}


@pytest.mark.parametrize("slope", [0.0, 0.08])
def test_the_motor_model_reproduces_its_speed_torque_line_in_mujoco(slope: float) -> None:
    """At full voltage the robot accelerates until the motors' torque equals the load:
    the steady wheel speed and torque lie on ``tau = (N k_t / R)(V - k_e N omega)``, and
    the torque is the slope's ``m g sin(slope) r / 2``."""
    volts = 6.0
    scn = config.load(
        "paper-nominal",
        [
            "motor.enabled=true",
            f"motor.voltage_limit={volts}",
            f"ground.slope={slope}",
            "sim.duration=3",
            "sim.max_position_error=1000",
        ],
    )
    parts = runner.build(scn)
    res = simulate(parts.plant, FullVoltage(), parts.reference, parts.disturbance, scn.sim)
    assert res.signals is not None and not res.diverged
    late = res.signals.t > 2.0
    assert np.all(res.signals["motor_voltage"][late] == volts)
    omega = res.signals["wheel_speed"][late].mean(axis=0)
    tau = res.signals["tau_motor"][late].mean(axis=0)
    p = scn.sim.motor
    assert p is not None
    for w, t in zip(omega, tau, strict=True):
        assert t == pytest.approx(steady_torque(p, volts, w), abs=2e-3)
        assert t == pytest.approx(PAPER.m * GRAVITY * math.sin(slope) * PAPER.r / 2, abs=0.02)
    assert omega[0] == pytest.approx(omega[1], rel=1e-3)
    assert 0.5 * volts / (p.back_emf_constant * p.gear_ratio) < omega[0]


# --------------------------------------------------------------------------- encoders
@pytest.mark.parametrize("cpr", [256, 4096])
def test_encoder_velocity_error_is_bounded_by_one_count_per_sample(cpr: int) -> None:
    """The speed estimate differs from the true mean speed over the control period,
    ``(theta_k - theta_(k-1)) / T``, by less than ``2 pi / (cpr T)`` (one count)."""
    scn = config.load("paper-disturbance", ["sim.duration=4", f"sim.sensor.encoder_cpr={cpr}"])
    res = runner.run(scn).result
    assert res.signals is not None
    T = scn.sim.control_dt
    true_mean = np.diff(res.signals["wheel_angle"], axis=0) / T
    err = res.signals["wheel_speed_est"][1:] - true_mean
    bound = 2 * np.pi / (cpr * T)
    assert np.abs(err).max() < bound
    assert np.abs(err).max() > 0.5 * bound  # the bound is the quantization, not slack
    counts = res.signals["encoder_counts"]
    np.testing.assert_array_equal(counts, np.floor(res.signals["wheel_angle"] * cpr / (2 * np.pi)))


def test_encoder_odometry_uses_the_nominal_radius_and_axle() -> None:
    """With the plant's r, b off the nominal ones, the measured velocity is the nominal
    odometry of the encoders' speeds, not the true velocity."""
    scn = config.load("kinematic-mismatch", ["sim.duration=3"])
    sig = runner.run(scn).result.signals
    assert sig is not None
    om = sig["wheel_speed_est"][1:]
    r, b = scn.controller.nominal.r, scn.controller.nominal.b
    np.testing.assert_allclose(sig["v_meas"][1:, 0], r * om.mean(axis=1), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(
        sig["v_meas"][1:, 1], r * (om[:, 0] - om[:, 1]) / (2 * b), rtol=1e-12, atol=1e-12
    )
    late = sig.t > 1.0  # the wheels are 3 % larger than odometry thinks: u reads low
    ratio = np.mean(sig["v_meas"][late, 0]) / np.mean(sig.v[late, 0])
    assert ratio == pytest.approx(0.15 / 0.155, rel=0.01)


# --------------------------------------------------------------------------- one loop
EFFECTS = {
    "ice": ("ice-patch", []),
    "slope": ("slope", []),
    "terrain": ("rough-terrain", []),
    "bumps": ("bumps", []),
    "payload": ("payload-drop", ["payload.release=0.5"]),
    "slide": ("payload-slide", []),
    "motor": ("dc-motor", []),
    "encoders": ("kinematic-mismatch", []),
}


@pytest.mark.skipif(kernel.available() is not None, reason=str(kernel.available()))
@pytest.mark.parametrize("plant", ["mujoco", "analytic"])
@pytest.mark.parametrize("effect", list(EFFECTS))
def test_every_effect_runs_the_same_compiled_and_interpreted(effect: str, plant: str) -> None:
    name, sets = EFFECTS[effect]
    scn = config.load(name, ["sim.duration=1", *sets])
    fast = runner.run(scn, plant=plant, compiled=True).result
    slow = runner.run(scn, plant=plant, compiled=False).result
    assert fast.signals is not None and slow.signals is not None
    np.testing.assert_array_equal(fast.signals.rows, slow.signals.rows)


# --------------------------------------------------------------------------- the new keys
NEW_SECTIONS = ("ground.", "contact.", "payload.", "motor.")
NEW_KEYS = ("robot.casters", "sim.sensor.encoder_cpr")
BAD: dict[str, Any] = {
    "ground.friction": 0.0,
    "ground.slope": 0.7,
    "ground.slope_heading": math.inf,
    "ground.regions": [{"x": [1.0, 2.0], "friction": -0.1}],
    "ground.steps": [{"x": [1.0, 2.0], "height": 2.0}],
    "ground.bumps": [{"x": 500.0, "height": 0.01}],
    "ground.ramps": [{"x": [1.0, 2.0], "height": 0.1, "length": 0.0}],
    "ground.obstacles": [{"shape": "cone", "pos": [1.0, 2.0], "size": [1.0, 1.0]}],
    "ground.terrain.amplitude": 0.6,
    "ground.terrain.wavelength": 0.01,
    "ground.terrain.area": [0.0, 1.0, 0.0, 500.0],
    "ground.terrain.seed": -1,
    "contact.condim": 2,
    "contact.solref": [0.0005, 1.0],
    "contact.solimp": [0.9, 1.0, 0.001],
    "contact.impratio": 0.0,
    "contact.noslip_iterations": 1001,
    "contact.torsional_friction": -0.01,
    "contact.rolling_friction": 2.0,
    "payload.mass": -1.0,
    "payload.position": [5.0, 0.0],
    "payload.size": [0.0, 0.1, 0.1],
    "payload.mode": "float",
    "payload.release": -1.0,
    "payload.friction": 0.0,
    "motor.enabled": 1,
    "motor.resistance": 0.0,
    "motor.inductance": 2.0,
    "motor.torque_constant": -0.05,
    "motor.back_emf_constant": 0.0,
    "motor.gear_ratio": 0.5,
    "motor.voltage_limit": 0.0,
    "motor.current_limit": 1e4,
    "robot.casters": 3,
    "sim.sensor.encoder_cpr": 2**25,
}
# Keys whose refusal needs another key set (the payload's position needs a payload).
CONTEXT = {"payload.position": ["payload.mass=10"], "payload.size": ["payload.mass=10"]}


def test_every_new_key_has_an_out_of_range_case() -> None:
    keys = {k for k in flat_keys(config.SCHEMA) if k.startswith(NEW_SECTIONS) or k in NEW_KEYS}
    assert keys == set(BAD)


@pytest.mark.parametrize("key", sorted(BAD))
def test_each_new_key_out_of_range_is_refused_with_one_line_naming_it(key: str) -> None:
    value = BAD[key]
    table, _, _ = config.read_table("paper-nominal")
    for item in CONTEXT.get(key, []):
        config.set_dotted(table, *config.parse_set(item))
    config.set_dotted(table, key, value)
    with pytest.raises(config.ScenarioError) as info:
        config.from_table(table, name="bad")
    text = str(info.value)
    assert "\n" not in text and text.startswith(key), text


def test_cross_key_refusals_name_their_keys() -> None:
    cases = {
        "ground.ramps.0": ["ground.ramps=[{x=[4.0, 5.0], height=0.1, length=1.0}]"],
        "ground.bumps.0.radius": ["ground.bumps=[{x=4.0, height=0.1, radius=0.05}]"],
        "ground.obstacles.0.size": [
            'ground.obstacles=[{shape="box", pos=[9.0, 0.0], size=[1.0, 1.0]}]'
        ],
        "ground.terrain": [
            "ground.terrain.amplitude=0.01",
            "ground.terrain.wavelength=0.05",
            "ground.terrain.area=[1.0, 100.0, -50.0, 50.0]",
        ],
        "payload.release": ["payload.mass=10", 'payload.mode="slide"', "payload.release=5"],
        "payload:": ["robot.casters=1", "payload.mass=100", "payload.position=[-0.6, 0.0]"],
        "robot.casters": ["robot.casters=1", "robot.d=0.0"],
    }
    for head, sets in cases.items():
        with pytest.raises(config.ScenarioError) as info:
            config.load("paper-nominal", sets)
        assert str(info.value).startswith(head), (head, str(info.value))
        assert "\n" not in str(info.value)


def test_the_chassis_check_counts_the_casters_the_robot_has() -> None:
    # Two swivel casters' forks and wheels weigh 0.4 kg, one's 0.2 kg: a 0.3 kg chassis
    # exists with one caster (and its centre of mass well ahead of the axle).
    sets = ["robot.caster=swivel", "robot.m_c=0.3", "robot.d=0.5"]
    with pytest.raises(config.ScenarioError) as info:
        config.load("paper-nominal", sets)
    assert str(info.value).startswith(
        "robot.m_c: m_c = 0.3 kg is too small for the caster parts (0.4 kg)"
    )
    one = config.load("paper-nominal", [*sets, "robot.casters=1"])
    model = runner.build(one).plant.model  # and the builder builds it
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    assert model.body_mass[chassis] == pytest.approx(0.3 - 0.2, abs=1e-12)


def test_every_effect_is_off_by_default() -> None:
    scn = config.load("paper-disturbance")
    ph = scn.physics
    assert ph.ground == Ground() and ph.payload is None and ph.motor is None
    assert ph.casters == 2 and scn.sim.sensor.encoder_cpr == 0
    assert scn.sim.motor is None


# --------------------------------------------------------------------------- the scene
def test_the_scene_draws_the_ground_and_the_payload_from_the_compiled_model() -> None:
    ground = Ground(regions=(FrictionRegion((4.0, 6.0), friction=0.05),),
                    ramps=(Ramp((8.0, 10.0), 0.1, 0.5),), terrain=Terrain(0.02, 0.2))  # fmt: skip
    model = build_model(ground=ground, payload=Payload(10.0, (-0.2, 0.0)))
    pieces = world_shapes(model)
    kinds = sorted(p.kind for p in pieces)
    # The ice tile (not the tiles of the ground's own friction), the ramp, the terrain.
    assert kinds == ["cube", "triangles", "triangles"]
    (ice,) = [p for p in pieces if p.kind == "cube"]
    assert ice.size[0] == pytest.approx(2.0) and ice.pos[0] == pytest.approx(5.0)
    terrain = max((p for p in pieces if p.kind == "triangles"), key=lambda p: len(p.points))
    assert len(terrain.points) <= MAX_TERRAIN_GRID**2 < Terrain(0.02, 0.2).shape[0] ** 2
    assert 0.01 < terrain.points[:, 2].max() <= 0.02  # sampled from the heights

    scene = Scene(RobotGeometry.from_model(model, d=PAPER.d))
    msg = _message_class(SceneUpdate)()
    msg.ParseFromString(scene.scene(0))
    by_id = {e.id: e for e in msg.entities}
    assert len(by_id["world/ground"].triangles) == 2 and len(by_id["world/ground"].cubes) == 1
    assert by_id["payload"].frame_id == "payload" and len(by_id["payload"].cubes) == 1
    row = np.zeros(WIDTH)
    row[COLUMNS["payload_pose"]] = (1.0, 2.0, 0.3, 0.5)
    row[COLUMNS["attitude"]] = (0.15, 0.0, 0.1)
    tf = _message_class(FrameTransforms)()
    data = scene.tf(row, 0)
    assert data is not None
    tf.ParseFromString(data)
    frames = {t.child_frame_id: t for t in tf.transforms}
    assert (frames["payload"].translation.x, frames["payload"].translation.y) == (1.0, 2.0)
    assert frames["payload"].rotation.z == pytest.approx(math.sin(0.25))
    # The chassis pitched by 0.1 rad: its rotation is about y.
    assert frames["base_link"].rotation.y == pytest.approx(math.sin(0.05))


# --------------------------------------------------------------------------- validity
def test_compare_says_from_when_the_analytic_prediction_drifts(tmp_path: Path) -> None:
    """On an ice patch of friction 0.1 the 1 s open-loop prediction of the plant's model
    holds (within 0.6 mm, in the start-up's window; measured by scripts/physics_figures.py)
    until the wheels reach the patch and drifts from then on (t = 19 s; the run diverges
    at 22.9 s); the same run without the patch holds throughout; on a slope it drifts from
    the start."""

    def report(name: str, sets: list[str]) -> dict[str, Any]:
        scn = config.load(name, ["sim.duration=26", *sets])
        out = tmp_path / f"{name}-{len(list(tmp_path.iterdir()))}"
        runner.run(scn, out)
        return compare_log(out / "run.mcap", out / "compare")["validity"]

    ice = report("ice-patch", ["ground.regions.0.friction=0.1"])
    assert 18.0 <= ice["open_loop"]["first_exceeded_s"] <= 20.0
    assert max(ice["open_loop"]["position_error_m"][:18]) < 1e-3
    assert "drifts beyond 5 mm per 1 s window from t = " in ice["verdict"]
    assert any(19.0 < a < 20.0 for a, _ in ice["slipping_intervals_s"])
    flat = report("ice-patch", ["ground.regions=[]"])
    assert flat["open_loop"]["first_exceeded_s"] is None
    assert flat["open_loop"]["max_m"] < 0.2 * VALIDITY_THRESHOLD_M  # the start-up's window
    assert "holds within 5 mm" in flat["verdict"]
    slope = report("slope", [])
    assert slope["open_loop"]["first_exceeded_s"] == 0.0
    assert slope["open_loop"]["exceeded_fraction"] == 1.0
    assert (tmp_path / "slope-2" / "compare" / "validity.png").is_file()
    assert "from t = 0 s (100% of the windows)" in slope["verdict"]
