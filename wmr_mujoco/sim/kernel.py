"""The step loop compiled: numba, applied to the very functions the Python path runs.

:func:`compiled` compiles a pure function of the package (the step loop
:func:`~wmr_mujoco.sim.loop.run_steps`, the reference sampler, analysis helpers) together
with every package function it calls, found by walking their code: each is registered
with numba (``register_jitable``) and inlined as it is, so the compiled loop computes what
the Python loop computes (``tests/unit/test_step_loop.py`` compares them bit for bit).

The loop's seams are ``functools.singledispatch`` functions (the plant's calls, the
encoders, the motors, the controller's ``control_step``, the torque laws...): each gets a
numba overload here that picks, at compile time, the implementation registered for the
type of its first argument. numba thus specialises the loop for the plant, sensor, motors
and controller it is called with, and the dispatch costs nothing at run time.

numba caches compiled code on disk, but it notices only edits of the compiled function's
own file; the cache folder of each entry point is therefore named after a hash of the
source of everything it inlines (functions, NamedTuple and IntEnum classes, constants)
and of the library versions, and nothing else: editing a help text recompiles nothing.
The root is ``WMR_NUMBA_CACHE``, else ``$XDG_CACHE_HOME/wmr-mujoco`` or
``~/.cache/wmr-mujoco``. The first run on a machine compiles for several seconds; later
runs load the cache in a fraction of a second.
"""

from __future__ import annotations

import ctypes
import enum
import functools
import glob
import hashlib
import inspect
import os
import types
from collections.abc import Callable, Iterator
from typing import Any

import mujoco
import numpy as np

from wmr_mujoco import interrupts
from wmr_mujoco.reference import reference_block
from wmr_mujoco.sim import loop

PACKAGE = "wmr_mujoco"


def available() -> str | None:
    """``None`` if the compiled loop can run here, else why not."""
    try:
        import numba  # noqa: F401
    except ImportError as exc:
        return f"numba is not importable ({exc})"
    return None


LOAD_STEPS = 6000
"""What loading the compiled code costs in a process that has not yet, in control steps of
the interpreted loop: importing numba and loading the step loop and the samplers from its
cache took 0.7-1.0 s on the project's machine (a one-step run, compiled against
interpreted, in a fresh process), and an interpreted step costs about 120 us more than a
compiled one (``scripts/bench.py``, (b0) against (b)): 6000-8000 steps. Below that a run is
cheaper interpreted, with the same numbers (the compiled code is the Python code,
``tests/unit/test_step_loop.py``)."""

_interpreted = [0]
"""Control steps this process ran interpreted because loading was not worth it yet."""

_dispatchers: list[Any] = []
"""The compiled entry points made so far (:func:`compiled`)."""


def loaded() -> bool:
    """Whether this process has loaded (or compiled) any compiled code already."""
    return any(d.overloads for d in _dispatchers)


def worth_loading(steps: int) -> bool:
    """Whether a run of ``steps`` control steps should use the compiled code: where it is
    :func:`available`, once loaded, and before that once the steps this process ran
    interpreted, with these, reach :data:`LOAD_STEPS` (a short run, or a handful of them,
    never pays for the load; a long sweep pays it at most once, and early)."""
    if not loaded() and _interpreted[0] + steps < LOAD_STEPS:
        return False
    return available() is None


def ran_interpreted(steps: int) -> None:
    """Count ``steps`` run interpreted because :func:`worth_loading` said so."""
    _interpreted[0] += steps


def _ours(obj: Any, modules: frozenset[str]) -> bool:
    module = getattr(obj, "__module__", None) or ""
    return module.split(".")[0] == PACKAGE or module in modules


def _names(code: types.CodeType) -> Iterator[str]:
    yield from code.co_names
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _names(const)


def is_seam(fn: Any) -> bool:
    """Whether ``fn`` is a ``functools.singledispatch`` function (a seam of the loop)."""
    return callable(getattr(fn, "dispatch", None)) and hasattr(fn, "registry")


def _key(fn: Any) -> str:
    # Implementations registered on a seam often share the name ``_``: the line tells them apart.
    # A seam shares its name with its default implementation: the key tells them apart.
    if is_seam(fn):
        return f"{fn.__module__}.{fn.__qualname__} (seam)"
    code = fn.__code__
    line = f":{code.co_firstlineno}" if fn.__name__ == "_" else ""
    return f"{fn.__module__}.{fn.__qualname__}{line}"


