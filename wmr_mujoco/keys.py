"""Scenario keys, each declared once, on the dataclass its value ends up in.

A key is a dataclass field made by :func:`param`: its default, the checker of its value, a
one-line description and its SI unit, all in one place::

    @dataclass(frozen=True)
    class MotorParams:
        resistance: float = param(0.5, number(0.0, lo_open=True, hi=100.0),
                                  "motor armature resistance", "ohm")

A field made by :func:`section` is a table of keys (another such dataclass), or with
``flat=True`` that dataclass's keys laid into this table; :func:`items` makes a list of
tables, each one such dataclass. Fields made otherwise are not keys (what the loader fills
in itself). The scenario schema, the defaults, ``--set``, the one-line errors and the docs'
key tables are all read from these declarations (:func:`schema_of`), and a validated table
becomes the dataclasses again through :func:`build`.

A checker takes ``(key, value)`` and returns the clean value or raises
:class:`ScenarioError` naming the key; the checkers here are the generic ones, those of
one kind of value live beside the dataclass that uses them.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING, dataclass
from typing import Any

import numpy as np

Check = Callable[[str, Any], Any]


class ScenarioError(ValueError):
    """A bad scenario: the message names the key (or file) and what was expected.

    The message is one line whatever the user's text held: a line break or another control
    character in a key, a value or a file name is shown escaped (``\\n``).
    """

    def __init__(self, message: object = "", *args: object) -> None:
        text = str(message)
        if not text.isprintable():
            text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
        super().__init__(text, *args)


def show(v: Any, limit: int = 60) -> str:
    """``repr(v)``, cut to ``limit`` characters: a message stays one readable line."""
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 5] + " ...)"


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


# --------------------------------------------------------------------------- numbers
@dataclass(frozen=True)
class Interval:
    """The one check of a number: finite, at least ``lo`` (above it when ``lo_open``), at
    most ``hi``. What lies between two numbers it passes, it passes: a batch checks only the
    smallest and the largest of a Monte-Carlo spec's samples.

    Called as ``check(key, v)`` it speaks as the scenario does (:class:`ScenarioError`,
    ``"robot.m_c: must be > 0, got -1.0"``); :meth:`require` speaks as a Python argument
    does (``ValueError``, ``"vx must be > 0, got -1.0"``); :meth:`read` reads a number
    written on the command line.
    """

    lo: float | None = None
    lo_open: bool = False
    hi: float | None = None

    def _refusal(self, v: Any) -> tuple[Any, str | None]:
        """``(v as a float, None)``, or ``(v, why)`` with ``why`` one of ``type``,
        ``overflow``, ``finite``, ``lo``, ``hi``."""
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            return v, "type"
        try:
            x = float(v)
        except OverflowError:  # an integer beyond float range
            return v, "overflow"
        if not math.isfinite(x):
            return x, "finite"
        if self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo):
            return x, "lo"
        if self.hi is not None and x > self.hi:
            return x, "hi"
        return x, None

    def _bound(self, why: str, x: float) -> str:
        if why == "lo":
            return f"must be {'>' if self.lo_open else '>='} {self.lo:g}, got {x!r}"
        return f"must be <= {self.hi:g}, got {x!r}"

    def __call__(self, key: str, v: Any) -> float:
        x, why = self._refusal(v)
        if why is None:
            return x
        if why == "type":
            raise ScenarioError(f"{key}: expected a number, got {show(v)}")
        if why == "overflow":
            raise ScenarioError(f"{key}: expected a finite number, got {show(v)}")
        if why == "finite":
            raise ScenarioError(f"{key}: expected a finite number, got {x!r}")
        raise ScenarioError(f"{key}: {self._bound(why, x)}")

    def require(self, name: str, v: Any) -> float:
        """``v`` as a float, or ``ValueError`` naming the argument ``name``."""
        x, why = self._refusal(v)
        if why is None:
            return x
        if why == "type":
            raise ValueError(f"{name} must be a number, got {v!r}")
        if why in ("overflow", "finite"):
            raise ValueError(f"{name} must be finite, got {show(x)}")
        raise ValueError(f"{name} {self._bound(why, x)}")

    def read(self, name: str, raw: str) -> float:
        """The number written as ``raw`` (a command-line value), or :class:`ScenarioError`
        ``"NAME: expected a number, got 'abc'"`` quoting the text as given."""
        try:
            x = float(raw)
        except ValueError:
            raise ScenarioError(f"{name}: expected a number, got {raw.strip()!r}") from None
        if not math.isfinite(x):
            raise ScenarioError(f"{name}: expected a finite number, got {raw.strip()!r}")
        return self(name, x)

    def phrase(self) -> str:
        """The range in words, for the docs: ``> 0``, ``>= 0.01, <= 10000``, ``finite``."""
        lo = None if self.lo is None else f"{'>' if self.lo_open else '>='} {self.lo:g}"
        hi = None if self.hi is None else f"<= {self.hi:g}"
        return ", ".join(x for x in (lo, hi) if x) or "finite"


def number(lo: float | None = None, *, lo_open: bool = False, hi: float | None = None) -> Interval:
    """The check of a number in a range (:class:`Interval`)."""
    return Interval(lo, lo_open, hi)


FINITE = number()
POSITIVE = number(0.0, lo_open=True)
NON_NEGATIVE = number(0.0)


# --------------------------------------------------------------------------- other checkers
def integer(lo: int | None = None, *, hi: int | None = None) -> Check:
    def check(key: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(f"{key}: expected an integer, got {show(v)}")
        if lo is not None and v < lo:
            raise ScenarioError(f"{key}: must be >= {lo}, got {show(v)}")
        if hi is not None and v > hi:
            raise ScenarioError(f"{key}: must be <= {hi}, got {show(v)}")
        return int(v)

    return check


SEED = integer(0, hi=2**63 - 1)
"""A seed: what NumPy's generators take."""


