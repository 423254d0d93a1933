"""The one choice the laws branch on as a code: the ``d_hat`` law of eq. 10 (a scenario writes
its lower-case name).

The laws that change the structure of the computation (the feedback term, the realisation of
eq. 22, the torque loop itself) are types of their own (:mod:`.sliding`), not codes; eq. 10's
variants differ by a sign and a hold, which a code states as plainly."""

from __future__ import annotations

from enum import IntEnum


class DHatLaw(IntEnum):
    """The adaptation law of ``d_hat`` (eq. 10; ``docs/errata.md#eq-10-sign``)."""

    CORRECTED = 0
    """``d_hat' = (u_r cos e3 - u)(1 - cos e3) - u_r sin^2 e3``: what eq. 11 needs (default)."""
    PRINTED = 1
    """Eq. 10 as printed, ``+ u_r sin^2 e3``: runs away when started above the true ``d``."""
    FIXED = 2
    """``d_hat`` held at its initial value: a non-adaptive kinematic loop."""


def code_name(code: IntEnum) -> str:
    """The name a scenario writes for ``code``: ``DHatLaw.CORRECTED`` -> ``"corrected"``."""
    return code.name.lower()


def names(enum: type[IntEnum]) -> tuple[str, ...]:
    """Every scenario name of an enum, in code order."""
    return tuple(code_name(m) for m in enum)


def parse(enum: type[IntEnum], name: str) -> IntEnum:
    """The member whose scenario name is ``name`` (``ValueError`` listing the valid names)."""
    for member in enum:
        if code_name(member) == name:
            return member
    raise ValueError(f"expected one of {list(names(enum))}, got {name!r}")
