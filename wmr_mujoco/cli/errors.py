"""The exception for bad input (the exit codes: :mod:`wmr_mujoco.exit_codes`)."""

from __future__ import annotations


class UserError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""
