r"""Disturbance torques ``tau_d`` on the wheels (eq. 2), injected as applied joint torques.

Each disturbance is a deterministic function of time returning ``[right, left]`` in N m;
noise is seeded at construction, so the same seed gives the same torque sequence. The
controller never sees these values; the results and the log do.

Kinds (``disturbance.terms`` in a scenario, summed):

- ``sinusoid``: ``amplitude * sin(omega t + phase)``; the paper's case i is amplitude 10,
  omega 3, phase ``[0, pi/2]``, i.e. ``[10 sin 3t, 10 cos 3t]``.
- ``constant``: ``value``.
- ``step``: ``value`` from ``start`` on.
- ``impulse``: a collision: ``value`` during ``[start, start + duration)``.
- ``noise``: band-limited Gaussian-like noise of standard deviation ``std`` up to
  ``bandwidth`` Hz (a sum of random-phase sinusoids, evaluable at any ``t``).

A kind is one class registered in :data:`KINDS` under its ``kind`` name: the scenario
schema validates a term against that class's signature, and :func:`make_disturbance`
builds it. Adding a kind is one class here. The closed-form kinds are ``NamedTuple``\ s whose
value is the ``functools.singledispatch`` function :func:`term_value` of their type, so that
a disturbance of them is sampled compiled (:func:`table_block`) with the values their
``__call__`` gives.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import singledispatch
from typing import Any, ClassVar, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

Pair = tuple[float, float]


class Disturbance(Protocol):
    def __call__(self, t: float) -> Pair: ...


Array = NDArray[np.float64]


@singledispatch
def term_value(term: Any, t: float) -> Pair:
    """The value ``[right, left]`` (N m) of a closed-form term at ``t`` (s)."""
    raise TypeError(f"not a closed-form disturbance: {type(term).__name__}")


class Sinusoid(NamedTuple):
    """``amplitude sin(omega t + phase)`` (N m, rad/s, rad), per wheel."""

    amplitude: Pair = (10.0, 10.0)
    omega: Pair = (3.0, 3.0)
    phase: Pair = (0.0, math.pi / 2)

    def __call__(self, t: float) -> Pair:
        return term_value(self, t)


class Constant(NamedTuple):
    """``value`` (N m) at all times."""

    value: Pair = (0.0, 0.0)

    def __call__(self, t: float) -> Pair:
        return term_value(self, t)


class Step(NamedTuple):
    """``value`` (N m) from ``start`` (s) on."""

    value: Pair = (0.0, 0.0)
    start: float = 0.0

    def __call__(self, t: float) -> Pair:
        return term_value(self, t)


class Impulse(NamedTuple):
    """A collision: ``value`` (N m) during ``[start, start + duration)`` (s)."""

    value: Pair = (50.0, 50.0)
    start: float = 10.0
    duration: float = 0.05

    def __call__(self, t: float) -> Pair:
        return term_value(self, t)


@term_value.register
def _(term: Sinusoid, t: float) -> Pair:
    a, o, p = term.amplitude, term.omega, term.phase
    return a[0] * math.sin(o[0] * t + p[0]), a[1] * math.sin(o[1] * t + p[1])


@term_value.register
def _(term: Constant, t: float) -> Pair:
    return term.value[0], term.value[1]


@term_value.register
def _(term: Step, t: float) -> Pair:
    return (term.value[0], term.value[1]) if t >= term.start else (0.0, 0.0)


@term_value.register
def _(term: Impulse, t: float) -> Pair:
    on = term.start <= t < term.start + term.duration
    return (term.value[0], term.value[1]) if on else (0.0, 0.0)


CLOSED_FORM = (Sinusoid, Constant, Step, Impulse)
"""The kinds whose value is a closed form of ``t`` (a :class:`Table` holds them)."""


class Noise:
    """Band-limited noise: ``N`` sinusoids of random frequency in ``(0, bandwidth]`` Hz.

    Each wheel gets ``sqrt(2/N) std sum_i cos(2 pi f_i t + theta_i)``, whose standard
    deviation is ``std``. Seeded, so the sequence is reproducible and independent of the
    sampling times.
    """

    kind: ClassVar[str] = "noise"

    def __init__(
        self, std: Pair = (1.0, 1.0), bandwidth: float = 5.0, *, seed: int = 0, n_terms: int = 64
    ) -> None:
        if bandwidth <= 0:
            raise ValueError(f"noise bandwidth must be > 0 Hz, got {bandwidth!r}")
        rng = np.random.default_rng(seed)
        self.std = std
        self.bandwidth = bandwidth
        self._omega = 2 * np.pi * rng.uniform(0.0, bandwidth, size=(2, n_terms))
        self._theta = rng.uniform(0.0, 2 * np.pi, size=(2, n_terms))
        self._gain = np.sqrt(2.0 / n_terms) * np.asarray(std, dtype=float)

    def __call__(self, t: float) -> Pair:
        v = self._gain * np.cos(self._omega * t + self._theta).sum(axis=1)
        return float(v[0]), float(v[1])


class Sum:
    """The sum of several disturbances."""

    def __init__(self, terms: Sequence[Disturbance]) -> None:
        self.terms = tuple(terms)

    def __call__(self, t: float) -> Pair:
        r = l_ = 0.0
        for term in self.terms:
            a, b = term(t)
            r += a
            l_ += b
        return r, l_


class Scaled:
    """``scale`` times another disturbance (scenario key ``disturbance.scale``)."""

    def __init__(self, inner: Disturbance, scale: float) -> None:
        self.inner = inner
        self.scale = float(scale)

    def __call__(self, t: float) -> Pair:
        a, b = self.inner(t)
        return self.scale * a, self.scale * b


class Cons(NamedTuple):
    """A closed-form term and the terms after it (a list whose every element has its type)."""

    head: Any
    tail: Any


class Nil(NamedTuple):
    """The end of the terms."""


@singledispatch
def terms_value(terms: Any, r: float, l_: float, t: float) -> Pair:
    """``(r, l_)`` plus the values of ``terms`` at ``t``, added in their order."""
    raise TypeError(f"not a list of terms: {type(terms).__name__}")


@terms_value.register
def _(terms: Nil, r: float, l_: float, t: float) -> Pair:
    return r, l_


@terms_value.register
def _(terms: Cons, r: float, l_: float, t: float) -> Pair:
    a, b = term_value(terms.head, t)
    return terms_value(terms.tail, r + a, l_ + b, t)


class Table(NamedTuple):
    """A disturbance of closed-form terms, for :func:`table_block`.

    Attributes:
        terms: the terms in the order they are summed (:class:`Cons` ... :class:`Nil`).
        summed: whether the terms are summed (a :class:`Sum`) or one term stands alone.
        scale: the factor of a :class:`Scaled` (1.0 when there is none).
        scaled: whether there is one.
    """

    terms: Any
    summed: bool
    scale: float
    scaled: bool


def table(disturbance: Disturbance) -> Table | None:
    """The :class:`Table` of a disturbance built of the closed-form kinds (optionally summed,
    then scaled), or ``None`` when it holds anything else (``noise``, a Python callable)."""
    scale, scaled = 1.0, False
    if isinstance(disturbance, Scaled):
        scale, scaled, disturbance = disturbance.scale, True, disturbance.inner
    terms = list(disturbance.terms) if isinstance(disturbance, Sum) else [disturbance]
    if not all(isinstance(t, CLOSED_FORM) for t in terms):
        return None
    listed: Any = Nil()
    for term in reversed(terms):
        listed = Cons(_floats(term), listed)
    return Table(listed, isinstance(disturbance, Sum), float(scale), scaled)


def _floats(term: Any) -> Any:
    """``term`` with every number a float (a term built with ints types otherwise)."""
    return type(term)(*(tuple(float(x) for x in v) if isinstance(v, tuple) else float(v)
                        for v in term))  # fmt: skip


def table_value(tab: Table, t: float) -> Pair:
    """:class:`Sum` and :class:`Scaled` of the terms of ``tab`` at ``t``, in their order."""
    if tab.summed:
        r, l_ = terms_value(tab.terms, 0.0, 0.0, t)
    else:
        r, l_ = term_value(tab.terms.head, t)
    if tab.scaled:
        return tab.scale * r, tab.scale * l_
    return r, l_


def table_block(
    tab: Table, k0: int, control_dt: float, dt: float, substeps: int, out: Array
) -> None:
    """``tau_d`` at every physics step of the control steps from ``k0`` into ``out``
    ``(n substeps, 2)``, at the times the step loop forms them: ``t = k control_dt``, then
    ``t + i dt`` within the period (compiled, it is the chunk's disturbance)."""
    n = out.shape[0] // substeps
    for j in range(n):
        t = (k0 + j) * control_dt
        for i in range(substeps):
            r, l_ = table_value(tab, t + i * dt if i else t)
            out[j * substeps + i, 0] = r
            out[j * substeps + i, 1] = l_


KINDS: dict[str, Callable[..., Disturbance]] = {
    "sinusoid": Sinusoid,
    "constant": Constant,
    "step": Step,
    "impulse": Impulse,
    Noise.kind: Noise,
}
"""Every disturbance kind by its scenario name (``disturbance.terms.N.kind``)."""

DISTURBANCE_KINDS: tuple[str, ...] = tuple(KINDS)

_PAIRS = frozenset({"amplitude", "omega", "phase", "value", "std"})
"""Options that are ``[right, left]`` pairs (a number means the same for both wheels)."""


def make_disturbance(kind: str, *, seed: int = 0, **kwargs: Any) -> Disturbance:
    """Build one disturbance term by ``kind`` with keyword options (see module docstring).

    ``seed`` seeds the kinds that draw random numbers (``noise``) and is ignored by others.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown disturbance kind {kind!r}; expected one of {DISTURBANCE_KINDS}")
    args: dict[str, Any] = {}
    for key, val in kwargs.items():
        if key in _PAIRS and isinstance(val, (int, float)):
            val = (float(val), float(val))
        elif key in _PAIRS and isinstance(val, (list, tuple)):
            val = tuple(float(x) for x in val)
        args[key] = val
    if kind == Noise.kind:
        args["seed"] = seed
    try:
        return KINDS[kind](**args)
    except TypeError as exc:
        raise ValueError(f"disturbance {kind!r}: {exc}") from None
