"""A plugin controller is untrusted code: :class:`GuardedController` stands between it and
the step loop.

Whatever a plugin's ``compute`` does wrong (raises, calls ``sys.exit``, returns ``None``, a
number, a string, a torque of three entries, a non-finite torque or tracking error), the
guard turns it into one exception, :class:`PluginFailure`, that names the plugin, the
control step and the time, and says what went wrong. The step loop's driver ends the run
there as failed, keeping the steps run before it (:func:`wmr_mujoco.sim.simulate`). Only
``KeyboardInterrupt`` passes through: Ctrl-C is the user's, not the plugin's.

A plugin that cannot be loaded or built (an entry point to a missing module, a factory that
raises or returns something that is not a controller) is :class:`PluginError`, bad input
found before the run: :func:`~wmr_mujoco.control.registry.make_controller` raises it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any

from wmr_mujoco.control.protocol import Controller, ControlOutput
from wmr_mujoco.reference import ReferenceSample

#: The fields of :class:`ControlOutput` and how many numbers each holds.
_SHAPES: dict[str, int] = {
    "tau": 2,
    "tau_eq": 2,
    "tau_fb": 2,
    "tau_comp": 2,
    "e": 3,
    "v_star": 2,
    "v_star_dot": 2,
    "s": 2,
    "d_hat": 1,
    "tau_d_hat": 2,
}
#: The fields that must be finite: what the plant receives and what the metrics judge. The
#: others (the parts of the torque, the estimates) may be NaN for "not computed".
_FINITE = ("tau", "e")


class PluginError(ValueError):
    """A controller plugin that cannot be loaded or built: the message names the plugin
    and what failed (bad input, exit code 2)."""


class PluginFailure(Exception):  # noqa: N818 (the name the step loop's driver catches)
    """A plugin controller failed during a run.

    Attributes:
        plugin: the plugin's name (``controller.type``).
        step: the control step at which it failed (0 is the first).
        t: the time of that step (s).
        reason: what it did, in words.
    """

    def __init__(self, plugin: str, step: int, t: float, reason: str) -> None:
        self.plugin = plugin
        self.step = step
        self.t = t
        self.reason = reason
        super().__init__(
            f"controller plugin {plugin!r} failed at control step {step} (t = {t:.6g} s): {reason}"
        )

    def __reduce__(self) -> tuple[Callable[..., PluginFailure], tuple[Any, ...]]:
        # Travels back from a pool or Dask worker as itself.
        return (PluginFailure, (self.plugin, self.step, self.t, self.reason))


def describe(value: Any, limit: int = 60) -> str:
    """``value`` for a message: its type and a short repr (``None``, ``a float 3.0``)."""
    if value is None:
        return "None"
    text = repr(value)
    if len(text) > limit:
        text = text[: limit - 4] + " ..."
    return f"a {type(value).__name__} {text}"


def raised(exc: BaseException) -> str:
    """What a call did that ended in ``exc``: ``raised ExceptionType: message``, or
    ``called sys.exit(0)``."""
    if isinstance(exc, SystemExit):
        return f"called sys.exit({exc.code!r})"
    text = " ".join(str(exc).split())
    return f"raised {type(exc).__name__}: {text}" if text else f"raised {type(exc).__name__}"


def _numbers(name: str, value: Any, n: int) -> tuple[float, ...]:
    """``value`` as ``n`` floats, or ``ValueError`` saying what it is instead."""
    items = (value,) if n == 1 else value
    if n > 1 and (isinstance(value, (str, bytes)) or not hasattr(value, "__len__")):
        raise ValueError(f"{name} is {describe(value)}, not {n} numbers")
    if len(items) != n:
        raise ValueError(f"{name} has {len(items)} entries, not {n}: {describe(value)}")
    out = []
    for x in items:
        if isinstance(x, bool) or not isinstance(x, numbers.Real):
            raise ValueError(f"{name} holds {describe(x)}, not a number")
        try:
            out.append(float(x))
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{name} holds {describe(x)}, not a number") from None
    if name in _FINITE and not all(math.isfinite(x) for x in out):
        raise ValueError(f"{name} is not finite: {tuple(out)}")
    return tuple(out)


def checked_output(out: Any) -> ControlOutput:
    """``out`` as a :class:`ControlOutput` of floats, or ``ValueError`` saying why not."""
    if not isinstance(out, ControlOutput):
        raise ValueError(f"compute() returned {describe(out)}, not a ControlOutput")
    fields: dict[str, Any] = {}
    for name, n in _SHAPES.items():
        values = _numbers(name, getattr(out, name), n)
        fields[name] = values[0] if n == 1 else values
    return ControlOutput(**fields)


class GuardedController:
    """A plugin controller behind a guard (module docstring); a :class:`Controller` itself.

    Args:
        plugin: the object the plugin's factory returned.
        name: the plugin's name as the scenario gives it (``controller.type``).
    """

    def __init__(self, plugin: Controller, name: str) -> None:
        self.plugin = plugin
        self.name = name
        self._dt = 0.0
        self._step = 0
        self._reset_failed: str | None = None

    def reset(self, dt: float) -> None:
        """The plugin's ``reset``; should it fail, the run fails at its first step (the
        step loop's driver takes failures there, with the rows run so far)."""
        self._dt = float(dt)
        self._step = 0
        self._reset_failed = None
        try:
            self.plugin.reset(dt)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # SystemExit too: a plugin does not end the process
            self._reset_failed = f"reset() {raised(exc)}"

    def compute(self, t: float, pose: Any, v: Any, ref: ReferenceSample) -> ControlOutput:
        """The plugin's output for control step ``self._step``, checked; or
        :class:`PluginFailure`."""
        step = self._step
        if self._reset_failed is not None:
            raise PluginFailure(self.name, step, t, self._reset_failed)
        try:
            out = self.plugin.compute(t, pose, v, ref)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            raise PluginFailure(self.name, step, t, f"compute() {raised(exc)}") from exc
        try:
            clean = checked_output(out)
        except ValueError as exc:
            raise PluginFailure(self.name, step, t, str(exc)) from None
        self._step = step + 1
        return clean

    def adaptive_state(self) -> dict[str, object]:
        """The plugin's adaptive state, or what went wrong asking for it (for inspection
        only: it does not end a run)."""
        try:
            state = self.plugin.adaptive_state()
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            return {"error": f"adaptive_state() {raised(exc)}"}
        return dict(state) if isinstance(state, dict) else {"value": describe(state)}