def reachable(*roots: Callable[..., Any], modules: frozenset[str] = frozenset()) -> dict[str, Any]:
    """Every object of the package (and of ``modules``, a plugin's) the compiled ``roots``
    use, by qualified name: functions (called by name from their module's globals,
    transitively), every implementation of a seam they call, the NamedTuple and IntEnum
    classes they construct or compare with, and module-level constants."""
    found: dict[str, Any] = {}
    todo = list(roots)
    while todo:
        fn = todo.pop()
        key = _key(fn)
        if key in found:
            continue
        found[key] = fn
        if is_seam(fn):
            todo.extend(f for f in fn.registry.values() if _ours(f, modules))  # type: ignore[attr-defined]
            continue
        for name in set(_names(fn.__code__)):
            obj = fn.__globals__.get(name)
            if obj is None:
                continue
            if isinstance(obj, types.FunctionType) and _ours(obj, modules):
                todo.append(obj)
            elif isinstance(obj, type) and _ours(obj, modules):
                found[f"{obj.__module__}.{obj.__qualname__}"] = obj
            elif isinstance(obj, types.ModuleType) and obj.__name__.startswith(PACKAGE):
                raise TypeError(
                    f"{key} uses the module {obj.__name__} by attribute; import the "
                    "functions it calls by name so that the compiled loop finds them"
                )
            elif isinstance(obj, (int, float, str, tuple)) and not isinstance(obj, bool):
                found[f"{fn.__module__}.{name}"] = obj
    return found


def fingerprint(objects: dict[str, Any]) -> str:
    """A hash of the source of ``objects`` (:func:`reachable`) and the library versions."""
    import numba

    h = hashlib.sha256(f"{numba.__version__} {mujoco.__version__} {np.__version__}".encode())
    # How the seams and borrowed values compile is part of what is compiled.
    h.update(inspect.getsource(_overload_seam).encode())
    h.update(inspect.getsource(_overload_borrowed).encode())
    h.update(inspect.getsource(_overload_noted).encode())
    for key in sorted(objects):
        obj = objects[key]
        if isinstance(obj, (types.FunctionType, type)):
            text = inspect.getsource(obj)
            if isinstance(obj, type) and issubclass(obj, enum.Enum):
                text += repr([(m.name, m.value) for m in obj])
        else:
            text = repr(obj)
        h.update(key.encode() + b"\0" + text.encode() + b"\0")
    return h.hexdigest()[:16]


def cache_root() -> str:
    """The root folder of the compiled-code caches."""
    return os.environ.get("WMR_NUMBA_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "wmr-mujoco"
    )


_REGISTERED: set[Callable[..., Any]] = set()


def _overload_seam(seam: Any) -> None:
    """A numba overload of ``seam`` that calls the implementation registered for the type
    of the first argument (a NamedTuple's class; ``object``'s for any other type)."""
    from numba.extending import overload

    params = list(inspect.signature(seam.registry[object]).parameters)
    args = ", ".join(params)
    # numba matches the parameters of the overload and of its implementation by name, so
    # both are written out with the seam's own parameter names.
    source = (
        f"def typing({args}):\n"
        f"    impl = pick({params[0]})\n"
        f"    def call({args}):\n"
        f"        return impl({args})\n"
        f"    return call\n"
    )

    def pick(numba_type: Any) -> Any:
        cls = getattr(numba_type, "instance_class", None)
        return seam.dispatch(cls if isinstance(cls, type) else object)

    namespace: dict[str, Any] = {"pick": pick}
    exec(source, namespace)
    overload(seam, inline="always")(namespace["typing"])


def _overload_borrowed() -> None:
    """:func:`~wmr_mujoco.sim.loop.borrowed` compiled: a copy of the value whose arrays,
    wherever they are in its tuples, have no owner (a null meminfo), so that numba does not
    count references to them; the memory stays alive with the value it was taken from."""
    from numba.core import cgutils
    from numba.core import types as nbtypes
    from numba.extending import intrinsic, overload

    def strip(context: Any, builder: Any, ty: Any, val: Any) -> Any:
        if isinstance(ty, nbtypes.Array):
            ary = context.make_array(ty)(context, builder, value=val)
            ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
            ary.parent = cgutils.get_null_value(ary.parent.type)
            return ary._getvalue()
        if isinstance(ty, nbtypes.BaseTuple):
            for i, item in enumerate(ty.types):  # type: ignore[attr-defined]
                part = strip(context, builder, item, builder.extract_value(val, i))
                val = builder.insert_value(val, part, i)
        return val

    @intrinsic
    def unowned(typingctx: Any, value: Any) -> Any:
        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            return strip(context, builder, sig.args[0], args[0])

        return value(value), codegen

    @overload(loop.borrowed, inline="always")
    def typing(value: Any) -> Any:
        def impl(value: Any) -> Any:
            return unowned(value)  # type: ignore[call-arg]

        return impl


def _overload_noted() -> None:
    """:func:`~wmr_mujoco.interrupts.noted` compiled: never (a compiled chunk is over within
    milliseconds; its driver looks for Ctrl-C between chunks)."""
    from numba.extending import overload

    @overload(interrupts.noted, inline="always")
    def typing() -> Any:
        return lambda: False


