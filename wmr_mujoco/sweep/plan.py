"""What a batch runs: ``--vary`` specs, the validated run plan, run ids and seeds.

Specs (``--vary KEY=SPEC``, any scenario key):

- ``START:STOP:N``: N evenly spaced values, both ends included (``N = 1`` needs
  ``START == STOP``). Integral ends and steps give integers, so integer keys
  (``sim.seed``) can be swept too.
- ``v1,v2,...``: a list of TOML values (bare words are strings: ``asmc,smc``).
- ``uniform(A,B)`` and ``normal(MU,SIGMA)``: Monte-Carlo, with ``--samples N``.

Grid and list keys form a cross product (in ``--vary`` order, the last key varying
fastest). Monte-Carlo keys are sampled jointly: ``N`` samples, drawn from
``numpy.random.default_rng(--seed)`` key by key in ``--vary`` order (``N`` draws per key).
Mixing both gives the cross product of the grid with the same ``N`` samples (common random
numbers: every grid point sees the same parameter draws).

A run is named by its overrides alone (:func:`run_id`); its ``sim.seed`` is a hash of the
batch seed and those overrides (:func:`run_seed`) unless ``sim.seed`` is itself varied, so
a row depends neither on the executor, nor on the worker count, nor on the order in which
runs finish.

A plan is bounded and checked whole before anything runs, without building every run's
scenario: a plan of more than ``max_runs`` runs (:data:`MAX_RUNS`, ``--max-runs``) is
refused before a value is drawn; each distinct value of each varied key is checked once,
against the base scenario; the checks that read several keys together
(:data:`wmr_mujoco.config.JOINT_CHECKS`: the robot's plausibility, the periods, the
reference and the run's memory...) are made on the combinations of the varied keys each
reads, and no other; the robot's checks take those of its numbers as arrays
(:attr:`~wmr_mujoco.config.JointCheck.columns`), so that a 10^6-run mass-by-inertia sweep is
checked in well under a second. The plan (:class:`Plan`) holds the distinct values, not the runs: a
run (:class:`RunPlan`) is made when it is asked for, and its scenario when the job reads it,
in the worker.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import re
import tomllib
from array import array
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, overload

import numpy as np

from wmr_mujoco.config import (
    JOINT_CHECKS,
    FailedAt,
    JointCheck,
    NotColumnwise,
    OverrideChecker,
    Scenario,
    ScenarioError,
    parse_set,
)
from wmr_mujoco.config.limits import MAX_NESTING
from wmr_mujoco.keys import FINITE

SpecKind = Literal["grid", "list", "uniform", "normal"]

MAX_RUNS = 100_000
"""The most runs a batch may plan unless told otherwise (``--max-runs N``,
``BatchOptions.max_runs``): a day of 1 s runs on a 2-core machine."""


@dataclass(frozen=True)
class VarySpec:
    """One ``--vary KEY=SPEC``.

    Attributes:
        text: the spec as typed (``KEY=SPEC``), used in every message about it.
        key: the dotted scenario key.
        kind: ``grid``, ``list``, ``uniform`` or ``normal``.
        values: the values of a grid or list (empty for Monte-Carlo).
        params: ``(A, B)`` of uniform, ``(MU, SIGMA)`` of normal (empty otherwise).
    """

    text: str
    key: str
    kind: SpecKind
    values: tuple[Any, ...] = ()
    params: tuple[float, ...] = ()

    @property
    def monte_carlo(self) -> bool:
        """Whether the values are drawn (``uniform``, ``normal``) rather than listed."""
        return self.kind in ("uniform", "normal")


_NUM = r"\s*([-+0-9.eEinfatyINFATY_]+)\s*"
_MC_RE = re.compile(rf"^(uniform|normal)\({_NUM},{_NUM}\)$")


def _bad(text: str, why: str) -> ScenarioError:
    return ScenarioError(f"--vary {text}: {why}")


def _float(text: str, raw: str, what: str) -> float:
    return FINITE.read(f"--vary {text}: {what}", raw)


def _is_int(raw: str) -> bool:
    return re.fullmatch(r"\s*[-+]?\d+\s*", raw) is not None


def parse_vary(item: str, *, max_runs: int = MAX_RUNS) -> VarySpec:
    """Parse ``KEY=SPEC``; a malformed spec raises :class:`ScenarioError` naming it, and so
    does a grid of more than ``max_runs`` points (refused before any is made).

    The key itself is checked later, against the scenario (:func:`plan_runs`).
    """
    text = item.strip()
    if "=" not in text:
        raise _bad(text, "expected KEY=SPEC")
    key, spec = (s.strip() for s in text.split("=", 1))
    if not key:
        raise _bad(text, "empty key")
    if not spec:
        raise _bad(text, "empty spec (START:STOP:N, v1,v2,..., uniform(A,B) or normal(MU,SIGMA))")
    head = spec.split("(", 1)[0].strip().lower()
    if head in ("uniform", "normal"):
        return _monte_carlo(text, key, spec, head)
    if ":" in spec and not spec.startswith(("[", '"', "'")):
        return _grid(text, key, spec, max_runs)
    values = _parse_list(text, spec)
    seen: set[Any] = set()
    for v in values:
        if (h := _hashable(v)) in seen:
            raise _bad(text, f"value {v!r} is repeated (it would run the same case twice)")
        seen.add(h)
    return VarySpec(text, key, "list", values=tuple(values))


def _hashable(v: Any) -> Any:
    """``v`` as a hashable value that is equal where ``v`` is (lists as tuples, tables as
    sorted items), so that repeats are found in a set, as ``==`` would find them."""
    if isinstance(v, dict):
        return ("table", tuple(sorted((k, _hashable(x)) for k, x in v.items())))
    if isinstance(v, list):
        return ("list", tuple(_hashable(x) for x in v))
    return v


def _monte_carlo(text: str, key: str, spec: str, head: str) -> VarySpec:
    m = _MC_RE.match(spec)
    if m is None:
        arg = "A,B" if head == "uniform" else "MU,SIGMA"
        raise _bad(text, f"expected {head}({arg})")
    # + 0.0: -0 is 0 here (numpy's generators refuse a high or a scale with its sign bit set)
    a = _float(text, m.group(2), "first argument") + 0.0
    b = _float(text, m.group(3), "second argument") + 0.0
    if head == "uniform":
        if b < a:
            raise _bad(text, f"uniform(A,B) needs B >= A, got A = {a:g}, B = {b:g}")
        return VarySpec(text, key, "uniform", params=(a, b))
    if b < 0:
        raise _bad(text, f"normal(MU,SIGMA) needs SIGMA >= 0, got {b:g}")
    return VarySpec(text, key, "normal", params=(a, b))


def _grid(text: str, key: str, spec: str, max_runs: int) -> VarySpec:
    parts = spec.split(":")
    if len(parts) != 3:
        raise _bad(text, "expected START:STOP:N")
    start = _float(text, parts[0], "START")
    stop = _float(text, parts[1], "STOP")
    if not _is_int(parts[2]):
        raise _bad(text, f"N: expected a whole number, got {parts[2].strip()!r}")
    n = int(parts[2])
    if n < 1:
        raise _bad(text, f"N must be >= 1, got {n}")
    if n == 1 and start != stop:
        raise _bad(text, "START:STOP:1 cannot include both ends; use a list or N >= 2")
    if n > max_runs:
        raise _bad(text, f"{n:,} values, more than {too_many(max_runs)}")
    if n == 1:
        return VarySpec(text, key, "grid", values=(int(parts[0]) if _is_int(parts[0]) else start,))
    values: list[Any] = np.linspace(start, stop, n).tolist()
    # Integral ends and step give integers, so integer keys (sim.seed) can be swept; the
    # ends read as integers, exactly (2^63 - 1 is not a float).
    if _is_int(parts[0]) and _is_int(parts[1]):
        first, last = int(parts[0]), int(parts[1])
        if (last - first) % (n - 1) == 0:
            step = (last - first) // (n - 1)
            values = [first + i * step for i in range(n)]
    return VarySpec(text, key, "grid", values=tuple(values))


def too_many(max_runs: int, what: str = "a batch") -> str:
    """The end of the message that refuses a plan too large: the limit and its flag."""
    return f"the limit of {max_runs:,} runs of {what} (raise it with --max-runs N)"


def _parse_list(text: str, spec: str) -> list[Any]:
    """``v1,v2,...`` as a TOML array (so ``[1,2],[3,4]`` and quoted strings work), else
    item by item with ``--set`` rules (bare words are strings)."""
    try:
        values = tomllib.loads(f"v = [{spec}]")["v"]
    except RecursionError:  # the parser recurses once per nested array or inline table
        raise _bad(text, f"a value nested more than {MAX_NESTING} deep") from None
    except tomllib.TOMLDecodeError:
        values = []
        for raw in spec.split(","):
            if not raw.strip():
                raise _bad(text, "empty item in the list") from None
            try:
                values.append(parse_set(f"v={raw}")[1])
            except ScenarioError:
                raise _bad(text, f"cannot parse list item {raw.strip()!r}") from None
    if not values:
        raise _bad(text, "empty list")
    return list(values)


# --------------------------------------------------------------------------- the plan
class _LazyScenario:
    """The ``scenario`` of a :class:`RunPlan`: as given, or made from its ``base`` when
    first read (in the worker, for a batch's runs) and kept."""

    def __get__(self, plan: Any, owner: Any = None) -> Any:
        if plan is None:  # the field's default
            return None
        scn = plan.__dict__.get("_scenario")
        if scn is None and plan.base is not None:
            scn = plan.base.with_overrides({**plan.overrides, "sim.seed": plan.seed})
            plan.__dict__["_scenario"] = scn
        return scn

    def __set__(self, plan: Any, value: Any) -> None:
        plan.__dict__["_scenario"] = None if isinstance(value, _LazyScenario) else value


@dataclass(frozen=True)
class RunPlan:
    """One run of a batch.

    Attributes:
        index: position in the batch (cross-product order, then sample), the CSV order.
        run_id: 12 hex digits, a hash of ``overrides``: stable across executors and resumes.
        overrides: dotted key -> validated value, in ``--vary`` order.
        seed: the run's ``sim.seed``.
        scenario: the run's scenario (the batch's, with ``overrides`` and ``seed``): what the
            job runs. Given, or made from ``base`` when first read; a plan travels to its
            worker without it. Not part of the plan's identity.
        base: the batch's scenario that ``scenario`` is made from (when not given).
    """

    index: int
    run_id: str
    overrides: dict[str, Any]
    seed: int
    scenario: Scenario = field(default=_LazyScenario(), compare=False, repr=False)  # type: ignore[assignment]
    base: Scenario | None = field(default=None, compare=False, repr=False)

    def __getstate__(self) -> dict[str, Any]:
        # What a worker receives: the scenario is made there when it can be.
        state = dict(self.__dict__)
        if state.get("base") is not None:
            state.pop("_scenario", None)
        return state

    @property
    def steps(self) -> int:
        """Physics steps the run simulates (``sim.duration / sim.dt``)."""
        return round(self.scenario.sim.duration / self.scenario.sim.dt)


def canonical_json(obj: Any) -> str:
    """``obj`` as compact JSON with sorted keys: what run ids and seeds hash."""
    # repr for what JSON cannot hold (a TOML date): such a value is refused by validation,
    # but naming the run must not crash first.
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=repr)


