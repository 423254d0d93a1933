"""``scripts/bench.py``'s lossless floors of a log (row (g)): which columns they count, and
that they measure what they say on rows whose compressibility is known."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
import bench  # noqa: E402 (the script is not a package module)

N = 20_000


def test_constant_and_copied_columns_are_not_counted() -> None:
    rng = np.random.default_rng(0)
    noise = rng.standard_normal(N)
    rows = np.column_stack([
        np.full(N, 3.5),  # constant
        noise,
        noise.copy(),  # a copy of the previous column, bit for bit
        -noise,  # not a copy: its sign bits differ
        np.zeros(N),  # constant
    ])  # fmt: skip
    floors = bench.log_floors(rows)
    assert floors["columns"] == 5
    assert floors["columns_varying"] == 2


def test_random_bits_do_not_compress_and_a_smooth_series_does_column_by_column() -> None:
    rng = np.random.default_rng(1)
    raw_mb = N * 8 / 1e6
    # Uniform on [1, 2): sign and exponent fixed, 52 random mantissa bits of 64, so no
    # lossless coding goes below 52/64 = 0.81 of the raw size.
    random = bench.log_floors(rng.uniform(1.0, 2.0, (N, 1)))
    assert random["per_step_mb"] > 0.8 * raw_mb
    assert random["columnar_mb"] > 0.8 * raw_mb
    # Simulation time k * 1 ms: consecutive values share sign, exponent and most of the
    # mantissa, which the XOR of neighbours in byte planes exposes better than the values
    # one after the other.
    t = np.arange(N) * 1e-3
    smooth = bench.log_floors(t[:, None])
    assert smooth["columnar_mb"] < 0.25 * raw_mb
    assert smooth["columnar_mb"] < smooth["per_step_mb"]
