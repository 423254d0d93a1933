"""Exit codes of ``wmr`` (:mod:`wmr_mujoco.exit_codes`) and the exception for bad input."""

from __future__ import annotations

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
]


class UserError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""