def run_id(overrides: Mapping[str, Any]) -> str:
    """A stable id of a run: the first 12 hex digits of SHA-256 of its sorted overrides."""
    return hashlib.sha256(canonical_json(dict(overrides)).encode()).hexdigest()[:12]


def run_seed(batch_seed: int, overrides: Mapping[str, Any]) -> int:
    """The run's ``sim.seed``: a hash of the batch seed and the run's overrides, < 2**31."""
    digest = hashlib.sha256(canonical_json([batch_seed, dict(overrides)]).encode()).digest()
    return int.from_bytes(digest[:4], "big") & 0x7FFF_FFFF


def get_dotted(table: Mapping[str, Any], key: str) -> Any:
    """The value at dotted ``key`` in a resolved scenario table (list items by index)."""
    node: Any = table
    for part in key.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def _canonical_value(scn: Scenario, key: str, value: Any) -> Any:
    """The value as the validated scenario holds it when that is a plain retyping
    (``15`` -> ``15.0`` for a float key), so ``15`` and ``15.0`` are the same run."""
    try:
        resolved = get_dotted(scn.table, key)
    except (KeyError, IndexError, ValueError, TypeError):
        return value
    if isinstance(resolved, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _spec_values(spec: VarySpec, samples: int | None, rng: np.random.Generator) -> list[Any]:
    if not spec.monte_carlo:
        return list(spec.values)
    assert samples is not None
    a, b = spec.params
    draws = rng.uniform(a, b, samples) if spec.kind == "uniform" else rng.normal(a, b, samples)
    return [float(x) for x in draws]


def overlapping(a: str, b: str) -> bool:
    """Whether the dotted keys ``a`` and ``b`` name the same value or one lies in the other
    (``controller.torque.K`` and ``controller.torque.K.0``): setting both, one overwrites
    the other."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _check_specs(specs: Sequence[VarySpec], samples: int | None, seed: int) -> None:
    if not specs:
        raise ScenarioError("wmr batch needs at least one --vary KEY=SPEC")
    for i, s in enumerate(specs):  # the first spec of a clash is named
        for t in (*specs[:i], *specs[i + 1 :]):
            if overlapping(s.key, t.key):
                also = f"lies in or holds {t.key}, also varied"
                raise _bad(s.text, f"{s.key} {'is varied twice' if s.key == t.key else also}")
    mc = [s for s in specs if s.monte_carlo]
    if mc and samples is None:
        raise _bad(mc[0].text, "a Monte-Carlo spec needs --samples N")
    if samples is not None:
        if not mc:
            raise ScenarioError(
                f"--samples {samples}: no Monte-Carlo --vary spec (uniform(A,B), normal(MU,SIGMA))"
            )
        if samples < 1:
            raise ScenarioError(f"--samples {samples}: must be >= 1")
    if seed < 0:
        raise ScenarioError(f"--seed {seed}: must be >= 0")


def plan_size(specs: Sequence[VarySpec], samples: int | None) -> int:
    """How many runs ``specs`` make: the grid and list sizes multiplied, times ``samples``
    when a spec is Monte-Carlo (an exact integer, however large)."""
    n = math.prod(len(s.values) for s in specs if not s.monte_carlo)
    return n * (samples or 1) if any(s.monte_carlo for s in specs) else n


def check_size(specs: Sequence[VarySpec], samples: int | None, max_runs: int) -> int:
    """:func:`plan_size`, or :class:`ScenarioError` giving the count, its factors and the
    flag that raises the limit when it exceeds ``max_runs``."""
    if max_runs < 1:
        raise ScenarioError(f"--max-runs {max_runs}: must be >= 1")
    n = plan_size(specs, samples)
    if n <= max_runs:
        return n
    factors = [f"{len(s.values):,} {s.key}" for s in specs if not s.monte_carlo]
    if any(s.monte_carlo for s in specs):
        factors.append(f"{samples:,} samples")
    raise ScenarioError(
        f"a plan of {n:,} runs ({' x '.join(factors)}), more than {too_many(max_runs)}"
    )


def plan_runs(
    base: Scenario,
    specs: Sequence[VarySpec],
    *,
    samples: int | None,
    seed: int,
    max_runs: int = MAX_RUNS,
) -> Plan:
    """The runs of the batch, checked whole before anything runs (module docstring).

    Raises :class:`ScenarioError` naming the spec for a bad key or value, for values that
    clash together (``sim.dt`` against ``sim.control_dt``; the message names the
    combination), for a Monte-Carlo spec without ``samples`` or ``samples`` without one,
    for two specs of one key, for two runs that are the same case, and for more than
    ``max_runs`` runs (before any sample is drawn).
    """
    _check_specs(specs, samples, seed)
    check_size(specs, samples, max_runs)
    rng = np.random.default_rng(seed)
    values = {  # (Monte-Carlo samples are floats already)
        s.key: _spec_values(s, samples, rng)
        if s.monte_carlo
        else [_canonical_value(base, s.key, v) for v in _spec_values(s, samples, rng)]
        for s in specs
    }
    plan = Plan(base, specs, values, samples=samples, seed=seed)
    _check_distinct(plan)
    _check_values(plan)
    return plan


class Plan(Sequence[RunPlan]):
    """The runs of a batch in order, each made when it is asked for.

    It holds the distinct values of each varied key (the Monte-Carlo samples included), not
    the runs: run ``i`` is ``i = grid_index * n_samples + sample``, ``grid_index`` the
    position in the cross product of the grid and list specs (in ``--vary`` order, the last
    fastest). Equal plans are plans of one definition.
    """

    def __init__(
        self,
        base: Scenario,
        specs: Sequence[VarySpec],
        values: Mapping[str, Sequence[Any]],
        *,
        samples: int | None,
        seed: int,
    ) -> None:
        self.base = base
        self.specs = tuple(specs)
        self.seed = seed
        self.values = {k: list(v) for k, v in values.items()}
        self.grid = tuple(s for s in self.specs if not s.monte_carlo)
        self.mc = tuple(s for s in self.specs if s.monte_carlo)
        self.n_samples = samples if self.mc and samples else 1
        self._sizes = [len(self.values[s.key]) for s in self.grid]
        self._len = math.prod(self._sizes) * self.n_samples

    def __len__(self) -> int:
        return self._len

    def overrides(self, index: int) -> dict[str, Any]:
        """The overrides of run ``index`` (0 <= index < len), in ``--vary`` order."""
        combo, sample = divmod(index, self.n_samples)
        chosen: dict[str, Any] = {}
        for s, size in zip(reversed(self.grid), reversed(self._sizes), strict=True):
            combo, i = divmod(combo, size)
            chosen[s.key] = self.values[s.key][i]
        for s in self.mc:
            chosen[s.key] = self.values[s.key][sample]
        return {s.key: chosen[s.key] for s in self.specs}

    def _run(self, index: int, overrides: dict[str, Any]) -> RunPlan:
        rseed = overrides.get("sim.seed", run_seed(self.seed, overrides))
        return RunPlan(index, run_id(overrides), overrides, int(rseed), base=self.base)

    @overload
    def __getitem__(self, index: int) -> RunPlan: ...
    @overload
    def __getitem__(self, index: slice) -> list[RunPlan]: ...
    def __getitem__(self, index: int | slice) -> RunPlan | list[RunPlan]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self._len))]
        i = index + self._len if index < 0 else index
        if not 0 <= i < self._len:
            raise IndexError(f"run {index} of a plan of {self._len}")
        return self._run(i, self.overrides(i))

    def __iter__(self) -> Iterator[RunPlan]:
        grid = [self.values[s.key] for s in self.grid]
        index = 0
        for combo in itertools.product(*grid):
            chosen = dict(zip((s.key for s in self.grid), combo, strict=True))
            for j in range(self.n_samples):
                chosen.update({s.key: self.values[s.key][j] for s in self.mc})
                yield self._run(index, {s.key: chosen[s.key] for s in self.specs})
                index += 1

    def without(self, recorded: Mapping[int, str]) -> Sequence[RunPlan]:
        """The runs not recorded yet, in order; the plan itself when there are none to
        leave out. ``recorded`` maps the plan index of each run a store holds to its run id:
        the store of a batch of this plan's definition (``--resume`` compares them), so a
        run is left out by its index, without naming every run of the plan.

        Raises:
            ScenarioError: a recorded index is outside the plan, or a recorded id is not
                the id of the plan's run there (checked on up to :data:`ID_CHECKS` of them,
                spread over the plan): the store is not of this plan.
        """
        if not recorded:
            return self
        n = len(self)
        wrong = sorted(i for i in recorded if not 0 <= i < n)
        if not wrong:
            indices = sorted(recorded)
            checked = {*indices[:: max(1, len(indices) // ID_CHECKS)], indices[-1]}
            wrong = [i for i in sorted(checked) if run_id(self.overrides(i)) != recorded[i]]
        if wrong:
            i = wrong[0]
            raise ScenarioError(
                f"run {i} of the store is not run {i} of this batch ({recorded[i]} recorded, "
                f"{'no such run' if not 0 <= i < n else run_id(self.overrides(i))} planned)"
            )
        keep = array("q", (i for i in range(n) if i not in recorded))
        return _Subset(self, keep)

    def _identity(self) -> tuple[Any, ...]:
        return (canonical_json(self.base.table), self.specs, self.n_samples, self.seed)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Plan):
            return self._identity() == other._identity()
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Plan({self._len} runs: {', '.join(s.text for s in self.specs)})"


class _Subset(Sequence[RunPlan]):
    """Some runs of a :class:`Plan`, by index (8 bytes a run)."""

    def __init__(self, plan: Plan, indices: array[int]) -> None:
        self.plan = plan
        self.indices = indices

    def __len__(self) -> int:
        return len(self.indices)

    @overload
    def __getitem__(self, index: int) -> RunPlan: ...
    @overload
    def __getitem__(self, index: slice) -> list[RunPlan]: ...
    def __getitem__(self, index: int | slice) -> RunPlan | list[RunPlan]:
        if isinstance(index, slice):
            return [self.plan[i] for i in self.indices[index]]
        return self.plan[self.indices[index]]

    def __iter__(self) -> Iterator[RunPlan]:
        for i in self.indices:
            yield self.plan[i]


def _check_distinct(plan: Plan) -> None:
    """No two runs of the same case: within each grid or list spec the values differ (as
    run ids see them), and so do the Monte-Carlo samples (all their keys together)."""
    for s in plan.grid:
        first: dict[str, int] = {}
        for i, v in enumerate(plan.values[s.key]):
            j = first.setdefault(canonical_json(v), i)
            if j != i:
                raise _bad(
                    s.text, f"values {j} and {i} are the same case {v!r} (it would run twice)"
                )
    if plan.mc:
        # The samples are floats: equal as run ids see them when their bits are.
        bits = np.column_stack([np.asarray(plan.values[s.key], np.float64) for s in plan.mc])
        bits = bits.view(np.uint64)
        order = np.lexsort(bits.T[::-1])  # stable: equal cases stay in sample order
        ranked = bits[order]
        starts = np.ones(len(order), dtype=bool)  # where a case begins in that order
        starts[1:] = np.any(ranked[1:] != ranked[:-1], axis=1)
        repeats = np.flatnonzero(~starts)
        if repeats.size:
            head = np.maximum.accumulate(np.where(starts, np.arange(len(order)), 0))
            at = repeats[np.argmin(order[repeats])]  # the first sample that repeats one
            j, k = int(order[at]), int(order[head[at]])
            case = {s.key: plan.values[s.key][j] for s in plan.mc}
            names = " ".join(f"--vary {s.text}" for s in plan.mc)
            raise ScenarioError(
                f"{names}: samples {k} and {j} are the same case {case} (it would run twice)"
            )


def _check_values(plan: Plan) -> None:
    """Every run's scenario valid, checked without making them.

    A run is valid when each of its values passes its key's own check and each check of
    values together (:data:`~wmr_mujoco.config.JOINT_CHECKS`) passes on its table. A joint
    check reads only its keys, so it is made on the combinations of the varied keys it
    reads (the others at their base values, which the valid base scenario passes): once per
    distinct value when it reads one varied key, on the cross product when it reads several,
    not at all when it reads none; as arrays where it takes them (:func:`_check_columns`).
    Varied keys that only the whole validation covers are validated whole on the
    combinations of every varied key linked to them through a joint check, so that no
    value is ever judged against a base value its runs do not have.
    """
    checker = OverrideChecker(plan.base)
    whole = _whole_groups(plan, checker)
    in_whole = {s.key for group in whole for s in group}
    for s in plan.specs:  # each distinct value by its key's own check
        if checker.has_own_check(s.key):
            if s.monte_carlo and checker.checks_an_interval(s.key) and _ends_pass(plan, s, checker):
                continue  # a range: every sample between the two ends passes
            for i, v in _distinct(plan, s):
                try:
                    checker.check({s.key: v}, ())
                except ScenarioError as exc:
                    raise _blame(s, i, exc) from None
    for joint in JOINT_CHECKS:
        read = tuple(s for s in plan.specs if joint.reads(s.key))
        if read and joint.check is not None and not in_whole & {s.key for s in read}:
            check = functools.partial(checker.check, checks=[joint])
            try:
                _check_columns(plan, read, checker, joint, check)
            except NotColumnwise:
                _check_combinations(plan, read, check)
    for group in whole:
        _check_combinations(plan, group, plan.base.with_overrides)


def _ends_pass(plan: Plan, spec: VarySpec, checker: OverrideChecker) -> bool:
    """Whether the smallest and the largest of a Monte-Carlo spec's samples pass its key's
    own check (else the samples are checked in order, for the first refused one)."""
    samples = np.asarray(plan.values[spec.key], np.float64)
    for i in {int(np.argmin(samples)), int(np.argmax(samples))}:
        try:
            checker.check({spec.key: plan.values[spec.key][i]}, ())
        except ScenarioError:
            return False
    return True


def _whole_groups(plan: Plan, checker: OverrideChecker) -> list[tuple[VarySpec, ...]]:
    """The varied keys that need the whole validation, each with every varied key a chain
    of joint checks links it to (in ``--vary`` order; one group per linked set)."""
    links = {s.key: {s.key} for s in plan.specs}
    for joint in JOINT_CHECKS:
        read = {s.key for s in plan.specs if joint.reads(s.key)}
        merged = set().union(*(links[k] for k in read)) if read else set()
        for k in merged:
            links[k] = merged
    groups: list[tuple[VarySpec, ...]] = []
    seen: set[str] = set()
    for s in plan.specs:
        if s.key in seen or not any(checker.needs_whole(k) for k in links[s.key]):
            continue
        seen |= links[s.key]
        groups.append(tuple(t for t in plan.specs if t.key in links[s.key]))
    return groups


def _distinct(plan: Plan, spec: VarySpec) -> Iterator[tuple[int, Any]]:
    """``(index, value)`` of each distinct value of ``spec`` (as run ids see them)."""
    seen: set[str] = set()
    for i, v in enumerate(plan.values[spec.key]):
        if (text := canonical_json(v)) not in seen:
            seen.add(text)
            yield i, v


def _check_combinations(
    plan: Plan, specs: Sequence[VarySpec], check: Callable[[dict[str, Any]], object]
) -> None:
    """``check`` on each combination of the values of ``specs`` that the plan's runs hold;
    its :class:`ScenarioError` blamed on the one spec, or on the combination."""
    if len(specs) == 1:
        (s,) = specs
        for i, v in _distinct(plan, s):
            try:
                check({s.key: v})
            except ScenarioError as exc:
                raise _blame(s, i, exc) from None
        return
    for combo in _combinations(plan, specs):
        try:
            check(combo)
        except ScenarioError as exc:
            raise _blame_combination(plan, specs, combo, exc) from None


ID_CHECKS = 64
"""Recorded runs whose id :meth:`Plan.without` compares with the plan's (``--resume``)."""

