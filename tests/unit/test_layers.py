"""The package's layers are a contract a tool checks, and nothing goes round in circles.

``lint-imports`` (import-linter, configured in pyproject.toml) checks the layers themselves
in CI; these tests check what it does not: that no two modules import each other, even
indirectly, and that no function imports the package to get round a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import grimp

import wmr_mujoco


def test_no_import_cycle_between_modules() -> None:
    graph = grimp.build_graph("wmr_mujoco", cache_dir=None)
    cycles = set()
    for module in graph.modules:
        for imported in graph.find_modules_directly_imported_by(module):
            if imported != module and graph.chain_exists(imported, module):
                chain = graph.find_shortest_chain(imported, module) or ()
                cycles.add(" -> ".join((module, *chain)))
    assert not cycles, "\n".join(sorted(cycles))


PACKAGE = Path(wmr_mujoco.__file__).parent
LAZY_IMPORTS_ALLOWED = ("wmr_mujoco.cli",)
"""The CLI imports each command's dependencies when the command runs: ``wmr --help`` and
``wmr scenarios`` need not load MuJoCo, numba and matplotlib."""


def test_no_function_imports_the_package() -> None:
    """Imports of the package sit at the top of a module: none inside a function works round
    a cycle or hides a dependency (the CLI's per-command imports excepted)."""
    local = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if module.startswith(LAZY_IMPORTS_ALLOWED):
            continue
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for sub in ast.walk(node):
                names = (
                    [sub.module or ""]
                    if isinstance(sub, ast.ImportFrom)
                    else [a.name for a in sub.names]
                    if isinstance(sub, ast.Import)
                    else []
                )
                local += [f"{module}:{sub.lineno} {n}" for n in names if n.startswith(PACKAGE.name)]
    assert not local, "\n".join(local)


def test_the_handler_imports_what_each_command_imports() -> None:
    """Every module a ``wmr`` command imports inside its function (what is not the standard
    library) is in its declared ``imports`` (``commands.REGISTRY``), which the handler
    imports first with Ctrl-C held: a module left out would be imported with Ctrl-C live,
    where CPython 3.11 can misreport an interrupt (cli/handler.py)."""
    import importlib.util
    import sys

    def is_module(name: str) -> bool:
        try:
            return importlib.util.find_spec(name) is not None
        except ModuleNotFoundError:  # its parent is a module, not a package
            return False

    from wmr_mujoco.cli import commands

    tree = ast.parse(Path(commands.__file__).read_text())
    functions = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    for command in commands.REGISTRY:
        wanted: set[str] = set()
        for node in ast.walk(functions[command.run.__name__]):
            if isinstance(node, ast.ImportFrom) and node.module:
                for alias in node.names:  # ``from pkg import mod`` imports pkg.mod
                    sub = f"{node.module}.{alias.name}"
                    wanted.add(sub if is_module(sub) else node.module)
            elif isinstance(node, ast.Import):
                wanted |= {a.name for a in node.names}
        wanted = {m for m in wanted if m.split(".")[0] not in sys.stdlib_module_names}
        wanted -= {"wmr_mujoco.outputs"}  # imported by the handler itself
        missing = wanted - set(command.imports)
        assert not missing, f"wmr {command.name}: imports lacks {sorted(missing)}"


_EARLY_PROBE = """
import dataclasses
import sys
from wmr_mujoco.cli import commands, handler

HEAVY = ("mujoco", "matplotlib", "numba", "wmr_mujoco.sweep", "wmr_mujoco.config")
import wmr_mujoco.plotter  # what the real start_plotter imports: light
print("plotter module:", sorted(m for m in HEAVY if m in sys.modules))
seen = {}

class Started:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        seen["ended"] = True

def start(args):
    seen["heavy"] = sorted(m for m in HEAVY if m in sys.modules)
    return Started()

def command(args):
    seen["handed"] = type(args.early).__name__
    seen["heavy_then"] = "mujoco" in sys.modules and "wmr_mujoco.sweep" in sys.modules
    return 0

handler.REGISTRY = tuple(
    dataclasses.replace(c, early=start) if c.name == "batch" else c for c in handler.REGISTRY
)
commands.COMMANDS["batch"] = command
code = handler.main(["batch", "paper-uncertain", "--vary", "robot.m_c=20,40"])
print("early:", seen["heavy"], seen["handed"], seen["heavy_then"], seen.get("ended"), code)
"""


def test_batch_starts_its_plotter_before_the_commands_imports() -> None:
    """``wmr batch`` forks its plotter (its ``early``) before MuJoCo and the package load, so
    that matplotlib loads in it on the other core meanwhile; the plotter's module itself
    imports none of them; the command gets it as ``args.early``, and it is ended after."""
    import subprocess
    import sys

    from wmr_mujoco.cli import commands

    (batch,) = [c for c in commands.REGISTRY if c.name == "batch"]
    assert batch.early is commands.start_plotter
    out = subprocess.run(
        [sys.executable, "-c", _EARLY_PROBE], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    assert out == ["plotter module: []", "early: [] Started True True 0"]
