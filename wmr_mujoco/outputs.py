"""Output folders and files: checked before any work starts, one writer per folder, atomic JSON.

Every command that writes checks its output first (:func:`prepare_dir`, :func:`prepare_file`)
so that a folder that is a file, a read-only mount, ``/proc``, a name over 255 bytes or a
missing permission is one line naming the path (:class:`OutputError`), before a model is
built. A run or batch folder is held by one process at a time (:class:`FolderLock`, an
advisory ``flock`` on the folder itself, so it leaves no file behind): a second process into
the same folder is refused naming the holder. :func:`write_json` never leaves half a file.
"""

from __future__ import annotations

import codecs
import contextlib
import errno
import fcntl
import json
import math
import os
import shutil
import stat
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

RUN_OUTPUTS = ("run.mcap", "summary.json", "plots", "compare")
"""What a run leaves in its folder (and what ``wmr compare`` adds next to the log):
``--force`` removes these before a new run, so that a log and a summary in one folder are
always of the same run."""


class OutputError(Exception):
    """An output that cannot be written: the message names the path and why (exit code 2)."""


def why(exc: OSError) -> str:
    """What an OSError means for a file the user named, in words."""
    if exc.errno == errno.ENAMETOOLONG:
        return "a file name is too long (at most 255 bytes per name)"
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "no space left on the device"
    if exc.errno == errno.EROFS:
        return "read-only file system"
    return exc.strerror or str(exc)


def _probe(folder: Path, label: str) -> None:
    """Create and remove a small file in ``folder``: the one test that covers permissions,
    read-only mounts, pseudo file systems and full disks alike."""
    probe = folder / f".wmr-probe-{os.getpid()}"
    try:
        with probe.open("wb") as f:
            f.write(b"wmr")
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        with contextlib.suppress(OSError):
            probe.unlink()
        raise OutputError(f"{label}: cannot write there: {why(exc)}") from None
    probe.unlink()


def special_kind(path: str | os.PathLike[str]) -> str | None:
    """What ``path`` is when it is neither a regular file nor a folder (``a FIFO (named
    pipe)``, ``a character device``...), following links; ``None`` otherwise (missing too).
    Such a file is never opened: a FIFO blocks its opener until someone writes or reads
    the other end, a device can stream for ever."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    for test, what in (
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return what
    return None


def prepare_dir(
    path: str | os.PathLike[str], *, what: str = "--out", label: str | None = None
) -> Path:
    """Create the folder ``path`` (and its parents) and check that files can be written in it.

    Raises:
        OutputError: starting with ``label`` (default: ``what`` and the folder).
    """
    folder = Path(path)
    label = label or f"{what} {folder}"
    try:
        if folder.exists() and not folder.is_dir():
            kind = special_kind(folder) or "a file"
            raise OutputError(f"{label}: is {kind}, not a folder")
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:  # a parent is a file
        raise OutputError(f"{label}: a parent of the folder is a file") from None
    except OSError as exc:
        raise OutputError(f"{label}: cannot create the folder: {why(exc)}") from None
    _probe(folder, label)
    return folder


def prepare_file(path: str | os.PathLike[str], *, what: str = "-o") -> Path:
    """Check that the file ``path`` can be written (its folder is created if missing).

    Raises:
        OutputError: ``path`` is a folder, its folder cannot be created or written, or an
            existing file there cannot be replaced.
    """
    file = Path(path)
    try:
        if len(os.fsencode(file.name)) > 255:
            raise OutputError(f"{what} {file}: {why(OSError(errno.ENAMETOOLONG, ''))}")
        if file.is_dir():
            raise OutputError(f"{what} {file}: is a folder; give a file name")
        if (kind := special_kind(file)) is not None:
            raise OutputError(f"{what} {file}: is {kind}, not a regular file; give a file name")
        exists = file.exists()
    except OSError as exc:
        raise OutputError(f"{what} {file}: {why(exc)}") from None
    prepare_dir(file.parent, label=f"{what} {file} (in {file.parent}/)")
    if exists and not os.access(file, os.W_OK):
        raise OutputError(f"{what} {file}: the existing file is not writable")
    return file


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically (a crash or a full disk never leaves half a file), NaN as null.

    Raises:
        OutputError: the file cannot be written (the previous file, if any, is kept).
    """
    write_text(path, json.dumps(_nan_to_none(data), indent=2, allow_nan=False) + "\n")


