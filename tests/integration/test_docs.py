"""The README stays a true front door: its test command is CI's, its exit codes are the
command's, it is short, and the pages' Python examples run as printed.

The lists a reader looks things up in (keys, scenarios, signals, metrics, options) are not
kept in the README: they are generated into docs/reference/ (``tests/unit/test_docs_pages.py``
holds them to the generator).
"""

from __future__ import annotations

import re
from pathlib import Path

from wmr_mujoco import exit_codes

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text("utf-8")
MAX_README_LINES = 250
# Text about the project's own history, which goes stale: issue numbers, sessions, stops.
HISTORY = re.compile(
    r"[Ii]ssues? #?[0-9]+|last stop|this stop|last session|this session|previous session|"
    r"slower host"
)


def section(text: str, heading: str) -> str:
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def quickstart_commands() -> list[str]:
    return re.findall(r"```sh\n(.+?)\n```", section(README, "Quickstart"))


def test_quickstart_has_exactly_two_commands_and_ci_runs_the_second():
    commands = quickstart_commands()
    assert len(commands) == 2
    assert "wmr run paper-disturbance" in commands[0]
    test_command = commands[1].split("&& ", 1)[1].replace(". .venv/bin/activate && ", "")
    ci = (ROOT / ".ci" / "run").read_text("utf-8")
    assert test_command in ci, test_command


def test_the_readme_lists_exactly_the_exit_codes_of_the_command():
    """Every code of ``wmr_mujoco.exit_codes`` has a row, and no other code does."""
    codes = {v for k, v in vars(exit_codes).items() if k.startswith("EXIT_")}
    rows = {int(c) for c in re.findall(r"^\| (\d+) \|", section(README, "Exit codes"), re.M)}
    assert rows == codes, (sorted(rows - codes), sorted(codes - rows))


def test_the_readme_is_read_in_five_minutes():
    lines = README.count("\n")
    assert lines <= MAX_README_LINES, f"README.md has {lines} lines; move detail into docs/"


def test_the_readme_docs_and_scripts_speak_of_the_product_only():
    """No issue numbers or session history in the README, the pages or the scripts."""
    files = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    files += sorted((ROOT / "scripts").glob("*.py")) + sorted((ROOT / "scripts").glob("*.sh"))
    hits = [
        f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
        for path in files
        for n, line in enumerate(path.read_text("utf-8").splitlines(), 1)
        if HISTORY.search(line)
    ]
    assert not hits, "\n".join(hits)


def test_the_history_check_can_fail():
    assert HISTORY.search("the targets of issue 12 are met")
    assert HISTORY.search("(7.7 minutes on the slower host of the last session)")
    assert not HISTORY.search("the issue of the estimator's bandwidth")


def python_examples() -> list[str]:
    text = (ROOT / "docs" / "python.md").read_text("utf-8")
    return re.findall(r"```python\n(.+?)\n```", text, flags=re.S)


def test_the_python_examples_of_the_docs_run(tmp_path, monkeypatch) -> None:
    """Each example of docs/python.md runs as printed (in a scratch folder, and on 0.5 s of
    simulated time)."""
    examples = python_examples()
    assert len(examples) == 2
    monkeypatch.chdir(tmp_path)
    for code in examples:
        code = code.replace('"sim.duration=30"', '"sim.duration=0.5"')
        code = code.replace(
            'config.load("paper-disturbance")',
            'config.load("paper-disturbance", ["sim.duration=0.5"])',
        )
        namespace: dict[str, object] = {}
        exec(compile(code, "docs/python.md", "exec"), namespace)
    assert (tmp_path / "runs" / "from-python" / "summary.json").is_file()
    assert namespace["cb"].calls == 5000  # type: ignore[attr-defined]
