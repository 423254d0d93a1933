"""The MJCF builder: geometry and inertia from RobotParams, names, exports, sanity runs."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from wmr_mujoco import model as wm
from wmr_mujoco.model import build_model, mass_properties, to_xml, write_model
from wmr_mujoco.model.ground import GRAVITY
from wmr_mujoco.model.support import SPRING_SAG, SUSPENSIONS
from wmr_mujoco.names import CASTERS, WHEELS
from wmr_mujoco.params import RobotParams
from wmr_mujoco.plant import MujocoPlant
from wmr_mujoco.plant.motor import MotorParams

ROOT = Path(__file__).resolve().parents[2]
PAPER = RobotParams()
# Distinct, non-default values so that a formula mixing two fields up fails.
ODD = RobotParams(b=0.6, r=0.11, d=0.25, m_c=23.0, m_w=1.7, I_c=9.5, I_w=0.013, I_m=0.0071)


def _body_inertia_in_body_frame(m: mujoco.MjModel, body: str) -> np.ndarray:
    """3x3 inertia of ``body`` about its CoM, in the body frame (undoing body_iquat)."""
    b = m.body(body)
    flat = np.empty(9)
    mujoco.mju_quat2Mat(flat, b.iquat)
    rot = flat.reshape(3, 3)
    return rot @ np.diag(b.inertia) @ rot.T


@pytest.mark.parametrize("caster", CASTERS)
@pytest.mark.parametrize("d", [0.0, 0.3])
def test_mass_properties_exact(caster: str, d: float) -> None:
    """Whole robot: m and I of eq. 2 (I about the vertical through P0) to 1e-9."""
    for p in (PAPER.replace(d=d), ODD.replace(d=d)):
        total, yaw = mass_properties(build_model(p, caster=caster))  # type: ignore[arg-type]
        assert abs(total - p.m) / p.m < 1e-9
        assert abs(yaw - p.I) / p.I < 1e-9


def test_mass_properties_detects_a_wrong_inertia() -> None:
    """mass_properties reads the compiled model: it sees I_c changed in the XML."""
    xml = to_xml(PAPER, suspension="rigid").replace(
        'diaginertia="15.625 15.625 15.625"', 'diaginertia="15 15 15"'
    )
    _, yaw = mass_properties(mujoco.MjModel.from_xml_string(xml))
    assert yaw == pytest.approx(PAPER.I - 0.625, rel=1e-12)


@pytest.mark.parametrize("suspension", SUSPENSIONS)
@pytest.mark.parametrize("caster", CASTERS)
def test_swivel_caster_parts_keep_chassis_totals(caster: str, suspension: str) -> None:
    """Chassis + caster parts: mass m_c, CoM at Pc, yaw inertia I_c about Pc at qpos0."""
    m = build_model(ODD, caster=caster, suspension=suspension)  # type: ignore[arg-type]
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    wheels = {m.body("wheel_right").id, m.body("wheel_left").id, 0}
    ids = [i for i in range(m.nbody) if i not in wheels]
    if caster == "swivel":
        assert len(ids) == 5  # chassis + 2 x (fork, wheel)
    else:
        assert len(ids) == (3 if suspension == "sprung" else 1)  # chassis (+ 2 sprung balls)
    mass = sum(m.body_mass[i] for i in ids)
    com = sum(m.body_mass[i] * data.xipos[i] for i in ids) / mass
    pc = data.site("Pc").xpos
    yaw = 0.0
    for i in ids:
        rot = data.ximat[i].reshape(3, 3)
        arm = data.xipos[i][:2] - pc[:2]
        yaw += (rot @ np.diag(m.body_inertia[i]) @ rot.T)[2, 2] + m.body_mass[i] * arm @ arm
    assert mass == pytest.approx(ODD.m_c, rel=1e-12)
    np.testing.assert_allclose(com, pc, atol=1e-12)
    assert yaw == pytest.approx(ODD.I_c, rel=1e-12)


# -- one test per parameter: changing it changes the compiled model as the formulas say --
# (with the casters on the chassis, so that the chassis body alone has m_c, Pc and I_c; the
# sprung casters' parts keep the totals: test_swivel_caster_parts_keep_chassis_totals)


def _pair(field: str, factor: float = 1.3) -> tuple[mujoco.MjModel, mujoco.MjModel, RobotParams]:
    changed = ODD.replace(**{field: getattr(ODD, field) * factor})
    return build_model(ODD, suspension="rigid"), build_model(changed, suspension="rigid"), changed


def _assert_eq2(m: mujoco.MjModel, p: RobotParams) -> None:
    total, yaw = mass_properties(m)
    assert total == pytest.approx(p.m, rel=1e-9)
    assert yaw == pytest.approx(p.I, rel=1e-9)


def test_param_b() -> None:
    m0, m1, p = _pair("b")
    for m, b in ((m0, ODD.b), (m1, p.b)):
        np.testing.assert_allclose(m.body("wheel_right").pos, (0, -b, 0), atol=1e-15)
        np.testing.assert_allclose(m.body("wheel_left").pos, (0, b, 0), atol=1e-15)
    _assert_eq2(m1, p)


def test_param_r() -> None:
    m0, m1, p = _pair("r")
    for m, r in ((m0, ODD.r), (m1, p.r)):
        assert m.body("chassis").pos[2] == pytest.approx(r, rel=1e-15)  # axle at height r
        for side in ("right", "left"):
            assert m.geom(f"wheel_{side}_collision").size[0] == pytest.approx(r, rel=1e-15)
            assert m.geom(f"wheel_{side}_visual").size[0] == pytest.approx(r, rel=1e-15)
    _assert_eq2(m1, p)  # r does not enter eq. 2


def test_param_d() -> None:
    m0, m1, p = _pair("d")
    for m, d in ((m0, ODD.d), (m1, p.d)):
        np.testing.assert_allclose(m.site("Pc").pos, (d, 0, 0), atol=1e-15)
        np.testing.assert_allclose(m.site("P0").pos, (0, 0, 0), atol=0)
        np.testing.assert_allclose(m.body("chassis").ipos, (d, 0, 0), atol=1e-15)
    _assert_eq2(m1, p)


def test_param_m_c() -> None:
    m0, m1, p = _pair("m_c")
    assert m0.body("chassis").mass[0] == pytest.approx(ODD.m_c, rel=1e-15)
    assert m1.body("chassis").mass[0] == pytest.approx(p.m_c, rel=1e-15)
    assert m1.body("wheel_left").mass[0] == pytest.approx(ODD.m_w, rel=1e-15)
    _assert_eq2(m1, p)


def test_param_m_w() -> None:
    m0, m1, p = _pair("m_w")
    for m, m_w in ((m0, ODD.m_w), (m1, p.m_w)):
        for side in ("right", "left"):
            assert m.body(f"wheel_{side}").mass[0] == pytest.approx(m_w, rel=1e-15)
    assert m1.body("chassis").mass[0] == pytest.approx(ODD.m_c, rel=1e-15)
    _assert_eq2(m1, p)


def test_param_I_c() -> None:
    m0, m1, p = _pair("I_c")
    for m, I_c in ((m0, ODD.I_c), (m1, p.I_c)):
        assert _body_inertia_in_body_frame(m, "chassis")[2, 2] == pytest.approx(I_c, rel=1e-12)
    _assert_eq2(m1, p)


def test_param_I_w() -> None:
    """Spin inertia about the hinge axis (body y); at most 2 I_m (a rigid wheel)."""
    m0, m1, p = _pair("I_w", 0.7)
    for m, I_w in ((m0, ODD.I_w), (m1, p.I_w)):
        for side in ("right", "left"):
            inertia = _body_inertia_in_body_frame(m, f"wheel_{side}")
            assert inertia[1, 1] == pytest.approx(I_w, rel=1e-12)
            assert inertia[0, 0] == pytest.approx(ODD.I_m, rel=1e-12)
    _assert_eq2(m1, p)  # I_w does not enter eq. 2 (only physical_wheels' M)


def test_wheel_spin_inertia_bounded_by_rigid_body() -> None:
    build_model(PAPER.replace(I_w=2 * PAPER.I_m))  # a thin disc: the limit, allowed
    with pytest.raises(ValueError, match=r"RobotParams\.I_w = 0\.0051 must be <= 2 I_m"):
        build_model(PAPER.replace(I_w=0.0051))


def test_param_I_m() -> None:
    """Diametral inertia: about body x and z (the yaw axis)."""
    m0, m1, p = _pair("I_m")
    for m, I_m in ((m0, ODD.I_m), (m1, p.I_m)):
        for side in ("right", "left"):
            inertia = _body_inertia_in_body_frame(m, f"wheel_{side}")
            assert inertia[0, 0] == pytest.approx(I_m, rel=1e-12)
            assert inertia[2, 2] == pytest.approx(I_m, rel=1e-12)
            assert inertia[1, 1] == pytest.approx(ODD.I_w, rel=1e-12)
    _assert_eq2(m1, p)


# -- structure ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("caster", "suspension", "nq", "nv"),
    [("ball", "rigid", 9, 8), ("swivel", "rigid", 13, 12), ("ball", "sprung", 11, 10),
     ("swivel", "sprung", 15, 14)],
)  # fmt: skip
@pytest.mark.parametrize("wheel", WHEELS)
def test_dimensions_pinned(caster: str, suspension: str, wheel: str, nq: int, nv: int) -> None:
    """ball: free joint + 2 wheel hinges; swivel: + 2 x (swivel hinge, caster wheel hinge);
    sprung: + a slide joint per caster."""
    m = build_model(caster=caster, wheel=wheel, suspension=suspension)  # type: ignore[arg-type]
    assert (m.nq, m.nv, m.nu) == (nq, nv, 2)
    assert m.joint("root").type[0] == mujoco.mjtJoint.mjJNT_FREE


@pytest.mark.parametrize("caster", CASTERS)
@pytest.mark.parametrize("ground", [True, False])
def test_every_element_named(caster: str, ground: bool) -> None:
    m = build_model(caster=caster, ground=ground)  # type: ignore[arg-type]
    kinds = [
        (mujoco.mjtObj.mjOBJ_BODY, m.nbody),
        (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
        (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom),
        (mujoco.mjtObj.mjOBJ_SITE, m.nsite),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu),
        (mujoco.mjtObj.mjOBJ_LIGHT, m.nlight),
    ]
    for obj, count in kinds:
        names = [mujoco.mj_id2name(m, obj, i) for i in range(count)]
        assert all(names), (obj, names)
        assert len(set(names)) == len(names)
    assert (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0) == ground


def test_joints_actuators_and_sites() -> None:
    m = build_model(PAPER)
    for side in ("right", "left"):
        j = m.joint(f"wheel_{side}")
        assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_array_equal(j.axis, (0, 1, 0))
        # the analytic model has none of these
        assert m.dof_damping[j.dofadr[0]] == 0
        assert m.dof_armature[j.dofadr[0]] == 0
        assert m.dof_frictionloss[j.dofadr[0]] == 0
    assert [m.actuator(i).name for i in range(m.nu)] == ["motor_right", "motor_left"]
    for i, side in enumerate(("right", "left")):
        a = m.actuator(i)
        assert a.trnid[0] == m.joint(f"wheel_{side}").id
        assert a.gear[0] == 1.0
        assert a.ctrllimited[0] == 0
    assert m.opt.timestep == 1e-3


@pytest.mark.parametrize("wheel", WHEELS)
def test_wheel_collision_geometry(wheel: str) -> None:
    m = build_model(PAPER, wheel=wheel)  # type: ignore[arg-type]
    for side in ("right", "left"):
        g = m.geom(f"wheel_{side}_collision")
        v = m.geom(f"wheel_{side}_visual")
        assert (v.contype[0], v.conaffinity[0]) == (0, 0)
        assert g.conaffinity[0] == 1
        assert g.condim[0] == 3
        if wheel == "ideal":
            assert g.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
            assert g.size[0] == PAPER.r
        else:
            assert g.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
            np.testing.assert_allclose(g.size[:2], (PAPER.r, 0.02))


def test_ball_caster_is_frictionless_and_wins_over_the_floor() -> None:
    m = build_model(PAPER)
    floor = m.geom("floor")
    for name in ("caster_front", "caster_rear"):
        g = m.geom(name)
        assert g.condim[0] == 1
        assert g.priority[0] > floor.priority[0]


@pytest.mark.parametrize("caster", CASTERS)
@pytest.mark.parametrize("wheel", WHEELS)
@pytest.mark.parametrize("d", [0.0, 0.3])
def test_level_at_rest_with_all_contacts_on_the_ground(caster: str, wheel: str, d: float) -> None:
    m = build_model(PAPER.replace(d=d), caster=caster, wheel=wheel)  # type: ignore[arg-type]
    robot = MujocoPlant(m, d=d)
    robot.reset()
    # At qpos0 every contact is at z = 0 and the chassis is level.
    assert robot.data.ncon >= 4
    np.testing.assert_allclose(robot.data.contact.pos[:, 2], 0.0, atol=1e-9)
    robot.step(500)
    data = robot.data
    mujoco.mj_forward(m, data)
    # Settled: the loaded contacts sink by the soft-contact penetration. MuJoCo scales
    # contact softness with the (approximate) mass of the bodies in contact, so the light
    # sprung caster (ball 0.1 kg, swivel wheel 0.1 kg) sinks more than the wheels (a few
    # microns): measured with d = 0.3, the front caster 0.09-0.12 mm, the chassis pitched
    # 2.2e-4 rad nose down, the rear caster up to 0.23 mm clear of the floor.
    sag = 3e-4
    touching = {m.geom(c.geom[1]).name for c in data.contact}
    # Both wheels and the front caster (Pc is between them) carry the robot; the rear caster
    # touches with no load (test_the_wheels_carry_the_statics...) and may hover by the sag.
    assert {"wheel_right_collision", "wheel_left_collision"} <= touching
    assert touching & {"caster_front", "caster_front_wheel"}
    np.testing.assert_allclose(data.contact.pos[:, 2], 0.0, atol=sag)
    rear = "caster_rear" if caster == "ball" else "caster_rear_wheel"
    assert data.geom(rear).xpos[2] - m.geom(rear).size[0] < sag
    np.testing.assert_allclose(data.qpos[3:7], (1, 0, 0, 0), atol=sag / 2)  # level
    np.testing.assert_allclose(robot.pose(), (0, 0, 0), atol=1e-6)  # Pc stays put
    if caster == "ball":
        dims = {int(c.dim) for c in data.contact if m.geom(c.geom[1]).name.startswith("caster")}
        assert dims == {1}  # the caster's frictionless condim won over the floor's 3


def test_contact_settings_scale_with_timestep() -> None:
    m = build_model(timestep=5e-4)
    assert m.opt.timestep == 5e-4
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    np.testing.assert_allclose(m.geom("wheel_left_collision").solref, (1e-3, 1.0))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"caster": "omni"}, "caster must be one of"),
        ({"wheel": "mecanum"}, "wheel must be one of"),
        ({"timestep": 0.0}, "timestep must be"),
        ({"timestep": math.nan}, "timestep must be"),
    ],
)
def test_bad_options_rejected(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        wm.build_mjcf(**kwargs)  # type: ignore[arg-type]


def test_swivel_rejects_a_chassis_lighter_than_its_casters() -> None:
    with pytest.raises(ValueError, match="m_c"):
        build_model(PAPER.replace(m_c=0.3), caster="swivel")
    build_model(PAPER.replace(m_c=0.3), caster="ball")  # two sprung balls of 0.1 kg
    with pytest.raises(ValueError, match="m_c"):
        build_model(PAPER.replace(m_c=0.2), caster="ball")
    build_model(PAPER.replace(m_c=0.2), caster="ball", suspension="rigid")  # nothing to subtract


# -- exported files ----------------------------------------------------------------------


@pytest.mark.parametrize(("name", "ground"), [("wmr.xml", False), ("scene.xml", True)])
def test_models_on_disk_are_up_to_date(name: str, ground: bool) -> None:
    path = ROOT / "models" / name
    assert path.exists(), "models/ is missing files: run scripts/export_models.py"
    assert path.read_text(encoding="utf-8") == to_xml(PAPER, ground=ground), (
        f"models/{name} differs from what wmr_mujoco.model builds now: run scripts/export_models.py"
    )


@pytest.mark.parametrize("name", ["wmr.xml", "scene.xml"])
def test_exported_files_load_with_plain_mujoco(name: str) -> None:
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models" / name))
    assert mass_properties(m) == pytest.approx((PAPER.m, PAPER.I), rel=1e-9)


def test_export_script_check_mode() -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "export_models.py"), "--check"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize("caster", CASTERS)
@pytest.mark.parametrize("wheel", WHEELS)
def test_write_model(tmp_path: Path, caster: str, wheel: str) -> None:
    out = write_model(tmp_path / "robot.xml", ODD, caster=caster, wheel=wheel)  # type: ignore[arg-type]
    m = mujoco.MjModel.from_xml_path(str(out))
    assert mass_properties(m) == pytest.approx((ODD.m, ODD.I), rel=1e-9)
    assert m.ngeom == build_model(ODD, caster=caster, wheel=wheel).ngeom  # type: ignore[arg-type]


# -- sanity: random torques --------------------------------------------------------------


@pytest.mark.parametrize("caster", CASTERS)
@pytest.mark.parametrize("wheel", WHEELS)
def test_random_torques_10s_no_warning_all_finite(caster: str, wheel: str) -> None:
    """10 s of seeded random wheel torques (new value every 0.1 s, |tau| <= 10 N m)."""
    robot = MujocoPlant(build_model(PAPER, caster=caster, wheel=wheel), d=PAPER.d)  # type: ignore[arg-type]
    robot.reset()
    rng = np.random.default_rng(1234)
    for _ in range(100):
        robot.set_torques(rng.uniform(-10, 10, size=2))
        robot.step(100)
        assert np.all(np.isfinite(robot.data.qpos))
        assert np.all(np.isfinite(robot.data.qvel))
    assert robot.time == pytest.approx(10.0)
    assert robot.warnings() == {}
    # still on its wheels: axle at height r, roll and pitch within 0.1 degree
    assert abs(robot.data.qpos[2] - PAPER.r) < 1e-3
    quat = robot.data.qpos[3:7]
    up = np.array([2 * (quat[1] * quat[3] + quat[0] * quat[2]), 0, 0])  # x of body z axis
    up[1] = 2 * (quat[2] * quat[3] - quat[0] * quat[1])
    assert np.linalg.norm(up[:2]) < math.radians(0.1)


# --- the MJCF strings kept by to_xml -----------------------------------------------------


def _fresh_xml(params: RobotParams, **kwargs: Any) -> str:
    """What to_xml builds when it keeps nothing yet (its strings emptied first)."""
    from wmr_mujoco.model import mjcf as builder

    builder._XML_CACHE.clear()
    return to_xml(params, **kwargs)


def test_to_xml_keeps_each_robots_string_and_tells_apart_every_float() -> None:
    from wmr_mujoco.model import mjcf as builder

    builder._XML_CACHE.clear()
    p = RobotParams(d=0.0)
    first = to_xml(p, caster="swivel")
    assert to_xml(RobotParams(d=0.0), caster="swivel") is first  # an equal robot: kept
    assert first == _fresh_xml(p, caster="swivel")
    # -0.0 == 0.0, but the robot built from it is its own (its sites' positions print -0).
    negative = to_xml(RobotParams(d=-0.0), caster="swivel")
    assert negative == _fresh_xml(RobotParams(d=-0.0), caster="swivel")
    assert negative != first
    # Every option is part of the key.
    assert to_xml(p, caster="ball") == _fresh_xml(p, caster="ball") != first
    assert to_xml(p, caster="swivel", timestep=2e-3) == _fresh_xml(
        p, caster="swivel", timestep=2e-3
    )


def test_to_xml_keeps_at_most_its_cache_size() -> None:
    from wmr_mujoco.model import mjcf as builder

    builder._XML_CACHE.clear()
    for i in range(builder.XML_CACHE_SIZE + 5):
        to_xml(RobotParams(m_c=30.0 + i))
    assert len(builder._XML_CACHE) == builder.XML_CACHE_SIZE
    # The oldest went first: the newest is still the one kept, an early one is built again.
    newest = RobotParams(m_c=30.0 + builder.XML_CACHE_SIZE + 4)
    assert to_xml(newest) is to_xml(newest)
    oldest = repr(RobotParams(m_c=30.0))
    assert not any(key.startswith(f"({oldest},") for key in builder._XML_CACHE)
    assert any(key.startswith(f"({newest!r},") for key in builder._XML_CACHE)


# -- the support: sprung casters carry the statics of the paper's robot --------------------


def _contact_loads(robot: MujocoPlant) -> dict[str, float]:
    """Normal force (N) on each robot geom in contact, from MuJoCo's contact forces."""
    m, data = robot.model, robot.data
    out: dict[str, float] = {}
    f = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        mujoco.mj_contactForce(m, data, i, f)
        name = m.geom(c.geom[1]).name
        out[name] = out.get(name, 0.0) + float(f[0])
    return out


