"""MuJoCo against the analytic models under open-loop torques (the numbers of the fidelity table).

Measured (dt = 1 ms, 10 s from rest, nominal ball/ideal robot, d = 0.3 m; see
``scripts/model_fidelity.py``): ``physical_wheels`` within 0.10% of the distance travelled
in every case, heading within 2.2e-3 rad; ``physical`` 0.8-3.8%; ``printed`` 42-88%. The
tolerances below leave a factor of about 5 over the measurement.
"""

from __future__ import annotations

import math

import pytest

from wmr_mujoco.analysis.fidelity import OPEN_LOOP_CASES, FidelityRow, fidelity
from wmr_mujoco.names import DYNAMIC_MODELS
from wmr_mujoco.params import RobotParams

PAPER = RobotParams()
MOVING = [c for c in OPEN_LOOP_CASES if c != "spin"]
TURNING = [c for c in OPEN_LOOP_CASES if c != "straight"]


def _by(rows: list[FidelityRow]) -> dict[tuple[str, str], FidelityRow]:
    return {(r.case, r.model): r for r in rows}


@pytest.fixture(scope="module")
def nominal() -> dict[tuple[str, str], FidelityRow]:
    return _by(fidelity(PAPER))


@pytest.mark.parametrize("case", list(OPEN_LOOP_CASES))
def test_physical_wheels_matches_mujoco(nominal: dict, case: str) -> None:
    row = nominal[(case, "physical_wheels")]
    assert row.warnings == {}
    assert row.distance > 5.0  # the robot goes somewhere (spin: pushed forward, d > 0)
    assert row.relative_position_error < 5e-3  # measured <= 1.0e-3
    assert row.heading_error < 1e-2  # rad, measured <= 2.2e-3
    assert row.u_error < 2e-2  # m/s, measured <= 3.8e-3
    assert row.w_error < 1e-2  # rad/s, measured <= 2.5e-3
    if case == "straight":
        assert math.isnan(row.heading_ratio)  # no turn predicted ...
        assert abs(row.turned) < 1e-9  # ... and none made
    else:
        assert abs(row.heading_ratio - 1.0) < 5e-3  # measured <= 7e-4


@pytest.mark.parametrize("case", [c for c in TURNING if c in MOVING])
def test_models_ranked_as_notes_item_4_predicts(nominal: dict, case: str) -> None:
    """physical_wheels < physical < printed (d != 0: the printed M22 and C = 0 are wrong)."""
    errors = [nominal[(case, model)].position_error for model in DYNAMIC_MODELS]
    printed, physical, wheels = errors
    assert wheels < physical < printed
    assert printed > 10 * wheels
    assert nominal[(case, "printed")].relative_position_error > 0.2  # measured 0.42-0.88


def test_straight_line_tells_only_the_wheel_inertia_apart(nominal: dict) -> None:
    """Without turning the printed and physical models coincide (same M11 = m, w = 0)."""
    printed, physical, wheels = (nominal[("straight", m)] for m in DYNAMIC_MODELS)
    assert printed.position_error == physical.position_error
    assert wheels.position_error < 0.1 * physical.position_error


def test_spin_with_offset_pushes_forward_in_mujoco_too(nominal: dict) -> None:
    """Spinning about P0 with d != 0 is not a pure rotation (m u' = m_c d w^2 + ...):
    docs/mujoco.md#spin-about-p0."""
    row = nominal[("spin", "physical_wheels")]
    assert row.distance > 5.0
    assert nominal[("spin", "printed")].position_error > 100 * row.position_error


def test_lateral_slip_stays_near_zero(nominal: dict) -> None:
    """|v of P0 across the heading|: raw (with -u w dt, see MujocoPlant.lateral_slip), excess."""
    for case in OPEN_LOOP_CASES:
        row = nominal[(case, "physical_wheels")]
        assert row.lateral_slip < 5e-3  # m/s, measured <= 2.9e-3
        assert row.lateral_slip_excess < 2e-3  # m/s, measured <= 4.4e-4


def test_disturbance_channel_equals_torque_channel(nominal: dict) -> None:
    """The paper's tau_d as applied joint torques moves the robot exactly like wheel torques."""
    for model in DYNAMIC_MODELS:
        a = nominal[("paper_tau_d_as_torque", model)]
        b = nominal[("paper_tau_d_as_disturbance", model)]
        assert b.position_error == pytest.approx(a.position_error, rel=1e-6, abs=1e-12)
        assert b.distance == pytest.approx(a.distance, rel=1e-9)


def test_centre_of_mass_on_the_axle() -> None:
    """d = 0: printed and physical coincide; physical_wheels still matches MuJoCo."""
    rows = _by(fidelity(PAPER.replace(d=0.0), cases=MOVING))
    for case in MOVING:
        printed, physical, wheels = (rows[(case, m)] for m in DYNAMIC_MODELS)
        assert printed.position_error == physical.position_error
        assert wheels.relative_position_error < 5e-3  # measured <= 1.6e-3
        assert wheels.heading_error < 1e-2  # measured <= 2.2e-3
        assert wheels.position_error < physical.position_error  # I_w matters


@pytest.mark.parametrize("d", [0.0, 0.3])
def test_wide_wheel_scrubs_when_turning(d: float) -> None:
    """The 'unmodelled dynamics' wheel: a 4 cm cylinder touching at two points.

    Straight ahead it rolls like the ideal wheel; under a pure spin torque (0.5 N m, 3 s
    from rest) its two contacts scrub and it turns far less than physical_wheels predicts:
    measured 3% (d = 0) and 23% (d = 0.3) of the predicted heading with these stiff
    contacts (docs/mujoco.md#wheel-contact; softer contacts scrub
    less: 19% / 27% with MuJoCo's default solref 0.02 s).
    """
    p = PAPER.replace(d=d)
    straight, spin = fidelity(
        p, wheel="wide", cases=["straight", "spin"], models=["physical_wheels"], duration=3.0
    )
    assert straight.relative_position_error < 5e-3
    assert spin.warnings == {}
    assert 0.0 < spin.heading_ratio < 0.5


def test_swivel_caster_is_close_but_not_exact() -> None:
    """Real swivel casters (mass, friction, self-steering, each on its spring) cost a few
    percent.

    Measured: 0.14-8.8% of the distance (worst with the paper's reversing sinusoid, whose
    torque pitches the chassis onto each sprung caster in turn), lateral slip beyond
    ``-u w dt`` up to 3.5 mm/s.
    """
    rows = fidelity(PAPER, caster="swivel", models=["physical_wheels"])
    worst = max(r.relative_position_error for r in rows)
    assert all(r.warnings == {} for r in rows)
    assert 1e-3 < worst < 0.1
    assert all(r.lateral_slip_excess < 5e-3 for r in rows)


def test_unknown_case_rejected() -> None:
    with pytest.raises(ValueError, match="unknown case"):
        fidelity(cases=["zigzag"])
    with pytest.raises(ValueError, match="whole number"):
        fidelity(cases=["spin"], duration=0.0105)


def test_relative_error_undefined_without_motion() -> None:
    row = fidelity(PAPER.replace(d=0.0), cases=["spin"], models=["physical_wheels"], duration=1.0)
    assert math.isnan(row[0].relative_position_error)
    assert row[0].heading_error < 1e-3
