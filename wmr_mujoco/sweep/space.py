"""What ``wmr tune`` searches and over what: parameter spaces, the robust plant set, the
held-out set and the objective, parsed and checked against the scenario before anything runs.

- ``--param KEY=SPACE``: ``loguniform(A,B)``, ``uniform(A,B)``, ``int(A,B)`` (both ends
  included) or ``choice(v1,v2,...)``, over any scenario key. A key that holds a pair per
  channel or wheel (``controller.torque.K_d``) takes the sampled number on both entries;
  ``controller.torque.K_d.0`` tunes one entry alone.
- ``--over KEY=VALUES``: the robust set. ``VALUES`` is a ``--vary`` grid or list
  (:mod:`~wmr_mujoco.sweep.plan`); several keys vary together with
  ``K1,K2=[a1,a2],[b1,b2],...`` (one plant per bracket). Several ``--over`` items form the
  cross product; every trial runs on every plant of the set.
- ``--holdout KEY=VALUES``: plants for validation only, never seen by the optimiser, in the
  same syntax; unlike ``--over``, each value of each item is one plant on its own (the
  union), so that each kind of change (mass, disturbance, noise) is judged apart.
- ``--objective "W*TERM + W*TERM ..."``: a weighted sum of summary metrics, each taken at
  its worst over the plants of the set (:data:`TERMS`); repeated, a multi-objective study.
"""

from __future__ import annotations

import difflib
import itertools
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from wmr_mujoco.config import Scenario, ScenarioError
from wmr_mujoco.keys import FINITE
from wmr_mujoco.sweep.plan import canonical_json, get_dotted, overlapping, parse_vary

SpaceKind = Literal["loguniform", "uniform", "int", "choice"]

#: Objective terms: name -> (the result-row columns it reduces, unit, what it is). A term
#: is the largest magnitude of its columns (both wheels, both channels) on one plant.
TERMS: dict[str, tuple[tuple[str, ...], str, str]] = {
    "position_error_rms_m": (("position_error_rms_m",), "m", "position error RMS, whole run"),
    "position_error_rms_last10s_m": (
        ("position_error_rms_last10s_m",),
        "m",
        "position error RMS, last 10 s",
    ),
    "heading_error_rms_last10s_rad": (
        ("heading_error_rms_last10s_rad",),
        "rad",
        "heading error RMS, last 10 s",
    ),
    "velocity_error_rms": (
        ("velocity_error_rms_u", "velocity_error_rms_w"),
        "m/s, rad/s",
        "velocity error RMS, worse channel",
    ),
    "tau_d_hat_error_rms_last10s_Nm": (
        ("tau_d_hat_error_rms_last10s_Nm_right", "tau_d_hat_error_rms_last10s_Nm_left"),
        "N m",
        "tau_d estimate error RMS, last 10 s, worse wheel",
    ),
    "tau_d_hat_relative_error": (
        ("tau_d_hat_relative_error_right", "tau_d_hat_relative_error_left"),
        "1",
        "tau_d estimate error RMS / tau_d RMS, last 10 s, worse wheel",
    ),
    "tau_d_hat_gain_error": (
        ("tau_d_hat_gain_error_right", "tau_d_hat_gain_error_left"),
        "1",
        "|gain - 1| of the estimate at the disturbance frequency, worse wheel",
    ),
    "tau_d_hat_lag_rad": (
        ("tau_d_hat_lag_rad_right", "tau_d_hat_lag_rad_left"),
        "rad",
        "|lag| of the estimate at the disturbance frequency, worse wheel",
    ),
    "torque_peak_Nm": (
        ("torque_peak_Nm_right", "torque_peak_Nm_left"),
        "N m",
        "peak |tau|, worse wheel",
    ),
    "chattering_index": (
        ("chattering_index_right", "chattering_index_left"),
        "N m/step",
        "mean |delta tau| per control step, worse wheel",
    ),
    "d_hat_final_m": (("d_hat_final_m",), "m", "|d_hat| at the end"),
}
#: Terms measured at the disturbance's frequency: they need a sinusoid disturbance term.
SINUSOID_TERMS = frozenset({"tau_d_hat_gain_error", "tau_d_hat_lag_rad"})

