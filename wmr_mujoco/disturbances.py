"""Disturbance torques ``tau_d`` on the wheels (eq. 2), injected as applied joint torques.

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

Each kind also evaluates B terms of its kind at once (``stack`` their parameters, then
``evaluate`` at many times), for the lockstep batch engine; the formula stands next to the
scalar one it must equal (a test checks it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

Pair = tuple[float, float]

DISTURBANCE_KINDS = ("sinusoid", "constant", "step", "impulse", "noise")


class Disturbance(Protocol):
    def __call__(self, t: float) -> Pair: ...


Array = NDArray[np.float64]


def _col(terms: Sequence[Any], name: str) -> Array:
    """One attribute of B terms of a kind, stacked: ``(B,)`` or ``(B, 2)``."""
    return np.array([getattr(t, name) for t in terms], dtype=np.float64)


@dataclass(frozen=True)
class Sinusoid:
    amplitude: Pair = (10.0, 10.0)
    omega: Pair = (3.0, 3.0)
    phase: Pair = (0.0, math.pi / 2)

    def __call__(self, t: float) -> Pair:
        a, o, p = self.amplitude, self.omega, self.phase
        return a[0] * math.sin(o[0] * t + p[0]), a[1] * math.sin(o[1] * t + p[1])

    @staticmethod
    def stack(terms: Sequence[Sinusoid]) -> dict[str, Array]:
        return {"a": _col(terms, "amplitude"), "o": _col(terms, "omega"), "p": _col(terms, "phase")}

    @staticmethod
    def evaluate(p: dict[str, Array], times: Array) -> tuple[Array, Array]:
        """:meth:`__call__` for B stacked terms at ``times`` ``(nstep,)``: two ``(B, nstep)``."""
        a, o, ph = p["a"], p["o"], p["p"]
        return (
            a[:, 0:1] * np.sin(o[:, 0:1] * times + ph[:, 0:1]),
            a[:, 1:2] * np.sin(o[:, 1:2] * times + ph[:, 1:2]),
        )


@dataclass(frozen=True)
class Constant:
    value: Pair = (0.0, 0.0)

    def __call__(self, t: float) -> Pair:
        return self.value

    @staticmethod
    def stack(terms: Sequence[Constant]) -> dict[str, Array]:
        return {"v": _col(terms, "value")}

    @staticmethod
    def evaluate(p: dict[str, Array], times: Array) -> tuple[Array, Array]:
        v, shape = p["v"], (len(p["v"]), len(times))
        return np.broadcast_to(v[:, 0:1], shape), np.broadcast_to(v[:, 1:2], shape)


@dataclass(frozen=True)
class Step:
    value: Pair = (0.0, 0.0)
    start: float = 0.0

    def __call__(self, t: float) -> Pair:
        return self.value if t >= self.start else (0.0, 0.0)

    @staticmethod
    def stack(terms: Sequence[Step]) -> dict[str, Array]:
        return {"v": _col(terms, "value"), "start": _col(terms, "start")}

    @staticmethod
    def evaluate(p: dict[str, Array], times: Array) -> tuple[Array, Array]:
        on = times >= p["start"][:, None]
        return np.where(on, p["v"][:, 0:1], 0.0), np.where(on, p["v"][:, 1:2], 0.0)


@dataclass(frozen=True)
class Impulse:
    value: Pair = (50.0, 50.0)
    start: float = 10.0
    duration: float = 0.05

    def __call__(self, t: float) -> Pair:
        return self.value if self.start <= t < self.start + self.duration else (0.0, 0.0)

    @staticmethod
    def stack(terms: Sequence[Impulse]) -> dict[str, Array]:
        starts = _col(terms, "start")
        return {"v": _col(terms, "value"), "start": starts, "end": starts + _col(terms, "duration")}

    @staticmethod
    def evaluate(p: dict[str, Array], times: Array) -> tuple[Array, Array]:
        on = (times >= p["start"][:, None]) & (times < p["end"][:, None])
        return np.where(on, p["v"][:, 0:1], 0.0), np.where(on, p["v"][:, 1:2], 0.0)


class Noise:
    """Band-limited noise: ``N`` sinusoids of random frequency in ``(0, bandwidth]`` Hz.

    Each wheel gets ``sqrt(2/N) std sum_i cos(2 pi f_i t + theta_i)``, whose standard
    deviation is ``std``. Seeded, so the sequence is reproducible and independent of the
    sampling times.
    """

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

    @staticmethod
    def stack(terms: Sequence[Noise]) -> dict[str, Array]:
        return {
            "gain": np.array([t._gain for t in terms]),  # (B, 2)
            "omega": np.array([t._omega for t in terms]),  # (B, 2, n_terms)
            "theta": np.array([t._theta for t in terms]),
        }

    @staticmethod
    def evaluate(p: dict[str, Array], times: Array) -> tuple[Array, Array]:
        phase = p["omega"][:, :, :, None] * times + p["theta"][:, :, :, None]
        v = p["gain"][:, :, None] * np.cos(phase).sum(axis=2)  # summed as __call__ does
        return v[:, 0], v[:, 1]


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


def make_disturbance(kind: str, *, seed: int = 0, **kwargs: object) -> Disturbance:
    """Build one disturbance term by ``kind`` with keyword options (see module docstring)."""
    pairs = {"amplitude", "omega", "phase", "value", "std"}
    args: dict[str, object] = {}
    for key, val in kwargs.items():
        if key in pairs and isinstance(val, (int, float)):
            val = (float(val), float(val))
        elif key in pairs and isinstance(val, (list, tuple)):
            val = tuple(float(x) for x in val)
        args[key] = val
    classes: dict[str, type] = {
        "sinusoid": Sinusoid,
        "constant": Constant,
        "step": Step,
        "impulse": Impulse,
    }
    if kind == "noise":
        return Noise(seed=seed, **args)  # type: ignore[arg-type]
    if kind not in classes:
        raise ValueError(f"unknown disturbance kind {kind!r}; expected one of {DISTURBANCE_KINDS}")
    try:
        return classes[kind](**args)
    except TypeError as exc:
        raise ValueError(f"disturbance {kind!r}: {exc}") from None
