"""The cost of the compiled summary accumulation per row, the step loop's one metrics call
per chunk (:func:`wmr_mujoco.sim.metrics.accumulate`).

    python scripts/accumulate_cost.py [--rows N] [--repeats R]

Feeds the rows of a short real run (paper-disturbance on the analytic plant), tiled to N
rows, to the compiled accumulation in chunks of the population loop's size, R times, and
prints the median cost in ns per row. Run it in two checkouts to compare them: the number
depends on the machine and its load, the difference between checkouts much less.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from wmr_mujoco import config, runner
from wmr_mujoco.sim.kernel import fast
from wmr_mujoco.sim.metrics import RunMetrics, accumulate
from wmr_mujoco.sim.simulate import CHUNK


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", type=int, default=200_000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    scn = config.load("paper-disturbance", ["sim.duration=20"])
    signals = runner.run(scn, plant="analytic", log=False).result.signals
    assert signals is not None
    base = np.ascontiguousarray(signals.rows)
    rows = np.ascontiguousarray(np.tile(base, (args.rows // len(base) + 1, 1))[: args.rows])
    rows[:, 0] = np.arange(args.rows) * scn.sim.control_dt  # time keeps increasing
    compiled = fast(accumulate)
    costs = []
    for _ in range(args.repeats + 1):  # the first compiles
        metrics = RunMetrics(scn.sim.control_dt, accumulator=compiled)
        start = time.perf_counter()
        for lo in range(0, args.rows, CHUNK):
            compiled(metrics.sums, rows[lo : lo + CHUNK])
        costs.append((time.perf_counter() - start) / args.rows * 1e9)
    print(f"accumulate: {statistics.median(costs[1:]):.1f} ns per row (median of "
          f"{args.repeats}, chunks of {CHUNK} rows)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