@pytest.mark.parametrize("caster", CASTERS)
@pytest.mark.parametrize(("d", "casters"), [(0.0, 2), (0.3, 2), (0.3, 1), (0.6, 2)])
def test_the_wheels_carry_the_statics_of_the_paper_s_robot_at_rest(
    caster: str, d: float, casters: int
) -> None:
    """At rest each wheel carries (m g - m_c g d / x_front) / 2 and the front caster the rest:
    the loads of two drive wheels and one free front wheel (support.static_loads), to 0.2 %.
    (With the casters rigid the loads are MuJoCo's pick: 55.8 N on each wheel of the
    paper's robot against the statics' 98.1 N; the test below.)"""
    p = PAPER.replace(d=d)
    robot = MujocoPlant(build_model(p, caster=caster, casters=casters), d=d)  # type: ignore[arg-type]
    robot.reset()
    robot.step(300)
    loads = _contact_loads(robot)
    supports = wm.caster_supports(p, caster, casters)  # type: ignore[arg-type]
    wheel = (p.m * GRAVITY - sum(s.load for s in supports)) / 2.0
    for side in ("right", "left"):
        assert loads[f"wheel_{side}_collision"] == pytest.approx(wheel, rel=2e-3)
    front = "caster_front" if caster == "ball" else "caster_front_wheel"
    assert loads.get(front, 0.0) == pytest.approx(supports[0].load, rel=2e-3, abs=0.2)
    rear = "caster_rear" if caster == "ball" else "caster_rear_wheel"
    assert loads.get(rear, 0.0) < 0.2  # it just touches: no load at rest


