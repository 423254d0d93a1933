"""The one top-level handler of ``wmr``: runs a command and maps every ending to an exit code.

The codes and their meanings are :data:`wmr_mujoco.exit_codes.MEANINGS`.

Nothing else prints a traceback: every exception ends here.
"""

from __future__ import annotations

import argparse
import datetime
import errno
import functools
import importlib
import os
import re
import select
import signal
import sqlite3
import sys
import tempfile
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from wmr_mujoco.cli.commands import COMMANDS, REGISTRY, build_parser
from wmr_mujoco.cli.errors import UserError
from wmr_mujoco.exit_codes import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK
from wmr_mujoco.interrupts import (
    HELD,
    begin_process,
    deferred_interrupts,
    ignored,
    stop_on_first,
)
from wmr_mujoco.outputs import OutputError, disk_full

# OSErrors that say an output cannot be written (or an input read): the user's to fix.
_OUTPUT_ERRNOS = frozenset(
    {
        errno.ENOSPC,
        errno.EDQUOT,
        errno.EROFS,
        errno.EACCES,
        errno.EPERM,
        errno.ENAMETOOLONG,
        errno.ENOTDIR,
        errno.EISDIR,
        errno.EEXIST,
        errno.ENOENT,
    }
)


def one_line(message: str, limit: int = 2000) -> str:
    """``message`` as one printable line: line breaks and other control characters that a
    user's own text may carry (a key, a value, a file name) are shown escaped."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in message)
    return text if len(text) <= limit else text[: limit - 4] + " ..."


def _stop_gracefully(signum: int, frame: Any) -> None:
    # SIGTERM and SIGHUP end a run the way Ctrl-C does: logs closed, results kept.
    raise KeyboardInterrupt


def _bad_input_types() -> tuple[type[BaseException], ...]:
    # Imported here, not at the top: `wmr --help` need not load MuJoCo and numba.
    from wmr_mujoco.config import ScenarioError
    from wmr_mujoco.control import PluginError
    from wmr_mujoco.recording import LogError

    return (UserError, ScenarioError, OutputError, LogError, PluginError, FileExistsError)


def _os_error_line(exc: OSError) -> str | None:
    """The one line for an OSError about a path the user named, or ``None`` if it is not one."""
    if exc.errno not in _OUTPUT_ERRNOS or exc.filename is None:
        return None
    what = exc.strerror or str(exc)
    line = f"{exc.filename}: {what}"
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        line += (
            "; what was written before is kept (a log cut short opens with "
            "`wmr recover RUN.mcap -o FIXED.mcap`)"
        )
    return line


def save_traceback(exc: BaseException, argv: Sequence[str]) -> str | None:
    """Write ``exc``'s traceback, the command line and the versions to a new file in the
    temporary folder (``TMPDIR``); its path, or ``None`` if even that cannot be written."""
    from wmr_mujoco import __version__

    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    try:
        fd, path = tempfile.mkstemp(prefix=f"wmr-crash-{stamp}-", suffix=".txt")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            # A file name of any bytes in the command line is written too, as \xNN.
            command = " ".join(argv).encode("utf-8", "surrogateescape")
            f.write(f"wmr {command.decode('utf-8', 'backslashreplace')}\n")
            f.write(f"wmr-mujoco {__version__}, Python {sys.version.split()[0]}\n\n")
            f.write("".join(traceback.format_exception(exc)))
    except OSError:
        return None
    return path


def _stdout_closed() -> bool:
    """Whether our standard output is a pipe whose reader has gone (the pipe of a child
    process, such as the log writer, breaks for other reasons). A pipe without reader polls
    as an error condition."""
    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & select.POLLERR for _, ev in poll.poll(0))
    except (OSError, ValueError, AttributeError):
        return False


def _quiet_stdout() -> None:
    """After a closed stdout pipe (``wmr scenarios | head``): no more writes to it."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """``wmr``: parse ``argv`` (default: ``sys.argv[1:]``), run the command, return the code.

    Without ``argv`` this is the process's own command (the ``wmr`` script, ``python -m
    wmr_mujoco.cli``), which ends with the returned code: once the command has chosen it,
    further signals are dropped (:func:`_settle`). Called with ``argv`` (from Python, a
    test) it leaves the signal handlers of the caller's process as they were.
    """
    if argv is not None:
        return _main(list(argv), _stop_gracefully)
    code = EXIT_INTERRUPTED
    try:
        try:
            # Python's handler for SIGINT is replaced first: from here, as in the command,
            # one Ctrl-C stops the command and the ones after it are dropped.
            begin_process()
            if not ignored(signal.SIGINT):  # an inherited SIG_IGN is the user's wish
                signal.signal(signal.SIGINT, stop_on_first)
            code = _main(sys.argv[1:], stop_on_first)
        finally:
            _settle()
    except KeyboardInterrupt:  # a Ctrl-C landed while the ending was being reported
        _settle()
    return code


def _settle() -> None:
    """From here the work is over and only the exit code is left: a further Ctrl-C,
    SIGTERM or SIGHUP (a user pressing again while the summary prints) is ignored, so that
    the exit code stays the one the command chose.

    ``SIG_IGN``, not a Python function that drops them: while the interpreter shuts down it
    puts every Python-level handler back to the default action, so a third Ctrl-C in those
    last milliseconds killed a run that had written its log and summary (exit -2).
    """
    for signum in HELD:
        signal.signal(signum, signal.SIG_IGN)


def _main(argv: list[str], on_stop: Callable[[int, Any], None]) -> int:
    """Run the command of ``argv``; SIGTERM and SIGHUP go to ``on_stop`` meanwhile (unless
    ignored), everything printed goes through :class:`Printable` streams, and a library's
    warning is a one-line note (:func:`_note`)."""
    prefix = ["wmr"]
    with _printable_streams(), warnings.catch_warnings():
        warnings.showwarning = functools.partial(_note, prefix, set())
        return _command(argv, on_stop, prefix)


def _note(
    prefix: list[str],
    seen: set[str],
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """A warning as one line, ``wmr CMD: note: ...``, once per text: a library's source
    path and line are not the user's business."""
    text = one_line(str(message).strip().splitlines()[0] if str(message).strip() else "", 300)
    if text in seen:
        return
    seen.add(text)
    print(f"{prefix[0]}: note: {text or category.__name__}", file=sys.stderr)


