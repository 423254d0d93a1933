"""The exit codes of ``wmr``, each with its meaning: the one place they are written.

A batch's, a study's and a stress run's outcome carries one of them too (``exit_code``), so
that the command returns it as it is. ``docs/reference/cli.md`` lists them from
:data:`MEANINGS`.
"""

from __future__ import annotations

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130

MEANINGS: dict[int, str] = {
    EXIT_OK: "success (for `wmr batch`: the batch completed; runs that diverged are results)",
    EXIT_FAILED: "a run diverged, or its controller plugin failed; `wmr batch` completed with "
    "`error` runs or lost its scheduler; `wmr tune` found no feasible trial or lost its "
    "scheduler",
    EXIT_BAD_INPUT: "bad input, or an output that cannot be written: one line naming the key, "
    "file, folder or plugin, and why",
    EXIT_INTERNAL: "internal error (a bug: please report it): one line and the path of a file "
    "holding the traceback",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C, SIGTERM, SIGHUP): what was written so far is kept, "
    "the log closed and indexed",
}
"""``{code: its meaning}``, in the words of the README's table."""
