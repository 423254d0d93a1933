"""The pages under docs/ stay true: the generated ones are what their generators write, and
the anchors, links, cited tests and scenario keys of every page exist.

``scripts/gen_docs.py`` writes docs/reference/ (and the README's table of commands) from the
declarations in the code, and ``scripts/performance_page.py`` writes docs/performance.md from
docs/bench.json: both are run here into a temporary folder and the committed files must be
byte-equal to what they write. Docstrings, the README and generated reports cite
``docs/PAGE.md#anchor``; the pages cite tests as ``tests/FILE.py::test_name`` and scenario
keys with their defaults. Each of these references is checked against what is actually
there: the headings of the page (anchors as GitHub renders them), the test functions defined
in the file, and the scenario schema.
"""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
import tomllib
from functools import cache
from pathlib import Path
from typing import Any

import pytest

from wmr_mujoco import config

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md"))
GENERATED = DOCS / "reference"
sys.path.insert(0, str(ROOT / "scripts"))
import gen_docs  # noqa: E402 (the script is not a package module)
import performance_page  # noqa: E402

WRITTEN = [p for p in PAGES if p.parent != GENERATED]  # the pages written by hand
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".ini", ".yaml", ".yml", ".json"}
SKIP_DIRS = {".git", ".venv", "venv", "build", "dist", "runs", "__pycache__", "node_modules"}

# A citation of a page from anywhere in the repository, optionally with an anchor.
CITED_PAGE = re.compile(r"docs/([A-Za-z0-9_.-]+\.md)(?:#([A-Za-z0-9_-]+))?")
# A Markdown link inside a page: [text](target), target relative to docs/.
LINK = re.compile(r"\]\(([^)\s]+)\)")
CITED_TEST = re.compile(r"tests/(test_\w+\.py)::(test_\w+)")
SECTIONS = ("robot", "controller", "reference", "disturbance", "sim", "output")
CITED_KEY = re.compile(r"`((?:" + "|".join(SECTIONS) + r")\.[A-Za-z0-9_.*]+)")
KEY_DEFAULT = re.compile(r"`([a-z_]+\.[A-Za-z0-9_.]+)`,? \(?defaults? `([^`]+)`")
TABLE_KEY_DEFAULT = re.compile(r"\|\s*`([a-z_]+\.[A-Za-z0-9_.]+)`\s*\|\s*`([^`]+)`\s*\|")


