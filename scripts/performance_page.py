"""Render docs/performance.md from the JSON of ``scripts/bench.py``.

    python scripts/bench.py --json docs/bench.json
    python scripts/performance_page.py docs/bench.json              # writes docs/performance.md
    python scripts/performance_page.py docs/bench.json --out PAGE   # writes PAGE instead

The page holds what the JSON holds and nothing else: the machine as the bench saw it, every
row (its id, its label, which says what it measures, its value, unit and ratio) and every
target (its statement, the measured value, the bound, whether it is met, a note). Rows and
targets are rendered in the JSON's order with the JSON's own labels, so a row the bench
adds appears here without an edit. ``tests/unit/test_docs_pages.py`` renders the committed
JSON and requires the committed page.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "performance.md"
SCRIPT = "scripts/performance_page.py"

INTRO = """\
What each layer of the testbed costs against bare MuJoCo, measured by `scripts/bench.py` and
rendered into this page by `scripts/performance_page.py` from the bench's JSON
([bench.json](bench.json)). To measure a machine of your own:

```sh
python scripts/bench.py --json docs/bench.json && python scripts/performance_page.py docs/bench.json
```

Wall-clock figures depend on the machine and on what else runs on it; the ratios are against
rows measured in the same run, so they travel better than the times. How each row is
measured is the docstring of `scripts/bench.py`; the step loop, the log's writer process and
why they cost what they do are described in [architecture.md](architecture.md#the-step-loop).
"""


def cell(text: Any) -> str:
    """Text safe inside a Markdown table cell (an escaped pipe holds inside code spans too)."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def number(v: float | None) -> str:
    """A measured value as the page shows it: three significant digits, thousands grouped."""
    if v is None:
        return ""
    return f"{v:,.0f}" if abs(v) >= 1000 else f"{v:.3g}"


def machine_line(bench: dict[str, Any]) -> str:
    m = bench.get("machine", {})
    parts = []
    if "cores" in m:
        parts.append(f"{m['cores']} cores" + (f" ({m['cpu']})" if m.get("cpu") else ""))
    for key, name in (("python", "Python"), ("mujoco", "MuJoCo"), ("numpy", "numpy")):
        if key in m:
            parts.append(f"{name} {m[key]}")
    line = "Measured on " + ", ".join(parts) + "." if parts else "The machine is not recorded."
    load = m.get("load_average")
    if load:
        line += f" Load average at the start: {float(load[0]):.2f}."
    return line


def row_line(r: dict[str, Any]) -> str:
    ratio = "" if r.get("ratio") is None else f"x{r['ratio']:.2f}"
    value = f"{number(r['value'])} {r.get('unit', '')}".strip()
    return f"| ({cell(r['id'])}) | {cell(r['label'].strip())} | {cell(value)} | {ratio} |"


def target_line(t: dict[str, Any]) -> str:
    measured = number(t["value"]) + (f" ({t['note']})" if t.get("note") else "")
    met = "yes" if t["met"] else "**no**"
    return f"| {cell(t['statement'])} | {cell(measured)} | {number(t['bound'])} | {met} |"


def render(bench: dict[str, Any]) -> str:
    rows: list[dict[str, Any]] = bench.get("rows", [])
    targets: list[dict[str, Any]] = bench.get("targets", [])
    if not rows:
        raise SystemExit("performance_page: the JSON holds no rows (written by scripts/bench.py)")
    out = ["# Performance", "", f"<!-- Rendered from docs/bench.json by {SCRIPT}. -->", "",
           INTRO, machine_line(bench), ""]  # fmt: skip
    out += ["| row | what it measures | value | ratio |", "|---|---|---|---|"]
    out += [row_line(r) for r in rows]
    out += ["", "Ratios are against (a), the bare `mj_step` loop, for the rows per step, against "
            "native `mujoco.rollout` on as many threads for the populations and batches, and "
            "against the built-in controller for the plugin's row."]  # fmt: skip
    if targets:
        out += ["", "## Targets", "", "| target | measured | bound | met |", "|---|---|---|---|"]
        out += [target_line(t) for t in targets]
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("json", type=Path, help="the JSON written by scripts/bench.py --json")
    ap.add_argument("--out", type=Path, default=PAGE, help="the page (default docs/performance.md)")
    args = ap.parse_args(argv)
    text = render(json.loads(args.json.read_text("utf-8")))
    tmp = args.out.with_name(f".{args.out.name}.tmp")
    tmp.write_text(text, "utf-8")
    tmp.replace(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