COLUMN_CHUNK = 1 << 16
"""Combinations a joint check takes at once as arrays (``_check_columns``): a few MB."""


def _check_columns(
    plan: Plan,
    specs: Sequence[VarySpec],
    checker: OverrideChecker,
    joint: JointCheck,
    check: Callable[[dict[str, Any]], object],
) -> None:
    """``joint`` on every combination of the values of ``specs`` (in the order of
    :func:`_combinations`), :data:`COLUMN_CHUNK` at a time as arrays; the first combination
    the arrays fail is checked alone by ``check``, which gives the message (and is the
    judge: should it pass, the search goes on after it).

    Raises:
        NotColumnwise: ``joint`` takes these keys one combination at a time.
    """
    if not {s.key for s in specs} <= joint.columns:
        raise NotColumnwise(joint.name)
    grid = [s for s in specs if not s.monte_carlo]
    mc = [s for s in specs if s.monte_carlo]
    shape = tuple(len(plan.values[s.key]) for s in grid)
    samples = plan.n_samples if mc else 1
    total = math.prod(shape) * samples
    arrays = {s.key: np.asarray(plan.values[s.key], dtype=np.float64) for s in specs}

    def indices(combination: Any) -> dict[str, Any]:
        """Index of each spec's value in ``combination`` (an index or an array of them)."""
        g, j = np.divmod(combination, samples)
        grid_indices = np.unravel_index(g, shape) if grid else ()
        return dict(zip((s.key for s in grid), grid_indices, strict=True)) | {s.key: j for s in mc}

    start = 0
    while start < total:
        stop = min(total, start + COLUMN_CHUNK)
        chunk = indices(np.arange(start, stop))
        try:
            checker.check_columns({k: arrays[k][i] for k, i in chunk.items()}, joint)
        except FailedAt as failed:
            at = start + failed.index
            where = {k: int(i) for k, i in indices(at).items()}
            combo = {s.key: plan.values[s.key][where[s.key]] for s in specs}
            try:
                check(combo)
            except ScenarioError as exc:
                if len(specs) == 1:
                    raise _blame(specs[0], where[specs[0].key], exc) from None
                raise _blame_combination(plan, specs, combo, exc) from None
            start = at + 1  # the arrays' verdict is not the judge: go on after it
            continue
        start = stop