def slug(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces to '-'."""
    text = heading.strip().lower().replace("`", "")
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


@cache
def anchors(page: Path) -> frozenset[str]:
    """Every heading anchor of a Markdown page (code blocks skipped, duplicates numbered)."""
    found: set[str] = set()
    counts: dict[str, int] = {}
    fenced = False
    for line in page.read_text("utf-8").splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        match = re.match(r"#{1,6}\s+(.+?)\s*#*\s*$", line)
        if fenced or not match:
            continue
        base = slug(match.group(1))
        n = counts.get(base, 0)
        counts[base] = n + 1
        found.add(base if n == 0 else f"{base}-{n}")
    return frozenset(found)


def repository_files() -> list[Path]:
    """The repository's text files: what git tracks or would track, else a directory walk."""
    try:
        listed = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.splitlines()
        paths = [ROOT / p for p in listed]
    except (OSError, subprocess.CalledProcessError):
        paths = []
        for folder, dirs, files in os.walk(ROOT):
            dirs[:] = [d for d in dirs if d not in SKIP_DIRS and not d.endswith(".egg-info")]
            paths += [Path(folder) / f for f in files]
    return sorted(p for p in paths if p.suffix in TEXT_SUFFIXES and p.is_file())


def citations() -> list[tuple[str, str, str | None]]:
    """``(where, page, anchor)`` for every ``docs/PAGE.md[#anchor]`` in the repository."""
    this = Path(__file__).resolve()
    out = []
    for path in repository_files():
        if path.resolve() == this:  # its docstrings show the pattern, not a citation
            continue
        text = path.read_text("utf-8", errors="replace")
        for lineno, line in enumerate(text.splitlines(), 1):
            for m in CITED_PAGE.finditer(line):
                out.append((f"{path.relative_to(ROOT)}:{lineno}", m.group(1), m.group(2)))
    return out


def test_the_docs_pages_exist_and_the_index_links_every_page():
    names = {p.relative_to(DOCS).as_posix() for p in PAGES}
    assert {"index.md", "errata.md", "modelling.md", "mujoco.md", "performance.md"} <= names
    assert {f"reference/{p.name}" for p in gen_docs.PAGES} <= names
    index = (DOCS / "index.md").read_text("utf-8")
    for name in names - {"index.md"}:
        assert f"]({name})" in index, name


def _differences(written: Path, committed: Path, files: list[str]) -> list[str]:
    out = []
    for name in files:
        ours, theirs = written / name, committed / name
        if not theirs.is_file():
            out.append(f"{name}: not committed")
        elif ours.read_bytes() != theirs.read_bytes():
            out.append(f"{name}: differs from what the generator writes")
    return out


def test_the_generated_pages_are_what_the_generator_writes(tmp_path: Path):
    """docs/reference/*.md and the README's table of commands, byte for byte, and no page in
    docs/reference/ that the generator does not write."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "gen_docs.py"), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    files = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.md"))
    assert "README.md" in files and len(files) == len(gen_docs.PAGES) + 1
    wrong = _differences(tmp_path, ROOT, files)
    stale = {p.name for p in GENERATED.glob("*.md")} - {p.name for p in gen_docs.PAGES}
    wrong += [f"docs/reference/{name}: no generator writes it" for name in sorted(stale)]
    assert not wrong, "\n".join(wrong) + "\nrun python scripts/gen_docs.py"


def test_the_performance_page_is_rendered_from_the_committed_json(tmp_path: Path):
    page = tmp_path / "performance.md"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "performance_page.py"),
         str(DOCS / "bench.json"), "--out", str(page)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert page.read_bytes() == (DOCS / "performance.md").read_bytes(), (
        "docs/performance.md is not docs/bench.json's: run "
        "python scripts/performance_page.py docs/bench.json"
    )


def test_the_performance_page_shows_whatever_rows_the_json_holds():
    """Rows and targets come from the JSON with their own labels: one the bench adds is on
    the page without an edit of the renderer, and every committed row is there."""
    bench = json.loads((DOCS / "bench.json").read_text("utf-8"))
    bench["rows"].append(
        {
            "id": "q",
            "label": "a row the bench adds",
            "value": 1234.5,
            "unit": "steps/s",
            "ratio": 0.25,
        }
    )
    bench["targets"].append({"statement": "the new row >= 0.3 x", "value": 0.25, "bound": 0.3,
                             "at_most": False, "met": False, "note": ""})  # fmt: skip
    text = performance_page.render(bench)
    assert "| (q) | a row the bench adds | 1,234 steps/s | x0.25 |" in text
    assert "| the new row >= 0.3 x | 0.25 | 0.3 | **no** |" in text
    for row in bench["rows"]:
        assert f"| ({performance_page.cell(row['id'])}) |" in text, row["id"]


def test_the_metric_meanings_are_the_keys_a_run_writes():
    """``gen_docs.metric_declarations`` against the summary of a real (short, analytic) run,
    and the generator refuses to write the page when a key has no meaning."""
    written = gen_docs.summary_keys()
    declared = gen_docs.metric_declarations()
    assert set(declared) == set(written), (
        sorted(set(declared) - set(written)),
        sorted(set(written) - set(declared)),
    )
    short = dict(declared)
    del short["chattering_index"]
    original = gen_docs.metric_declarations
    try:
        gen_docs.metric_declarations = lambda: short
        with pytest.raises(SystemExit, match="chattering_index"):
            gen_docs.metrics_page()
    finally:
        gen_docs.metric_declarations = original


def test_every_key_of_the_schema_is_on_the_keys_page():
    """The generated page lists every key of the schema with its default, as TOML."""
    text = (GENERATED / "keys.md").read_text("utf-8")
    for key, (default, _) in config.key_docs().items():
        assert f"| `{key}` | `{gen_docs.toml_value(default)}` |" in text, key


def test_the_anchor_check_can_fail():
    """The checker knows GitHub's anchors, so a missing one is really missing."""
    assert slug("Eq. 10 sign") == "eq-10-sign"
    assert slug("d_hat limit") == "d_hat-limit"
    assert slug("Units in eqs. 7 and 9") == "units-in-eqs-7-and-9"
    assert "eq-10-sign" in anchors(DOCS / "errata.md")
    assert "eq-10-signs" not in anchors(DOCS / "errata.md")


def test_every_docs_anchor_cited_in_the_repository_exists():
    """``docs/PAGE.md#anchor`` in code, tests, README or docs: the page has that heading."""
    cited = citations()
    assert cited, "no citation found: the scan itself is broken"
    broken = []
    for where, page, anchor in cited:
        target = DOCS / page
        if not target.is_file():
            broken.append(f"{where}: docs/{page} does not exist")
        elif anchor is not None and anchor not in anchors(target):
            broken.append(f"{where}: docs/{page} has no heading #{anchor}")
    assert not broken, "\n".join(broken)


@pytest.mark.parametrize(
    "page", [ROOT / "README.md", *PAGES], ids=lambda p: p.relative_to(ROOT).as_posix()
)
def test_links_between_pages_resolve(page: Path):
    """Every relative link of the README and the pages names a file, and a heading there."""
    broken = []
    for target in LINK.findall(page.read_text("utf-8")):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        name, _, anchor = target.partition("#")
        linked = page if not name else (page.parent / name)
        if not linked.exists():
            broken.append(f"{target}: no file {linked.relative_to(ROOT)}")
        elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
            broken.append(f"{target}: no heading #{anchor} in {linked.name}")
    assert not broken, "\n".join(broken)


@cache
def defined_tests(file_name: str) -> frozenset[str]:
    tree = ast.parse((ROOT / "tests" / file_name).read_text("utf-8"))
    return frozenset(
        node.name
        for node in tree.body
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        and node.name.startswith("test_")
    )


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(DOCS).as_posix())
def test_every_test_a_page_cites_exists(page: Path):
    """``tests/FILE.py::test_name`` names a test function defined in that file."""
    missing = []
    for file_name, name in CITED_TEST.findall(page.read_text("utf-8")):
        if not (ROOT / "tests" / file_name).is_file():
            missing.append(f"tests/{file_name} does not exist")
        elif name not in defined_tests(file_name):
            missing.append(f"tests/{file_name}::{name} is not defined")
    assert not missing, "\n".join(missing)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(DOCS).as_posix())