def test_the_rigid_pair_of_casters_is_indeterminate() -> None:
    """The same measurement on the casters fixed to the chassis finds MuJoCo's pick, not the
    statics: the previous model's wheel load (what the test above guards against)."""
    robot = MujocoPlant(build_model(PAPER, suspension="rigid"), d=PAPER.d)
    robot.reset()
    robot.step(300)
    wheel = (PAPER.m * GRAVITY - wm.caster_supports(PAPER, "ball")[0].load) / 2.0
    assert _contact_loads(robot)["wheel_right_collision"] < 0.6 * wheel


@pytest.mark.parametrize("caster", CASTERS)
def test_the_springs_are_preloaded_to_the_static_loads_and_stable_at_any_step(caster: str) -> None:
    p = ODD
    for dt in (1e-3, 0.05):
        m = build_model(p, caster=caster, timestep=dt)  # type: ignore[arg-type]
        for s in wm.caster_supports(p, caster):  # type: ignore[arg-type]
            j = m.joint(f"caster_{s.name}_suspension")
            k, c = m.jnt_stiffness[j.id], m.dof_damping[j.dofadr[0]]
            assert k == pytest.approx(p.m * GRAVITY / SPRING_SAG, rel=1e-12)
            assert -k * m.qpos_spring[j.qposadr[0]] == pytest.approx(s.preload, rel=1e-12)
            assert k * dt < 2 * c  # semi-implicit Euler with implicit damping: stable