def vector(
    n: int, lo: float | None = None, *, lo_open: bool = False, broadcast: bool = True
) -> Check:
    """``n`` numbers each checked by ``number(lo, lo_open=lo_open)`` (a tuple); with
    ``broadcast`` one number stands for all ``n``."""
    item = number(lo, lo_open=lo_open)

    def check(key: str, v: Any) -> tuple[float, ...]:
        if is_number(v) and broadcast:
            v = [v] * n
        if not isinstance(v, (list, tuple)) or len(v) != n:
            what = f"a number or a list of {n} numbers" if broadcast else f"a list of {n} numbers"
            raise ScenarioError(f"{key}: expected {what}, got {show(v)}")
        return tuple(item(f"{key}[{i}]", x) for i, x in enumerate(v))

    return check


def choice(options: Iterable[str]) -> Check:
    opts = tuple(options)

    def check(key: str, v: Any) -> str:
        if not isinstance(v, str) or v not in opts:
            hint = difflib.get_close_matches(str(v)[:100], opts, n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ScenarioError(f"{key}: expected one of {list(opts)}, got {show(v)}{extra}")
        return v

    return check


def string(key: str, v: Any) -> str:
    if not isinstance(v, str):
        raise ScenarioError(f"{key}: expected a string, got {show(v)}")
    return v


def boolean(key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ScenarioError(f"{key}: expected true or false, got {show(v)}")
    return v


def as_given(key: str, v: Any) -> Any:
    """No check of its own: the loader checks the value (the disturbance terms)."""
    return v


def any_table(key: str, v: Any) -> dict[str, Any]:
    """A free-form table of numbers, strings, booleans, lists and tables: what JSON can hold
    too (a run's options go into its log's metadata and a batch's run ids), so no dates."""
    if not isinstance(v, dict):
        raise ScenarioError(f"{key}: expected a table, got {show(v)}")
    stack: list[tuple[str, Any]] = [(key, v)]
    while stack:
        where, x = stack.pop()
        if isinstance(x, dict):
            stack.extend((f"{where}.{k}", c) for k, c in x.items())
        elif isinstance(x, list):
            stack.extend((f"{where}[{i}]", c) for i, c in enumerate(x))
        elif isinstance(x, float) and not math.isfinite(x):
            raise ScenarioError(f"{where}: expected a finite number, got {x!r}")
        elif not isinstance(x, (str, int, float, bool)):
            raise ScenarioError(
                f"{where}: expected a number, string, boolean, list or table, got {show(x)}"
            )
    return dict(v)


def span(lo: float, hi: float) -> Check:
    """A list ``[a, b]`` of numbers with ``lo <= a < b <= hi``."""
    item = number(lo, hi=hi)

    def check(key: str, v: Any) -> list[float]:
        if not isinstance(v, (list, tuple)) or len(v) != 2:
            raise ScenarioError(f"{key}: expected a list [from, to] of 2 numbers, got {show(v)}")
        a, b = (item(f"{key}[{i}]", x) for i, x in enumerate(v))
        if not a < b:
            raise ScenarioError(f"{key}: expected from < to, got {show(v)}")
        return [a, b]

    return check


def sized(lengths: Iterable[int], lo: float, hi: float) -> Check:
    """A list of ``lengths`` numbers, each in ``(lo, hi]``."""
    ns = tuple(lengths)
    item = number(lo, lo_open=True, hi=hi)

    def check(key: str, v: Any) -> list[float]:
        if not isinstance(v, (list, tuple)) or len(v) not in ns:
            what = " or ".join(str(n) for n in ns)
            raise ScenarioError(f"{key}: expected a list of {what} numbers, got {show(v)}")
        return [item(f"{key}[{i}]", x) for i, x in enumerate(v)]

    return check


def unknown_key(key: str, valid: Iterable[str]) -> ScenarioError:
    """The error for ``key``, which is none of ``valid``: the closest valid key suggested."""
    valid = list(valid)
    leaf = key.rsplit(".", 1)[-1]
    prefix = key.rsplit(".", 1)[0] + "." if "." in key else ""
    hint = difflib.get_close_matches(leaf, [v.rsplit(".", 1)[-1] for v in valid], n=1, cutoff=0.6)
    full = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    suggestion = full[0] if full else (prefix + hint[0] if hint else None)
    extra = f"; did you mean {suggestion!r}?" if suggestion else ""
    return ScenarioError(f"{key}: unknown key{extra}")


# --------------------------------------------------------------------------- declarations
@dataclass(frozen=True)
class Field:
    """One key as the schema holds it, read from its declaration: the default (as TOML
    holds it), the description (with its unit), the checker and the unit."""

    default: Any
    doc: str
    check: Check
    unit: str = ""


Schema = dict[str, Any]  # key -> Field or nested Schema


@dataclass(frozen=True)
class _Key:
    check: Check
    doc: str
    unit: str
    required: bool
    items: type | None


@dataclass(frozen=True)
class _Section:
    cls: type
    doc: str
    flat: bool


_KEY, _SECTION = "wmr_mujoco.key", "wmr_mujoco.section"


def param(
    default: Any = MISSING,
    check: Check = as_given,
    doc: str = "",
    unit: str = "",
    *,
    factory: Callable[[], Any] | None = None,
    required: bool = False,
    items: type | None = None,
) -> Any:
    """A dataclass field that is a scenario key.

    Args:
        default: the default value (none: the key must be given; ``factory`` for a
            mutable one).
        check: ``check(key, value) -> clean value``, raising :class:`ScenarioError`.
        doc: one line. The unit goes after it in parentheses, or where ``{unit}`` stands.
        unit: the SI unit of the value (``""``: a number without one, or not a number).
        required: a scenario must give the key even though Python code has a default.
        items: the dataclass of each table of a list (:func:`items` sets it).
    """
    meta = {_KEY: _Key(check, doc, unit, required, items)}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def section(cls: type, doc: str = "", *, flat: bool = False) -> Any:
    """A dataclass field that is a table of the keys of ``cls`` (its default: ``cls()``);
    ``flat``: its keys are laid into this table instead. ``doc`` prefixes their docs."""
    return dataclasses.field(default_factory=cls, metadata={_SECTION: _Section(cls, doc, flat)})


MAX_ITEMS = 100
"""Most entries of a list of tables (each ground feature is a geom of the model)."""


def items(cls: type, doc: str, what: str, max_items: int = MAX_ITEMS) -> Any:
    """A dataclass field that is a list of at most ``max_items`` tables of the keys of
    ``cls`` (``what`` names them in messages); the default is the empty list."""
    fields = schema_of(cls)
    required = [
        f.name
        for f in dataclasses.fields(cls)
        if _KEY in f.metadata and (f.metadata[_KEY].required or _no_default(f))
    ]
    return param((), table_list(fields, required, what, max_items), doc, items=cls)


def checks_of(cls: type) -> dict[str, Any]:
    """``{field name: its declared check}`` of the keys declared on ``cls``."""
    return {f.name: f.metadata[_KEY].check for f in dataclasses.fields(cls) if _KEY in f.metadata}


def _no_default(f: dataclasses.Field[Any]) -> bool:
    return f.default is MISSING and f.default_factory is MISSING


def default_of(f: dataclasses.Field[Any]) -> Any:
    """The default of a declared field as TOML holds it (None where there is none)."""
    if f.default is not MISSING:
        return plain(f.default)
    if f.default_factory is not MISSING:
        return plain(f.default_factory())
    return None


def _describe(key: _Key, prefix: str) -> str:
    text = key.doc
    if "{unit}" in text:
        text = text.replace("{unit}", key.unit)
    elif key.unit:
        text = f"{text} ({key.unit})"
    return f"{prefix}: {text}" if prefix else text


def schema_of(cls: type, prefix: str = "") -> Schema:
    """The keys declared on the dataclass ``cls``: key -> :class:`Field`, a section -> its
    own schema (a flat section's keys in this one); ``prefix`` starts each doc."""
    out: Schema = {}
    for f in dataclasses.fields(cls):
        if (key := f.metadata.get(_KEY)) is not None:
            out[f.name] = Field(default_of(f), _describe(key, prefix), key.check, key.unit)
        elif (sec := f.metadata.get(_SECTION)) is not None:
            sub = schema_of(sec.cls, sec.doc or prefix)
            if sec.flat:
                out.update(sub)
            else:
                out[f.name] = sub
    return out


def build(cls: type, table: Mapping[str, Any], **given: Any) -> Any:
    """The dataclass ``cls`` of a validated ``table`` (each value has passed its key's
    check): each key's value, each section built the same way, lists as tuples, each table
    of a list of tables its own dataclass. ``given`` fields are taken as they are."""
    kwargs = dict(given)
    for f in dataclasses.fields(cls):
        if f.name in kwargs:
            continue
        if (key := f.metadata.get(_KEY)) is not None:
            v = table[f.name]
            if key.items is not None:
                kwargs[f.name] = tuple(build(key.items, entry) for entry in v)
            else:
                kwargs[f.name] = _frozen(v)
        elif (sec := f.metadata.get(_SECTION)) is not None:
            kwargs[f.name] = build(sec.cls, table if sec.flat else table[f.name])
    return cls(**kwargs)


def _frozen(v: Any) -> Any:
    """A value for a frozen dataclass: lists as tuples, tables copied."""
    if isinstance(v, (list, tuple)):
        return tuple(_frozen(x) for x in v)
    if isinstance(v, dict):
        return dict(v)
    return v


def plain(x: Any) -> Any:
    """A copy of a TOML value with tuples as lists (and much faster than ``copy.deepcopy``)."""
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    return x


def flat_keys(schema: Schema, prefix: str = "") -> dict[str, Field]:
    """Every key of ``schema``, dotted."""
    out: dict[str, Field] = {}
    for key, spec in schema.items():
        full = f"{prefix}{key}"
        if isinstance(spec, Field):
            out[full] = spec
        else:
            out.update(flat_keys(spec, full + "."))
    return out


def table_list(
    fields: Mapping[str, Field], required: Iterable[str], what: str, max_items: int = MAX_ITEMS
) -> Check:
    """A list of at most ``max_items`` tables with the keys ``fields`` (``required`` ones
    must be given, the others take their defaults); entries are named ``KEY.I.SUBKEY``, as
    ``--set`` writes them."""
    needed = tuple(required)

    def check(key: str, v: Any) -> list[dict[str, Any]]:
        if not isinstance(v, list):
            raise ScenarioError(f"{key}: expected a list of tables ({what}), got {show(v)}")
        if len(v) > max_items:
            raise ScenarioError(f"{key}: {len(v)} entries; at most {max_items}")
        out = []
        for i, entry in enumerate(v):
            where = f"{key}.{i}"
            if not isinstance(entry, dict):
                raise ScenarioError(f"{where}: expected a table ({what}), got {show(entry)}")
            clean: dict[str, Any] = {}
            for k, x in entry.items():
                if k not in fields:
                    raise unknown_key(f"{where}.{k}", [f"{where}.{n}" for n in fields])
                clean[k] = fields[k].check(f"{where}.{k}", x)
            for k in needed:
                if k not in clean:
                    raise ScenarioError(f"{where}: missing key {k!r} ({fields[k].doc})")
            for k, spec in fields.items():
                clean.setdefault(k, copy.deepcopy(spec.default))
            out.append(clean)
        return out

    return check