def _blame_combination(
    plan: Plan, specs: Sequence[VarySpec], combo: dict[str, Any], exc: ScenarioError
) -> ScenarioError:
    """``exc`` about the runs with the values ``combo`` of ``specs``."""
    names = " ".join(f"--vary {s.text}" for s in specs)
    what = "run" if len(specs) == len(plan.specs) else "runs with"
    return ScenarioError(f"{names}: {what} {combo}: {exc}")


def _combinations(plan: Plan, specs: Sequence[VarySpec]) -> Iterator[dict[str, Any]]:
    """The distinct combinations of the values of ``specs`` that the plan's runs hold, in
    plan order: the cross product of the grid and list specs, times the samples of the
    Monte-Carlo ones."""
    grid = [s for s in specs if not s.monte_carlo]
    mc = [s for s in specs if s.monte_carlo]
    samples = range(plan.n_samples) if mc else range(1)
    for combo in itertools.product(*(plan.values[s.key] for s in grid)):
        chosen = dict(zip((s.key for s in grid), combo, strict=True))
        for j in samples:
            chosen.update({s.key: plan.values[s.key][j] for s in mc})
            yield {s.key: chosen[s.key] for s in specs}


def _blame(spec: VarySpec, sample: int, exc: ScenarioError) -> ScenarioError:
    """``exc`` about one value of ``spec`` (its sample index for Monte-Carlo)."""
    return _bad(spec.text, f"{f'sample {sample}: ' if spec.monte_carlo else ''}{exc}")


def definition_of(
    base: Scenario, specs: Sequence[VarySpec], *, samples: int | None, seed: int
) -> dict[str, Any]:
    """What makes two batches the same (``--resume`` compares it): the resolved scenario
    (``--set`` and ``--plant`` applied), the specs, ``--samples`` and ``--seed``. The
    executor, the worker count and ``--save-logs`` do not count."""
    return {
        "format": 1,
        "scenario": base.name,
        "scenario_toml": base.to_toml(),
        "vary": [s.text for s in specs],
        "samples": samples,
        "seed": seed,
    }