def _bytes_shown(exc: UnicodeError) -> tuple[str, int]:
    """The error handler ``wmr-bytes``: a byte of a file name that is not UTF-8 (Python's
    ``surrogateescape``) written as ``\\xNN``, any other unencodable character escaped."""
    if not isinstance(exc, UnicodeEncodeError):
        raise exc
    bad = exc.object[exc.start : exc.end]
    shown = "".join(
        f"\\x{ord(c) - 0xDC00:02x}" if "\udc80" <= c <= "\udcff" else f"\\u{ord(c):04x}"
        for c in bad
    )
    return shown, exc.end


codecs.register_error("wmr-bytes", _bytes_shown)


@contextlib.contextmanager
def text_file(path: Path, *, newline: str | None = None) -> Iterator[Any]:
    """A UTF-8 text file to write ``path`` with, made under a dot-name and renamed into
    place when the block ends well (removed otherwise): a crash, a Ctrl-C or a full disk
    never leaves half a file. A file name of any bytes in the text (a report names its
    folder) is written as ``\\xNN``.

    Raises:
        OutputError: the file cannot be written (the previous file, if any, is kept).
    """
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with tmp.open("w", encoding="utf-8", errors="wmr-bytes", newline=newline) as f:
            yield f
        tmp.replace(path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {why(exc)}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def write_text(path: Path, text: str) -> Path:
    """Write a text file atomically (:func:`text_file`); ``path``."""
    with text_file(path) as f:
        f.write(text)
    return path


def save_figure(fig: Any, path: Path, **options: Any) -> Path:
    """``fig.savefig`` as a PNG made under a dot-name and renamed into place, so that a
    full disk or a Ctrl-C never leaves half an image; ``path``.

    Raises:
        OutputError: the file cannot be written (the previous file, if any, is kept).
    """
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        fig.savefig(tmp, format="png", **options)
        tmp.replace(path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OutputError(f"{path}: cannot write: {why(exc)}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


@contextlib.contextmanager
def made_whole(path: Path) -> Iterator[Path]:
    """The path to make a new file ``path`` at: a dot-name beside it, renamed into place
    when the block ends well, so that a Ctrl-C, a kill or an error meanwhile leaves no
    half-made ``path`` (which a resume would refuse and a new run would not overwrite).
    The dot-name and SQLite's files beside it are removed either way; close the file in
    the block (SQLite names its journal after the path it opened)."""
    new = path.with_name(f".{path.name}.{os.getpid()}.new")
    try:
        yield new
        os.replace(new, path)
    finally:
        for leftover in (new, *(Path(f"{new}-{s}") for s in ("journal", "wal", "shm"))):
            leftover.unlink(missing_ok=True)


def exists(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` exists; ``False`` for a name the system refuses (too long), which
    the checks of :func:`prepare_dir` and :func:`prepare_file` then name."""
    try:
        return Path(path).exists()
    except (OSError, ValueError):
        return False


@contextlib.contextmanager
def removed_if_empty(folder: Path, created: bool) -> Iterator[None]:
    """A block that writes into ``folder``: should it raise, a folder it ``created`` that
    is still empty is removed again, so that a refused run leaves nothing behind."""
    try:
        yield
    except BaseException:
        if created:
            with contextlib.suppress(OSError):
                if folder.is_dir() and not any(folder.iterdir()):
                    folder.rmdir()
        raise


def _nan_to_none(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_nan_to_none(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def default_out_dir(name: str, plant: str, root: str | Path = "runs") -> Path:
    """``runs/<scenario>-<plant>-NNN``: a new folder that never overwrites an earlier run.

    Raises:
        OutputError: ``root`` cannot be created or written.
    """
    root = prepare_dir(root, what="output folder")
    i = 1
    while True:
        candidate = root / f"{name}-{plant}-{i:03d}"
        try:
            candidate.mkdir()
        except FileExistsError:
            i += 1
            continue
        except OSError as exc:
            raise OutputError(f"{candidate}: cannot create the folder: {why(exc)}") from None
        return candidate


def disk_full(folder: Path, *, margin: int = 256 * 1024) -> bool:
    """Whether the file system of ``folder`` has less than ``margin`` bytes left for us."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < margin


def clear_run_outputs(folder: Path) -> list[Path]:
    """Remove what an earlier run left in ``folder`` (:data:`RUN_OUTPUTS`); the removed paths.

    Other files are left alone.
    """
    removed = []
    for name in RUN_OUTPUTS:
        p = folder / name
        try:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            elif p.exists() or p.is_symlink():
                p.unlink()
            else:
                continue
        except OSError as exc:
            raise OutputError(f"--force: cannot remove {p}: {why(exc)}") from None
        removed.append(p)
    return removed


def _command(cmdline: bytes) -> str:
    """A process's command line (``/proc/PID/cmdline``) as a user typed it: ``wmr run ...``."""
    words = [w.decode(errors="replace") for w in cmdline.split(b"\0") if w]
    for i, w in enumerate(words):
        if Path(w).name == "wmr":
            words = ["wmr", *words[i + 1 :]]
            break
        if w == "-m" and words[i + 1 : i + 2] == ["wmr_mujoco.cli"]:
            words = ["wmr", *words[i + 2 :]]
            break
    return " ".join(words)[:160]


def _holder(folder: Path) -> str:
    """Who holds the ``flock`` on ``folder``: ``process PID (COMMAND)``, from /proc/locks."""
    try:
        st = folder.stat()
        dev = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
        for line in Path("/proc/locks").read_text().splitlines():
            fields = line.split()
            if len(fields) > 5 and fields[1] == "FLOCK" and fields[5] == dev:
                pid = fields[4]
                raw = Path(f"/proc/{pid}/cmdline").read_bytes()
                return f"process {pid} ({_command(raw)})"
    except OSError:
        pass
    return "another process"


class FolderLock:
    """Hold ``folder`` for this process: an exclusive, non-blocking ``flock`` on the folder.

    The lock ends with the process (or :meth:`release`), however it ends: a killed run never
    leaves a stale lock. Nothing is written into the folder.

    Raises (on entry):
        OutputError: another process holds the folder; the message names it.
    """

    def __init__(self, folder: Path, *, what: str = "--out") -> None:
        self.folder = Path(folder)
        self.what = what
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        fd = os.open(self.folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputError(
                f"{self.what} {self.folder}: in use by {_holder(self.folder)}; one process at "
                "a time writes a folder (wait for it, or choose another folder)"
            ) from None
        except OSError:
            os.close(fd)
            raise
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the last descriptor releases the flock
            self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> FolderLock:
        return self if self.held else self.acquire()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()


def open_run_dir(path: str | os.PathLike[str], *, force: bool, what: str = "--out") -> FolderLock:
    """Create ``path``, lock it, check it can be written and is empty (``force``: clear the
    previous run's outputs instead). The caller holds the returned lock while it writes.

    Raises:
        OutputError: naming the folder: cannot be written, in use, or not empty.
    """
    folder = prepare_dir(path, what=what)
    lock = FolderLock(folder, what=what).acquire()
    try:
        _probe(folder, f"{what} {folder}")  # again, now that no one else writes here
        if force:
            clear_run_outputs(folder)
        elif any(folder.iterdir()):
            raise OutputError(
                f"{what} {folder}: folder exists and is not empty (use --force to replace "
                "the run in it, or a new folder)"
            )
    except BaseException:
        lock.release()
        raise
    return lock