DEFAULT_OBJECTIVE = (
    "tau_d_hat_relative_error + 10*position_error_rms_last10s_m + 10*chattering_index"
    " + 0.005*torque_peak_Nm"
)
"""The default: the estimate, tracking, chattering and torque, weighted so that each is
about 1 with the paper's gains (estimate error 1.1 of the tau_d RMS, 0.08 m, 0.02 N m/step,
16 N m); a divergence on any plant of the set makes a trial infeasible whatever its value.
The estimate's error RMS relative to the tau_d RMS is ``|1 - g exp(-i lag)|`` for an
estimate of gain ``g`` and lag ``lag`` at the disturbance frequency: below 0.1 it holds both
within claim 2's bounds. The gain and lag terms themselves are poor objectives: they mean
nothing for an estimate near zero, which the optimiser then finds attractive."""


# --------------------------------------------------------------------------- --param
@dataclass(frozen=True)
class ParamSpace:
    """One ``--param KEY=SPACE``.

    Attributes:
        text: as typed, for messages.
        key: the dotted scenario key.
        kind: ``loguniform``, ``uniform``, ``int`` or ``choice``.
        low, high: the bounds (both included) of the first three kinds.
        choices: the values of ``choice``.
        pair: the key holds a pair (per channel or wheel): the value goes on both entries.
    """

    text: str
    key: str
    kind: SpaceKind
    low: float = math.nan  # an int for the int kind (exact beyond 2^53)
    high: float = math.nan
    choices: tuple[Any, ...] = ()
    pair: bool = False

    def value(self, sampled: Any) -> Any:
        """The scenario value of a sampled number (``[v, v]`` for a pair key)."""
        return [sampled, sampled] if self.pair else sampled

    def contains(self, v: Any) -> bool:
        """Whether ``v`` is a point of the space (the scenario's own value, to try first)."""
        if self.kind == "choice":
            return any(canonical_json(v) == canonical_json(c) for c in self.choices)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return False
        if self.kind == "int" and (not isinstance(v, int) and not float(v).is_integer()):
            return False
        return self.low <= v <= self.high


_SPACE_RE = re.compile(r"^(loguniform|log|uniform|int|choice)\s*\((.*)\)$", re.S)


def _bad_param(text: str, why: str) -> ScenarioError:
    return ScenarioError(f"--param {text}: {why}")


def _bound(text: str, raw: str, what: str) -> float:
    return FINITE.read(f"--param {text}: {what}", raw)


def parse_param(item: str) -> ParamSpace:
    """Parse ``KEY=SPACE`` (module docstring); the key is checked by :func:`check_params`."""
    text = item.strip()
    if "=" not in text:
        raise _bad_param(text, "expected KEY=SPACE")
    key, spec = (s.strip() for s in text.split("=", 1))
    if not key:
        raise _bad_param(text, "empty key")
    m = _SPACE_RE.match(spec)
    if m is None:
        raise _bad_param(
            text, "expected loguniform(A,B), uniform(A,B), int(A,B) or choice(v1,v2,...)"
        )
    head, args = m.group(1), m.group(2)
    kind: SpaceKind = "loguniform" if head == "log" else head  # type: ignore[assignment]
    if kind == "choice":
        try:
            values = parse_vary(f"{key}={args}").values if args.strip() else ()
        except ScenarioError as exc:  # said of --vary: the user typed --param
            raise _bad_param(text, str(exc).split(": ", 1)[-1]) from None
        if len(values) < 2:
            raise _bad_param(text, "choice(...) needs at least two values")
        return ParamSpace(text, key, kind, choices=tuple(values))
    parts = args.split(",")
    if len(parts) != 2:
        raise _bad_param(text, f"expected {kind}(A,B)")
    low, high = (_bound(text, p, w) for p, w in zip(parts, ("A", "B"), strict=True))
    if kind == "int":
        if not all(re.fullmatch(r"\s*[-+]?\d+\s*", p) for p in parts):
            raise _bad_param(text, "int(A,B) needs whole numbers")
        low, high = (int(p) for p in parts)  # exactly: a seed up to 2^63 - 1 is not a float
    if high < low:
        raise _bad_param(text, f"reversed space: B = {high:g} is below A = {low:g}")
    if high == low:
        raise _bad_param(text, f"empty space: A = B = {low:g} (use --set {key}=... instead)")
    if kind == "loguniform" and low <= 0:
        raise _bad_param(text, f"loguniform needs A > 0, got {low:g}")
    return ParamSpace(text, key, kind, low=low, high=high)