def test_every_scenario_key_a_page_cites_exists(page: Path):
    """A backticked ``section.key`` is a key of the schema (``robot.*`` a prefix of some)."""
    keys = config.key_docs()
    unknown = []
    for key in set(CITED_KEY.findall(page.read_text("utf-8"))):
        key = key.rstrip(".")
        if key.endswith(".*"):
            if not any(k.startswith(key[:-1]) for k in keys):
                unknown.append(key)
        elif key not in keys:
            unknown.append(key)
    assert not unknown, sorted(unknown)


def _plain(value: Any) -> Any:
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


@pytest.mark.parametrize("page", WRITTEN, ids=lambda p: p.relative_to(DOCS).as_posix())
def test_every_default_a_page_states_is_the_code_default(page: Path):
    """``| `key` | `default` |`` rows and "`key` (default `value`)" in a hand-written page:
    the schema's default (the generated pages are checked whole, above)."""
    text = page.read_text("utf-8")
    stated = TABLE_KEY_DEFAULT.findall(text) + KEY_DEFAULT.findall(text)
    keys = config.key_docs()
    wrong = []
    for key, value in stated:
        if key not in keys:
            wrong.append(f"{key}: not a scenario key")
            continue
        documented = tomllib.loads(f"v = {value}")["v"]
        if _plain(documented) != _plain(keys[key][0]):
            wrong.append(f"{key}: page says {value}, the code's default is {keys[key][0]!r}")
    assert not wrong, "\n".join(wrong)


def test_the_default_check_can_fail():
    assert TABLE_KEY_DEFAULT.findall("| `sim.dt` | `0.002` | x |") == [("sim.dt", "0.002")]
    assert tomllib.loads("v = 0.002")["v"] != config.key_docs()["sim.dt"][0]


SPEC_OUTSIDE = re.compile(r"\bNOTES\b|\bDESIGN\.md|shared/paper")


def spec_citations() -> list[str]:
    """Every place in the repository that cites the specification kept outside it."""
    this = Path(__file__).resolve()
    hits = []
    for path in repository_files():
        if path.resolve() == this:
            continue
        for lineno, line in enumerate(path.read_text("utf-8", errors="replace").splitlines(), 1):
            if SPEC_OUTSIDE.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{lineno}: {line.strip()}")
    return hits


def test_nothing_cites_the_specification_outside_the_repository():
    hits = spec_citations()
    assert not hits, "\n".join(hits)


def test_the_pages_themselves_cite_nothing_outside_the_repository():
    hits = [h for h in spec_citations() if h.startswith("docs" + os.sep)]
    assert not hits, "\n".join(hits)