def _register(objects: dict[str, Any]) -> None:
    from numba.extending import register_jitable

    if loop.borrowed not in _REGISTERED:
        _REGISTERED.update((loop.borrowed, interrupts.noted))
        _overload_borrowed()
        _overload_noted()

    for obj in objects.values():
        if not isinstance(obj, types.FunctionType) or obj in _REGISTERED:
            continue
        _REGISTERED.add(obj)
        if is_seam(obj):
            _overload_seam(obj)
        else:
            register_jitable(obj)


@functools.cache
def compiled(fn: Callable[..., Any], modules: frozenset[str] = frozenset()) -> Any:
    """``fn`` compiled by numba with everything it calls (module docstring), cached on disk.

    ``modules``: the modules of a plugin whose functions the compiled code may call too
    (a compiled controller's step function); they get a cache of their own.
    """
    import numba

    objects = reachable(fn, modules=modules)
    _register(objects)
    folder = os.path.join(cache_root(), f"{fn.__name__}-{fingerprint(objects)}")
    numba.config.CACHE_DIR = folder  # type: ignore[attr-defined]
    dispatcher = numba.njit(cache=True, nogil=True)(fn)
    _dispatchers.append(dispatcher)
    return dispatcher


def specialised(dispatcher: Any, *args: Any) -> Callable[..., Any]:
    """The compiled entry point of ``dispatcher`` for the types of ``args``.

    Calling it skips numba's per-call typing of the arguments, which for the step loop's
    nested NamedTuples costs milliseconds a call; the caller passes arguments of the same
    types on every call (the chunks of one run).
    """
    signature = tuple(dispatcher.typeof_pyval(a) for a in args)
    return dispatcher.compile(signature)


def fast(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` compiled (:func:`compiled`) where numba is importable, else ``fn`` itself:
    for pure helpers whose Python form is correct but slow (analysis loops)."""
    return fn if available() is not None else compiled(fn)


@functools.cache
def mj_step_function() -> Any:
    """MuJoCo's C ``mj_step(const mjModel*, mjData*)`` as a numba first-class function.

    It is passed to the compiled loop as an argument (numba's wrapper address protocol),
    not baked in as a constant: the library's address differs from process to process, and
    the loop is cached on disk. Pointers are passed as ``intp`` (the same C calling
    convention on the 64-bit platforms MuJoCo supports).
    """
    import numba.experimental.function_type  # noqa: F401 (registers the protocol's typing)
    from numba import types as nbtypes

    lib_dir = os.path.dirname(mujoco.__file__)
    candidates = sorted(glob.glob(os.path.join(lib_dir, "libmujoco.so*"))) + sorted(
        glob.glob(os.path.join(lib_dir, "libmujoco*.dylib"))
    )
    if not candidates:
        raise RuntimeError(f"no libmujoco shared library beside {mujoco.__file__}")
    address = ctypes.cast(ctypes.CDLL(candidates[0]).mj_step, ctypes.c_void_p).value

    class MjStep(nbtypes.WrapperAddressProtocol):
        def __wrapper_address__(self) -> int:
            return int(address or 0)

        def signature(self) -> Any:
            return nbtypes.void(nbtypes.intp, nbtypes.intp)

    return MjStep()


def step_loop(modules: frozenset[str] = frozenset()) -> Any:
    """The compiled :func:`~wmr_mujoco.sim.loop.run_steps` (with a plugin's ``modules``)."""
    return compiled(loop.run_steps, modules)


def chunk_loop(modules: frozenset[str] = frozenset()) -> Any:
    """The compiled :func:`~wmr_mujoco.sim.loop.run_chunk` (with a plugin's ``modules``)."""
    return compiled(loop.run_chunk, modules)


def type_key(*values: Any) -> tuple[Any, ...]:
    """A key that tells apart whatever numba's types of ``values`` tell apart (what a
    compiled call specialises on), at a fraction of ``numba.typeof``'s cost: the Python
    type of each scalar, a tuple's class and items, an array's dtype, dimensions and the
    flags numba's array type reads. Values that agree on it have the same numba types; it
    may tell apart a few that numba would not (a population then makes two calls, not one).
    """
    return tuple(_type_key(v) for v in values)


def _type_key(v: Any) -> Any:
    t = type(v)
    if t is float or t is int or t is bool:
        return t
    if t is np.ndarray:
        f = v.flags
        return (t, v.dtype.str, v.ndim, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned)
    if isinstance(v, tuple):
        return (t, tuple(_type_key(x) for x in v))
    import numba

    return (t, numba.typeof(v))


def reference_sampler() -> Any:
    """The compiled :func:`~wmr_mujoco.reference.reference_block`."""
    return compiled(reference_block)
