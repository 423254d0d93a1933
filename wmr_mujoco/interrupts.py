"""Ctrl-C (and SIGTERM, SIGHUP) taken at a safe point instead of wherever it lands.

A signal the process was started ignoring stays ignored (:func:`ignored`): ``nohup wmr
run ...`` survives the hang-up, a script's background job the terminal's Ctrl-C.

Python raises ``KeyboardInterrupt`` between any two bytecodes, and much of numba's
machinery around a compiled call is Python (argument typing, cache loading, boxing the
NamedTuples the step loop returns): an interrupt raised in there leaves numba's state half
updated, and the process crashes later. While a run steps, :func:`held_interrupts`
replaces the handlers of :data:`HELD` with one that only notes the signal; the step loop's
driver looks at the note between chunks and ends the run there, cleanly. Python runs signal
handlers in the main thread whichever thread the signal reached, so this holds with
other threads running (the progress bar's monitor, a Dask client).

The children the package forks (a batch's pool workers, the plotter) leave those signals to
their parent: :func:`forking` around the fork, :func:`child_signals` as the child's first
act, in the start method of :func:`mp_context`.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.context
import os
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

HELD = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""The signals that end a run cleanly (the CLI turns SIGTERM and SIGHUP into Ctrl-C)."""


_held: list[list[int]] = []
"""The signals noted by the :func:`held_interrupts` blocks open now (innermost last)."""

_stopping = [False]
"""Whether a :data:`HELD` signal has been taken (noted in a :func:`held_interrupts` block,
or raised by :func:`stop_on_first`): the process is stopping, and :func:`stop_on_first`
drops the ones that follow."""


def ignored(signum: int) -> bool:
    """Whether this process ignores ``signum`` (``SIG_IGN``): inherited (``nohup`` ignores
    SIGHUP, a shell starts a script's background job ignoring SIGINT) or set for a child
    (:func:`child_signals`). Nothing here replaces an ignored signal's disposition: the
    user asked for the process to survive it."""
    return signal.getsignal(signum) == signal.SIG_IGN


def stop_on_first(signum: int, frame: Any) -> None:
    """A process's handler for :data:`HELD` (``wmr`` installs it): the first signal raises
    ``KeyboardInterrupt``; once the process is stopping, later ones are dropped.

    A key held down sends Ctrl-C every few milliseconds. Python's own handler raises
    ``KeyboardInterrupt`` for each, wherever it lands: in the cleanup that a first one
    started, or in a finaliser (``__del__``, a weakref callback), where Python prints
    "Exception ignored" and a traceback. One request to stop is enough.
    """
    if _stopping[0]:
        return
    _stopping[0] = True
    raise KeyboardInterrupt


def begin_process() -> None:
    """Start a process's command: no signal taken yet (for :func:`stop_on_first`)."""
    _stopping[0] = False


def pass_on(signum: int) -> None:
    """Deliver ``signum``, noted by a :func:`held_interrupts` block that did not act on it,
    to the handler installed now (the caller's): it has not been taken after all."""
    _stopping[0] = False
    signal.raise_signal(signum)


@contextmanager
def held_interrupts() -> Iterator[Callable[[], int | None]]:
    """Note :data:`HELD` signals inside the block instead of acting on them.

    Yields a function that returns the first signal noted so far (``None`` if none). The
    previous handlers are restored on exit; the noted signals are not delivered again:
    the caller acted on them. Blocks nest: an inner block shares the outer block's notes, so
    a Ctrl-C noted while a run was being set up stops the run as soon as it can start.
    Outside the main thread (where Python delivers no signals) nothing is changed and the
    function always returns ``None``.
    """
    if threading.current_thread() is not threading.main_thread():
        yield lambda: None
        return
    if _held:
        outer = _held[-1]
        yield lambda: outer[0] if outer else None
        return
    noted: list[int] = []

    def note(signum: int, frame: Any) -> None:
        _stopping[0] = True
        noted.append(signum)

    previous = {s: signal.signal(s, note) for s in HELD if not ignored(s)}
    _held.append(noted)
    try:
        yield lambda: noted[0] if noted else None
    finally:
        _held.pop()
        for s, handler in previous.items():
            signal.signal(s, handler)


def noted() -> bool:
    """Whether the :func:`held_interrupts` block open now has noted a signal (from any
    thread: the interpreted step loop asks it every step, so that a slow Python
    controller's run stops within a step of Ctrl-C)."""
    return bool(_held and _held[-1])


@contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Hold :data:`HELD` signals arriving inside the block and deliver the first one after
    it, to whatever handler was installed before (``KeyboardInterrupt`` for Ctrl-C).

    For blocks that must not be cut in the middle but that nobody polls: finalising a log
    file, sending a block of rows to the log writer, importing MuJoCo's bindings (a
    ``KeyboardInterrupt`` inside a pybind11 module's initialisation becomes an
    ``ImportError``, and CPython 3.11 then ends the process by SIGINT even after the
    interrupt was handled). Inside a :func:`held_interrupts` block the signal is noted
    there instead, as any other. Outside the main thread it changes nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = {
        s: signal.signal(s, lambda signum, frame: pending.append(signum))
        for s in HELD
        if not ignored(s)
    }
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    for signum in pending[:1]:
        signal.raise_signal(signum)


# --------------------------------------------------------------------------- children
def usable_cpus() -> int:
    """The CPUs this process may run on (how many children to fork at the most)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def mp_context() -> multiprocessing.context.ForkContext | multiprocessing.context.SpawnContext:
    """``fork`` on Linux (children inherit this process's imports and compiled code),
    ``spawn`` elsewhere (where fork is unsafe or missing)."""
    if sys.platform.startswith("linux"):
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


#: Signals a forked child must not act on before it has set its own handlers.
_CHILD_SIGNALS = frozenset(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


@contextmanager
def forking() -> Iterator[None]:
    """Around a call that may fork a child of this module (:func:`child_signals` is its
    first act).

    Until then the child would act on Ctrl-C and SIGTERM with this process's handlers (a
    traceback of a KeyboardInterrupt), so the signals are blocked meanwhile: the child
    inherits the blocked mask, this process receives anything pending on exit. And
    Python >= 3.12 warns when a process with several OS threads forks: ours are the idle
    pools of native libraries (OpenBLAS), which handle fork themselves; no Python thread
    of ours runs then.
    """
    block = hasattr(signal, "pthread_sigmask")
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _CHILD_SIGNALS) if block else None
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", r".*multi-threaded.*fork", DeprecationWarning)
            yield
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def child_signals() -> None:
    """In a child (pool worker, plotter): Ctrl-C and a closed terminal are the main
    process's business (it stops its children); SIGTERM ends the child at once (a forked
    child would otherwise inherit the CLI's handler, which turns it into a
    KeyboardInterrupt). Then the signals :func:`forking` blocked are let through."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _CHILD_SIGNALS)