def check_params(base: Scenario, spaces: Sequence[ParamSpace]) -> list[ParamSpace]:
    """``spaces`` checked against the scenario: each key exists and each end (each choice)
    is a valid value there; a pair key is marked :attr:`ParamSpace.pair`.

    Raises:
        ScenarioError: naming the ``--param`` item (and the closest key for a typo).
    """
    if not spaces:
        raise ScenarioError("wmr tune needs at least one --param KEY=SPACE")
    out = []
    seen: list[str] = []
    for sp in spaces:
        for other in seen:
            if overlapping(sp.key, other):
                what = "is tuned twice" if sp.key == other else f"lies in or holds {other}"
                raise _bad_param(sp.text, f"{sp.key} {what}")
        seen.append(sp.key)
        try:
            current = get_dotted(base.table, sp.key)
        except (KeyError, IndexError, ValueError, TypeError):
            raise _bad_param(sp.text, unknown_key(base, sp.key)) from None
        pair = isinstance(current, list) and len(current) == 2 and sp.kind != "choice"
        if isinstance(current, (dict, list)) and not pair and sp.kind != "choice":
            raise _bad_param(sp.text, f"{sp.key} is a table or list, not a number")
        sp = ParamSpace(sp.text, sp.key, sp.kind, sp.low, sp.high, sp.choices, pair)
        ends = sp.choices if sp.kind == "choice" else (sp.low, sp.high)
        for v in ends:
            v = int(v) if sp.kind == "int" else v
            try:
                base.with_overrides({sp.key: sp.value(v)})
            except ScenarioError as exc:
                raise _bad_param(sp.text, f"value {v!r}: {exc}") from None
        out.append(sp)
    return out


def unknown_key(base: Scenario, key: str) -> str:
    """``no such key`` and the closest key of the scenario."""
    keys = sorted(_leaf_keys(base.table))
    hint = difflib.get_close_matches(key, keys, n=1, cutoff=0.6)
    return f"no such scenario key {key!r}" + (f" (did you mean {hint[0]!r}?)" if hint else "")


