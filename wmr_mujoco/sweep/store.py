"""``results.sqlite``: the source of truth of a batch, one transaction per finished run.

Two tables: ``batch`` (key/value: the batch definition, the varied keys, when and by which
version it was created) and ``runs`` (one row per finished run: ``run_id``, plan index,
seed, ``status``, ``error``, attempts, finish time, a column per varied key, named by the
key, and the run's summary metrics flattened to columns, :data:`METRIC_COLUMNS`).

Only the main process writes, in WAL mode with full sync, each finished run in its own
``BEGIN IMMEDIATE`` ... ``COMMIT``: a Ctrl-C, a SIGKILL or a power cut of the main process
keeps every run committed before it, and never half a row.

One writer per folder: a store opened with ``hold=True`` (as :func:`~wmr_mujoco.sweep.run_batch`
opens it) holds its folder (:class:`~wmr_mujoco.outputs.FolderLock`, an advisory ``flock``
that ends with the process), so a second batch (or ``--resume``) into the same folder is
refused naming the process that holds it; a caller that holds the folder itself (``wmr
tune``) opens the store without. :meth:`ResultStore.open` reads a
file read-only first and refuses, without writing a byte, anything that is not a store of
this format (:data:`STORE_FORMAT`): random bytes, an empty file, another program's SQLite
database, a store of an older or newer format.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

from wmr_mujoco import __version__
from wmr_mujoco.config import ScenarioError
from wmr_mujoco.outputs import FolderLock, made_whole
from wmr_mujoco.sim.summary import COLUMNS, column_value
from wmr_mujoco.sim.summary import flatten as flatten_summary
from wmr_mujoco.sweep.plan import RunPlan, canonical_json

#: The layout of ``results.sqlite`` (its ``batch`` row ``store_format``). Stores written
#: before that row existed hold this layout too and are read as format 1.
STORE_FORMAT = 1
#: The columns every format-1 ``runs`` table has (besides the varied keys and metrics).
RUN_COLUMNS = ("run_id", "idx", "seed", "status", "error", "attempts", "finished_utc")
_SQLITE_MAGIC = b"SQLite format 3\x00"

Status = Literal["ok", "diverged", "error"]
#: What a job reports: a status, or ``interrupted`` (Ctrl-C reached the run: not a result).
JobStatus = Literal["ok", "diverged", "error", "interrupted"]
#: The status of a recorded run; a job may also report ``interrupted``, which is not a result.
STATUSES: tuple[Status, ...] = ("ok", "diverged", "error")

#: Summary metrics (the run's ``summary.json``) flattened to columns, in CSV order
#: (:data:`wmr_mujoco.sim.summary.COLUMNS`): ``[right, left]`` lists become
#: ``_right``/``_left``, objects ``_<key>``.
METRIC_COLUMNS = COLUMNS
#: Columns of ``runs`` that describe the execution (attempts, clock), not the result.
EXECUTION_COLUMNS = ("idx", "attempts", "finished_utc")


@dataclass(frozen=True)
class RunResult:
    """What a job returns for one run.

    Attributes:
        status: ``ok``, ``diverged``, ``error`` (``error`` holds why) or ``interrupted``
            (the run was cut short by Ctrl-C: not a result, it is not recorded).
        summary: the run's summary (``summary.json`` of a single run); empty for errors.
        error: one line, ``ExceptionType: message``, for ``error``.
    """

    status: JobStatus
    summary: Mapping[str, Any] = field(default_factory=dict)
    error: str | None = None


def error_result(exc: BaseException | str) -> RunResult:
    """An ``error`` result whose text is ``ExceptionType: message`` (one line)."""
    if isinstance(exc, str):
        return RunResult("error", error=exc)
    text = str(exc).strip().replace("\n", " ")
    return RunResult("error", error=f"{type(exc).__name__}: {text}" if text else type(exc).__name__)


def _q(name: str) -> str:
    """A quoted SQL identifier (varied keys hold dots)."""
    return '"' + name.replace('"', '""') + '"'


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


class StoreError(ScenarioError):
    """A ``results.sqlite`` that is not a store this version can complete: the message
    names the file, what it holds and what was expected (exit code 2)."""


_EXPECTED = "expected the results.sqlite of a wmr batch"


def read_only(path: Path, expected: str) -> sqlite3.Connection:
    """A connection that reads the SQLite database ``path`` without writing a byte (not
    even SQLite's ``-shm``/``-wal`` files), or :class:`StoreError` naming the file and
    ``expected`` (what it should have been) when it is empty or not SQLite."""
    try:
        with path.open("rb") as f:
            head = f.read(100)
    except OSError as exc:
        raise StoreError(f"{path}: cannot read: {exc.strerror}; {expected}") from None
    if not head:
        raise StoreError(f"{path}: empty file; {expected}")
    if not head.startswith(_SQLITE_MAGIC):
        raise StoreError(f"{path}: not an SQLite database; {expected}")
    # Without a write-ahead log beside it the file is the whole database: read it as
    # immutable, so that SQLite creates no -shm file next to another program's database.
    wal = path.with_name(path.name + "-wal").exists()
    uri = f"{path.resolve().as_uri()}?mode=ro{'' if wal else '&immutable=1'}"
    try:
        return sqlite3.connect(uri, uri=True)
    except sqlite3.Error as exc:
        raise StoreError(f"{path}: cannot open: {exc}; {expected}") from None


def inspect_store(path: Path) -> dict[str, Any]:
    """Read ``path`` without writing a byte (:func:`read_only`) and return its ``batch``
    table (key -> decoded value); :class:`StoreError` unless it is a store of
    :data:`STORE_FORMAT` with a batch definition."""
    conn = read_only(path, _EXPECTED)
    try:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not {"batch", "runs"} <= tables:
            held = ", ".join(sorted(tables)[:5]) or "no tables"
            raise StoreError(
                f"{path}: another program's SQLite database ({held}), no wmr batch in it; "
                f"{_EXPECTED}"
            )
        meta: dict[str, Any] = {}
        for key, value in conn.execute("SELECT key, value FROM batch"):
            try:
                meta[str(key)] = json.loads(value)
            except (TypeError, ValueError):
                meta[str(key)] = value
        columns = {r[1] for r in conn.execute("PRAGMA table_info(runs)")}
    except sqlite3.Error as exc:
        raise StoreError(f"{path}: unreadable SQLite database ({exc}); {_EXPECTED}") from None
    finally:
        conn.close()
    fmt = meta.get("store_format", STORE_FORMAT)
    if fmt != STORE_FORMAT:
        by = meta.get("wmr_mujoco_version", "an unknown version")
        age = "newer" if isinstance(fmt, int) and fmt > STORE_FORMAT else "older"
        raise StoreError(
            f"{path}: a wmr batch store of format {fmt!r} (written by wmr-mujoco {by}), "
            f"{age} than this version ({__version__}) reads; expected format {STORE_FORMAT}"
        )
    if missing := [c for c in RUN_COLUMNS if c not in columns]:
        raise StoreError(
            f"{path}: its runs table lacks {', '.join(missing)}, not a wmr batch store; {_EXPECTED}"
        )
    if not isinstance(meta.get("definition"), dict) or not isinstance(meta.get("varied"), list):
        raise StoreError(f"{path}: a wmr batch store without its definition; {_EXPECTED}")
    return meta


class ResultStore:
    """``results.sqlite`` of one batch (module docstring); a context manager that closes it.

    Create it with :meth:`create` or open an existing one with :meth:`open`; with
    ``hold=True`` either holds the store's folder for this process until :meth:`close`.
    """

    def __init__(
        self, path: Path, conn: sqlite3.Connection, *, lock: FolderLock | None = None
    ) -> None:
        self.path = path
        self._conn = conn
        self._lock = lock
        self._columns = {row[1] for row in conn.execute("PRAGMA table_info(runs)")}

    @staticmethod
    def _hold(path: Path, hold: bool) -> FolderLock | None:
        """The store's folder, held for this process (``OutputError`` naming the holder);
        ``None`` unless ``hold``. (A second lock of a folder this process holds already
        would be refused: a flock belongs to an open file, not to the process.)"""
        return FolderLock(path.parent).acquire() if hold else None

    @staticmethod
    def _connect(path: Path) -> sqlite3.Connection:
        conn = sqlite3.connect(path, isolation_level=None)  # explicit transactions below
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=FULL")
        return conn

    @classmethod
    def create(
        cls,
        path: Path,
        definition: Mapping[str, Any],
        varied: Sequence[str],
        *,
        hold: bool = False,
    ) -> ResultStore:
        """A new store for the batch ``definition`` varying the keys ``varied``; ``hold``:
        hold its folder until :meth:`close`.

        Raises:
            OutputError: ``hold`` and another process holds the folder.
            StoreError: ``path`` exists already.
        """
        lock = cls._hold(path, hold)
        try:
            if path.exists():
                raise StoreError(f"{path}: exists already (open it to complete that batch)")
            # Made whole under another name, then renamed: a Ctrl-C or a kill in between
            # leaves no store rather than an empty file that --resume cannot open and a
            # new batch will not overwrite.
            with made_whole(path) as new:
                conn = cls._connect(new)
                try:
                    cls._create_tables(conn, definition, varied)
                finally:
                    conn.close()  # the last connection: SQLite folds its WAL into the file
            conn = cls._connect(path)
        except BaseException:
            if lock is not None:
                lock.release()
            raise
        return cls(path, conn, lock=lock)

    @staticmethod
    def _create_tables(
        conn: sqlite3.Connection, definition: Mapping[str, Any], varied: Sequence[str]
    ) -> None:
        cols = ", ".join(_q(c) for c in (*varied, *METRIC_COLUMNS))
        with _transaction(conn):
            conn.execute("CREATE TABLE batch (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            conn.execute(
                "CREATE TABLE runs (run_id TEXT PRIMARY KEY, idx INTEGER NOT NULL, "
                "seed INTEGER NOT NULL, status TEXT NOT NULL CHECK (status IN "
                "('ok', 'diverged', 'error')), error TEXT, attempts INTEGER NOT NULL, "
                f"finished_utc TEXT NOT NULL, {cols})"
            )
            conn.executemany(
                "INSERT INTO batch VALUES (?, ?)",
                [
                    ("definition", canonical_json(dict(definition))),
                    ("varied", json.dumps(list(varied))),
                    ("created_utc", _now()),
                    ("wmr_mujoco_version", __version__),
                    ("store_format", json.dumps(STORE_FORMAT)),
                ],
            )

    @classmethod
    def open(cls, path: Path, *, hold: bool = False) -> ResultStore:
        """An existing store (``--resume``), checked read-only first (:func:`inspect_store`);
        ``hold``: hold its folder until :meth:`close`.

        Raises:
            OutputError: ``hold`` and another process holds the folder.
            StoreError: ``path`` is not a store of this format; nothing was written.
        """
        lock = cls._hold(path, hold)
        try:
            inspect_store(path)
            conn = cls._connect(path)
        except BaseException:
            if lock is not None:
                lock.release()
            raise
        return cls(path, conn, lock=lock)

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def _meta(self, key: str) -> Any:
        row = self._conn.execute("SELECT value FROM batch WHERE key = ?", (key,)).fetchone()
        return json.loads(row[0]) if row else None

    @property
    def definition(self) -> dict[str, object]:
        """The definition it was created for (:func:`~wmr_mujoco.sweep.plan.definition_of`)."""
        return dict(self._meta("definition") or {})

    @property
    def varied(self) -> list[str]:
        """The varied keys, in ``--vary`` order."""
        return list(self._meta("varied") or [])

    def recorded(self) -> dict[int, str]:
        """``{plan index: run id}`` of every recorded run."""
        return {int(i): str(rid) for i, rid in self._conn.execute("SELECT idx, run_id FROM runs")}

    def record(self, plan: RunPlan, result: RunResult, attempts: int) -> dict[str, Any]:
        """Insert one finished run (one transaction) and return the row as stored.

        A run that a controller plugin's failure ended (its summary's ``plugin_failure``)
        did not diverge: it is recorded as ``error``, with that line as its ``error`` and the
        metrics of the steps it ran.
        """
        if result.status not in STATUSES:
            raise ValueError(f"run {plan.run_id}: {result.status!r} is not a result")
        status, error = result.status, result.error
        if failure := result.summary.get("plugin_failure"):
            status, error = "error", str(failure)
        row: dict[str, Any] = {
            "run_id": plan.run_id,
            "idx": plan.index,
            "seed": plan.seed,
            "status": status,
            "error": error,
            "attempts": attempts,
            "finished_utc": _now(),
            **{k: column_value(v) for k, v in plan.overrides.items()},
            **flatten_summary(result.summary),
        }
        with _transaction(self._conn):
            for col in row:
                if col not in self._columns:  # a metric added to the summary after creation
                    self._conn.execute(f"ALTER TABLE runs ADD COLUMN {_q(col)}")
                    self._columns.add(col)
            names = ", ".join(_q(c) for c in row)
            marks = ", ".join("?" for _ in row)
            self._conn.execute(f"INSERT INTO runs ({names}) VALUES ({marks})", list(row.values()))
        return row

    def rows(self) -> list[dict[str, Any]]:
        """Every recorded run, in plan order."""
        cur = self._conn.execute("SELECT * FROM runs ORDER BY idx")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r, strict=True)) for r in cur]

    def close(self) -> None:
        """Close the database and let the folder go (the folder last: no one else writes
        the database while this process still might)."""
        try:
            self._conn.close()
        finally:
            if self._lock is not None:
                self._lock.release()


@contextmanager
def _transaction(conn: sqlite3.Connection) -> Iterator[None]:
    """``BEGIN IMMEDIATE`` ... ``COMMIT``; ``ROLLBACK`` on any exception, Ctrl-C included."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")
