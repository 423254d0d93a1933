"""The ``wmr`` command line: the commands, each declared once
(:data:`~wmr_mujoco.cli.commands.REGISTRY`, their arguments in
:mod:`~wmr_mujoco.cli.parser`), and the one top-level handler
(:mod:`~wmr_mujoco.cli.handler`) that maps every ending to an exit code."""

from __future__ import annotations

from wmr_mujoco.cli.commands import build_parser
from wmr_mujoco.cli.errors import UserError
from wmr_mujoco.cli.handler import main
from wmr_mujoco.exit_codes import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
)

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAILED",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "UserError",
    "build_parser",
    "main",
]