def _command(argv: list[str], on_stop: Callable[[int, Any], None], name: list[str]) -> int:
    prefix = "wmr"
    args: argparse.Namespace | None = None
    try:
        args = build_parser().parse_args(argv)  # a usage error exits 2 with argparse's message
        prefix = name[0] = f"wmr {args.command}"
        for signum in (signal.SIGTERM, signal.SIGHUP):
            if not ignored(signum):
                signal.signal(signum, on_stop)
        # The command's modules are imported first, with Ctrl-C held: in CPython 3.11 a
        # KeyboardInterrupt inside code run by exec() (dataclasses and namedtuples build
        # their methods so) marks the interpreter to end by SIGINT, whatever exit code the
        # handler returns; inside a pybind11 module's initialisation (MuJoCo's bindings)
        # it becomes "ImportError: initialization failed". Held, it is delivered right
        # after the imports, as a KeyboardInterrupt that ends here with exit code 130.
        # What the command starts early (a helper process) starts before them, light.
        with ExitStack() as early:
            with deferred_interrupts():
                command = next(c for c in REGISTRY if c.name == args.command)
                start = command.early
                args.early = early.enter_context(start(args)) if start is not None else None
                for module in ("mujoco", *command.imports):
                    importlib.import_module(module)
            return COMMANDS[args.command](args)
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError as exc:
        if _stdout_closed():
            _quiet_stdout()  # the reader of our output has gone: nothing is wrong here
            return EXIT_OK
        return _internal_error(prefix, exc, argv)
    except Exception as exc:
        if _caused_by_interrupt(exc):
            print(f"{prefix}: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        if isinstance(exc, _bad_input_types()):
            print(f"{prefix}: error: {one_line(str(exc))}", file=sys.stderr)
            return EXIT_BAD_INPUT
        if isinstance(exc, OSError) and (line := _os_error_line(exc)) is not None:
            print(f"{prefix}: error: {one_line(line)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        if (line := _no_space_line(exc, args)) is not None:
            print(f"{prefix}: error: {one_line(line)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        return _internal_error(prefix, exc, argv)


_UNPRINTABLE = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f\u2028\u2029\ud800-\udfff]")


def _escape(match: re.Match[str]) -> str:
    c = match.group()
    if "\udc80" <= c <= "\udcff":  # a byte of a file name that is not UTF-8 (surrogateescape)
        return f"\\x{ord(c) - 0xDC00:02x}"
    return repr(c)[1:-1] if ord(c) < 0x100 else f"\\u{ord(c):04x}"


def printable(text: str) -> str:
    """``text`` with control characters (but line breaks, tabs and carriage returns) and
    the undecodable bytes of file names shown escaped (``\\x1b``, ``\\xff``): a scenario's
    description or a file name cannot drive the terminal, nor fail to encode."""
    return _UNPRINTABLE.sub(_escape, text)


class Printable:
    """A text stream that writes through :func:`printable` to ``stream``."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        self.stream.write(printable(text))
        return len(text)

    def __getattr__(self, name: str) -> Any:  # flush, fileno, isatty, encoding...
        return getattr(self.stream, name)


@contextmanager
def _printable_streams() -> Iterator[None]:
    """``sys.stdout`` and ``sys.stderr`` as :class:`Printable` streams inside the block."""
    saved = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = Printable(sys.stdout), Printable(sys.stderr)
    try:
        yield
    finally:
        sys.stdout, sys.stderr = saved


def _chain(exc: BaseException) -> list[BaseException]:
    """``exc`` and the exceptions it was raised from or during, each once."""
    seen: list[BaseException] = []
    cause: BaseException | None = exc
    while cause is not None and all(cause is not e for e in seen):
        seen.append(cause)
        cause = cause.__cause__ or cause.__context__
    return seen


def _output_of(args: argparse.Namespace | None) -> Path | None:
    """Where the command writes: ``--out DIR`` or ``-o FILE`` (``None``: not said)."""
    for name in ("out", "output"):
        value = getattr(args, name, None)
        if value:
            return Path(value)
    return None


def _no_space_line(exc: BaseException, args: argparse.Namespace | None) -> str | None:
    """The one line for a command that a full disk stopped, or ``None`` if none did.

    A full disk surfaces as whatever failed first: an OSError without a file name (a
    write), SQLite's "database or disk is full", a library's own error around either;
    when the exception does not say, the file system of the command's output does.
    """
    said = any(
        (isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT))
        or (isinstance(e, sqlite3.Error) and "disk is full" in str(e))
        for e in _chain(exc)
    )
    out = _output_of(args)
    if not said:
        folder = out if out is not None and out.is_dir() else out.parent if out else None
        if folder is None or not disk_full(folder):
            return None
    where = f"{'--out' if getattr(args, 'out', None) else '-o'} {out}" if out else "the output"
    line = f"{where}: no space left on the device; what was written before is kept"
    if getattr(args, "command", None) in ("batch", "tune", "stress"):
        return line + " (make room, then complete it: the same command plus --resume)"
    return line + " (make room, then run the command again)"


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a Ctrl-C is what raised ``exc``: a library that wraps the KeyboardInterrupt
    (an extension module's import turns it into ImportError) leaves it in the chain."""
    return any(isinstance(e, KeyboardInterrupt) for e in _chain(exc))


def _internal_error(prefix: str, exc: BaseException, argv: Sequence[str]) -> int:
    """One line naming the exception and the file that holds its traceback: exit code 3."""
    path = save_traceback(exc, argv)
    where = f"traceback in {path}" if path else "the traceback could not be saved"
    text = one_line(str(exc), 200)
    print(
        f"{prefix}: internal error: {type(exc).__name__}"
        f"{': ' + text if text else ''} ({where}; please report it)",
        file=sys.stderr,
    )
    return EXIT_INTERNAL