# -- MuJoCo's own DC motors and sensor delays (builder options, off by default) ----------


@pytest.mark.parametrize("inductance", [0.0, 1e-3])
def test_native_motors_carry_the_motor_section_s_parameters(inductance: float) -> None:
    """``native_motor`` makes the wheel actuators MuJoCo dcmotors seen at the wheel: gear 1,
    K = N sqrt(k_t k_e), the supply as the driver's Vmax, the current limit as the force
    range K i_max, an activation (the current) only with an inductance."""
    p = MotorParams(inductance=inductance, torque_constant=0.04, back_emf_constant=0.06,
                    gear_ratio=25.0, voltage_limit=18.0, current_limit=12.0)  # fmt: skip
    m = build_model(PAPER, native_motor=p)
    assert [m.actuator(i).name for i in range(m.nu)] == ["motor_right", "motor_left"]
    k = 25.0 * math.sqrt(0.04 * 0.06)
    for i, side in enumerate(("right", "left")):
        assert m.actuator_trnid[i, 0] == m.joint(f"wheel_{side}").id
        assert m.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_DCMOTOR
        assert m.actuator_gear[i, 0] == 1.0
        np.testing.assert_allclose(m.actuator_gainprm[i, :2], (0.5, k), rtol=1e-12)
        np.testing.assert_allclose(m.actuator_forcerange[i], (-k * 12.0, k * 12.0), rtol=1e-12)
    assert m.na == (2 if inductance else 0)
    plain = build_model(PAPER)
    assert all(plain.actuator_dyntype == mujoco.mjtDyn.mjDYN_NONE)  # the default: ideal torque


def test_sensor_delay_reads_mujoco_s_sensors_late_by_whole_steps() -> None:
    m = build_model(PAPER, timestep=1e-3, sensor_delay=0.004)
    names = [m.sensor(i).name for i in range(m.nsensor)]
    assert names == [n for n, _, _ in wm.actuators.SENSORS]
    np.testing.assert_allclose(m.sensor_delay, 0.004)
    assert build_model(PAPER, sensor_delay=0.0).sensor_delay.max() == 0.0
    assert build_model(PAPER).nsensor == 0
    with pytest.raises(ValueError, match="whole number"):
        build_model(PAPER, timestep=1e-3, sensor_delay=0.0015)
