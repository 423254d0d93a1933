"""The paper's scenarios keep their numbers: a stored fingerprint holds every change that
is not meant to move them to the same rows.

``tests/data/same_numbers.json`` holds, for each of the first version's bundled scenarios on
both plants, the rows at six times of its first 5 s and the 5 s summary. It was written by
``python scripts/same_numbers.py fingerprint``. Effects beyond the paper are off by default,
so they must not move these numbers; a change that means to (the casters' sprung support
did: it moves every MuJoCo case, and ``robot.suspension = "rigid"`` gives the rows before it)
rewrites the fingerprint and says why in its commit.

Tolerance: under the MuJoCo release that wrote the fingerprint (each case names it),
1e-9 relative (1e-12 absolute): the numbers are deterministic on one machine; the slack only
admits another CPU's last-bit rounding in MuJoCo's solver. Under another release,
``|a - b| <= 1e-6 max(1, |b|)``: a release moves the last bits of the contact solution,
and over 5 s of closed loop they grow (MuJoCo 4.2.0 against 4.0.1: at most 3.5e-9 on that
scale, the wheel angles of ``paper-uncertain``), while a change to a law, a gain or the
model moves these numbers by far more than 1e-6 within 5 s.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
import same_numbers  # noqa: E402 (the script that wrote the fingerprint computes it again)

DATA = json.loads(same_numbers.FINGERPRINT.read_text())


@pytest.mark.parametrize("case", sorted(DATA))
def test_the_bundled_scenarios_keep_their_numbers(case: str) -> None:
    name, plant = case.rsplit("-", 1)
    now = same_numbers.fingerprint(name, plant)
    then = DATA[case]
    rtol, atol = (1e-9, 1e-12) if then["mujoco"] == mujoco.__version__ else (1e-6, 1e-6)
    for key, rows in then["rows"].items():
        np.testing.assert_allclose(
            np.array(now["rows"][key], float), np.array(rows, float), rtol=rtol, atol=atol,
            err_msg=f"{case}: signal {key} (fingerprint of MuJoCo {then['mujoco']}, "
                    f"running {mujoco.__version__})",
        )  # fmt: skip
    for key, value in then["summary"].items():
        # Nested values (velocity_error_rms is a dict, torque_peak_Nm a list) leaf by leaf,
        # flattened as the script's own check does.
        got: dict[str, object] = {}
        want: dict[str, object] = {}
        same_numbers._flat(now["summary"][key], key, got)
        same_numbers._flat(value, key, want)
        assert got.keys() == want.keys(), (case, key, now["summary"][key], value)
        for leaf, w in want.items():
            assert _close(got[leaf], w, rtol, atol), (case, leaf, got[leaf], w)


def test_the_fingerprint_names_the_mujoco_that_wrote_it() -> None:
    versions = {case["mujoco"] for case in DATA.values()}
    assert len(versions) == 1 and all(v.count(".") == 2 for v in versions), versions


def _close(got: object, want: object, rtol: float, atol: float) -> bool:
    """The tolerance above for one value: numbers within it, NaN only where the fingerprint
    has it (a non-finite number is stored as ``None``), the rest equal."""
    if isinstance(want, float):
        if not math.isfinite(want):
            nan = math.isnan(want)
            return isinstance(got, float) and (got == want or (nan and math.isnan(got)))
        return isinstance(got, (int, float)) and got == pytest.approx(want, rel=rtol, abs=atol)
    return got == want