def _leaf_keys(table: Mapping[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.extend(_leaf_keys(v, f"{name}."))
        else:
            out.append(name)
    return out


# --------------------------------------------------------------------------- plant sets
@dataclass(frozen=True)
class SetSpec:
    """One ``--over`` or ``--holdout`` item: keys and the values they take together.

    Attributes:
        text: as typed.
        keys: one key, or several varying together.
        values: one tuple per value (one entry per key).
    """

    text: str
    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]


def parse_set_spec(item: str, *, flag: str = "--over") -> SetSpec:
    """Parse ``KEY=VALUES`` or ``K1,K2=[a1,a2],[b1,b2],...`` (module docstring)."""
    text = item.strip()
    if "=" not in text:
        raise ScenarioError(f"{flag} {text}: expected KEY=VALUES")
    key, spec = (s.strip() for s in text.split("=", 1))
    keys = tuple(k.strip() for k in key.split(","))
    if not all(keys):
        raise ScenarioError(f"{flag} {text}: empty key")
    if len(set(keys)) != len(keys):
        raise ScenarioError(f"{flag} {text}: a key is named twice")
    try:
        vs = parse_vary(f"{keys[0]}={spec}")
    except ScenarioError as exc:
        raise ScenarioError(f"{flag} {text}: {str(exc).split(': ', 1)[-1]}") from None
    if vs.monte_carlo:
        raise ScenarioError(f"{flag} {text}: expected a grid START:STOP:N or a list, not {spec}")
    if len(keys) == 1:
        return SetSpec(text, keys, tuple((v,) for v in vs.values))
    values = []
    for v in vs.values:
        if not isinstance(v, list) or len(v) != len(keys):
            raise ScenarioError(
                f"{flag} {text}: each value must be a list of {len(keys)} items "
                f"({', '.join(keys)}), got {v!r}"
            )
        values.append(tuple(v))
    return SetSpec(text, keys, tuple(values))


def plants_over(specs: Sequence[SetSpec]) -> list[dict[str, Any]]:
    """The robust set: the cross product of ``specs`` (the last item varying fastest), one
    override table per plant; ``[{}]`` (the scenario alone) without specs."""
    plants = []
    for combo in itertools.product(*(s.values for s in specs)):
        plant: dict[str, Any] = {}
        for spec, vals in zip(specs, combo, strict=True):
            plant.update(zip(spec.keys, vals, strict=True))
        plants.append(plant)
    return plants


def plants_union(specs: Sequence[SetSpec]) -> list[dict[str, Any]]:
    """The held-out set: every value of every item, one plant each."""
    return [dict(zip(s.keys, vals, strict=True)) for s in specs for vals in s.values]


def check_plants(
    base: Scenario,
    plants: Sequence[Mapping[str, Any]],
    specs: Sequence[SetSpec],
    flag: str,
    *,
    each: Callable[[Mapping[str, Any], Scenario], None] | None = None,
) -> None:
    """Every plant is a valid scenario; no two are the same; no key is named twice or
    within another (``K`` and ``K.0``). ``each(plant, scenario)`` checks each validated
    plant further (it raises :class:`ScenarioError`)."""
    keys = [k for s in specs for k in s.keys]
    for i, k in enumerate(keys):
        for other in keys[:i]:
            if overlapping(k, other):
                what = "is named by two items" if k == other else f"lies in or holds {other}"
                raise ScenarioError(f"{flag}: {k} {what}")
    # Each item's values alone first, so that a bad value is blamed on its item; then the
    # plants (values can be fine alone and clash together).
    for spec in specs:
        for vals in spec.values:
            try:
                base.with_overrides(dict(zip(spec.keys, vals, strict=True)))
            except ScenarioError as exc:
                raise ScenarioError(f"{flag} {spec.text}: {exc}") from None
    seen: dict[str, int] = {}
    for i, p in enumerate(plants):
        text = canonical_json(p)
        if text in seen:
            raise ScenarioError(f"{flag}: plants {seen[text]} and {i} are the same, {p}")
        seen[text] = i
        try:
            scn = base.with_overrides(p)
        except ScenarioError as exc:
            raise ScenarioError(f"{flag}: plant {p}: {exc}") from None
        if each is not None:
            each(p, scn)


def plant_label(overrides: Mapping[str, Any]) -> str:
    """A short name of a plant: its overrides by the last part of each key."""
    if not overrides:
        return "scenario"

    def short(key: str) -> str:
        parts = key.split(".")
        tail = [p for p in parts if not p.isdigit()]
        return tail[-1] if tail else key

    def show(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:g}"
        if isinstance(v, list):
            return "[" + ",".join(show(x) for x in v) + "]"
        return str(v)

    return " ".join(f"{short(k)}={show(v)}" for k, v in overrides.items())


# --------------------------------------------------------------------------- objective
@dataclass(frozen=True)
class Objective:
    """One ``--objective``: ``sum(weight * term)``, each term at its worst over the set.

    Attributes:
        text: as typed.
        terms: ``(weight, term name)`` pairs.
    """

    text: str
    terms: tuple[tuple[float, str], ...]

    def value(self, worst: Mapping[str, float]) -> float:
        """The objective from the worst-case term values of a trial."""
        return float(sum(w * worst[name] for w, name in self.terms))


_TERM_RE = re.compile(r"^\s*(?:([-+0-9.eE]+)\s*\*\s*)?([A-Za-z_][A-Za-z0-9_]*)\s*$")


def parse_objective(text: str) -> Objective:
    """Parse ``"W*TERM + W*TERM + ..."`` (a bare ``TERM`` has weight 1); the terms must be
    names of :data:`TERMS` and the weights positive."""
    if not text.strip():
        raise ScenarioError("--objective: empty")
    terms: list[tuple[float, str]] = []
    for raw in text.split("+"):
        m = _TERM_RE.match(raw)
        if m is None:
            raise ScenarioError(f"--objective {text}: cannot read {raw.strip()!r} (W*TERM)")
        try:
            w = float(m.group(1)) if m.group(1) else 1.0
        except ValueError:
            raise ScenarioError(
                f"--objective {text}: weight {m.group(1)!r} of {m.group(2)} is not a number"
            ) from None
        name = m.group(2)
        if name not in TERMS:
            hint = difflib.get_close_matches(name, TERMS, n=1)
            raise ScenarioError(
                f"--objective {text}: {name!r} is not a metric"
                + (f" (did you mean {hint[0]!r}?)" if hint else "")
                + f"; terms: {', '.join(TERMS)}"
            )
        if not (math.isfinite(w) and w > 0):
            raise ScenarioError(f"--objective {text}: weight of {name} must be > 0, got {w:g}")
        if any(n == name for _, n in terms):
            raise ScenarioError(f"--objective {text}: {name} appears twice")
        terms.append((w, name))
    if not math.isfinite(sum(w for w, _ in terms)):
        raise ScenarioError(
            f"--objective {text}: the weights add up to more than a float holds; every "
            "objective would overflow to infinity"
        )
    return Objective(text.strip(), tuple(terms))


def term_of(row: Mapping[str, Any], name: str) -> float:
    """The value of term ``name`` on one result row (NaN if a column is missing)."""
    vals = []
    for col in TERMS[name][0]:
        v = row.get(col)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return math.nan
        vals.append(abs(float(v)))
    return max(vals)
