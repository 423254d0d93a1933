"""A payload on the chassis that changes the robot's dynamics during a run.

The payload is a box body of its own (free joint ``payload``) on the chassis's deck (the top
face of the drawn chassis box, a quarter wheel radius above the axle), in one of two modes:

- ``fixed``: welded to the chassis by the equality constraint ``payload_weld``. At
  :attr:`Payload.release` the step loop switches the weld off (MuJoCo's ``eq_active``);
  the payload does not collide with the chassis, so it falls to the ground and stays
  behind: the robot's mass drops by exactly the payload's mass.
- ``slide``: no weld; it rests on the deck (collision geom ``deck``, friction
  :attr:`Payload.friction`) and slides when the inertial force exceeds friction, or falls
  off the edge of the deck.

:func:`combined` gives the mass properties of chassis and payload together in the terms of
eq. 2 (``m_c``, ``d``, ``I_c`` and the ``m``, ``I`` of the whole robot), which is what the
analytic plant uses and what the log holds as the truth beside ``d_hat``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

from wmr_mujoco.keys import NON_NEGATIVE, choice, number, param, sized, vector
from wmr_mujoco.params import RobotParams

PayloadMode = Literal["fixed", "slide"]
PAYLOAD_MODES: tuple[PayloadMode, ...] = ("fixed", "slide")

DECK_HEIGHT_FRACTION = 0.25
"""Height of the deck above the axle (P0) as a fraction of the wheel radius ``r``: the top
of the drawn chassis box."""

DECK_WIDTH_FRACTION = 0.8
"""Half-width of the deck as a fraction of ``b`` (the drawn chassis box)."""

RIDING_TOLERANCE = 0.02
"""A sliding payload rides on the deck while its bottom is within this height (m) of it."""


@dataclass(frozen=True)
class Payload:
    """A payload box on the deck (module docstring), its position in the chassis frame from
    P0 at the start; a mass of 0 is no payload (the scenario's default)."""

    mass: float = param(0.0, number(0.0, hi=1.0e4), "payload mass ({unit}); 0 = no payload", "kg")
    position: tuple[float, float] = param(
        (0.0, 0.0),
        vector(2, broadcast=False),
        "payload centre (x, y) on the deck, chassis frame from P0",
        "m",
    )
    size: tuple[float, float, float] = param(
        (0.15, 0.15, 0.1), sized((3,), 0.0, 5.0), "payload half sizes (length, width, height)", "m"
    )
    mode: PayloadMode = param(
        "fixed",
        choice(PAYLOAD_MODES),
        "fixed (welded until payload.release) or slide (rests on the deck under friction)",
    )
    release: float = param(
        0.0,
        NON_NEGATIVE,
        "time the weld of a fixed payload is switched off ({unit}); 0 = never",
        "s",
    )
    friction: float = param(
        0.5, number(1e-3, hi=10.0), "payload-deck sliding friction (slide), 0.001 to 10"
    )

    @property
    def yaw_inertia(self) -> float:
        """Its yaw inertia about its own centre (kg m^2): a uniform box, ``m (a^2 + b^2) / 3``
        for half sizes ``a, b``."""
        a, b, _ = self.size
        return self.mass * (a * a + b * b) / 3.0

    def diaginertia(self) -> tuple[float, float, float]:
        """Principal inertias of the uniform box (kg m^2)."""
        a, b, c = self.size
        m = self.mass / 3.0
        return (m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b))

    @property
    def release_time(self) -> float:
        """When the weld goes off (s); infinite for never."""
        return self.release if self.mode == "fixed" and self.release > 0.0 else float("inf")


class MassProperties(NamedTuple):
    """The robot with its payload in the terms of eq. 2.

    Attributes:
        m: total mass (kg).
        I: yaw inertia about the vertical through P0 (kg m^2).
        d: distance from P0 forward to the centre of mass of chassis and payload (m): the
            ``d`` of eq. 2 that ``d_hat`` estimates.
        m_c: mass of chassis and payload (kg).
        I_c: their yaw inertia about their common centre of mass (kg m^2).
    """

    m: float
    I: float
    d: float
    m_c: float
    I_c: float


def combined(
    params: RobotParams, payload: Payload | None, position: tuple[float, float] | None = None
) -> MassProperties:
    """Mass properties of the robot carrying ``payload`` at ``position`` (chassis frame,
    default its start position); without a payload those of ``params``.

    The payload adds its mass at ``(x, y)``: ``m_c' = m_c + m_p``,
    ``d' = (m_c d + m_p x) / m_c'``, ``I = I_robot + I_p + m_p (x^2 + y^2)`` about P0, and
    ``I_c' = I - m_c' d'^2 - 2 m_w b^2 - 2 I_m``. The lateral offset ``y`` enters ``I`` only:
    eq. 2 has no lateral centre-of-mass offset.
    """
    if payload is None:
        return MassProperties(params.m, params.I, params.d, params.m_c, params.I_c)
    x, y = payload.position if position is None else position
    mp = payload.mass
    m_c = params.m_c + mp
    d = (params.m_c * params.d + mp * x) / m_c
    inertia = params.I + payload.yaw_inertia + mp * (x * x + y * y)
    I_c = inertia - m_c * d * d - 2.0 * params.m_w * params.b**2 - 2.0 * params.I_m
    return MassProperties(params.m + mp, inertia, d, m_c, I_c)


def deck_top(params: RobotParams) -> float:
    """Height of the deck above P0 (m)."""
    return DECK_HEIGHT_FRACTION * params.r


def add_payload(
    root: Any,
    chassis: Any,
    params: RobotParams,
    payload: Payload,
    *,
    timestep: float,
    deck_x: tuple[float, float],
) -> None:
    """Add the payload body (and the deck or the weld) to the ``dm_control.mjcf`` model
    ``root`` whose chassis body is ``chassis``; ``deck_x``: the deck's ``(rear, front)`` x."""
    a, b, c = payload.size
    x, y = payload.position
    z = params.r + deck_top(params) + c  # world height of its centre at qpos0
    slide = payload.mode == "slide"
    body = root.worldbody.add("body", name="payload", pos=(x, y, z))
    body.add("freejoint", name="payload")
    body.add("inertial", mass=payload.mass, pos=(0, 0, 0), diaginertia=payload.diaginertia())
    # It collides with the ground (contype 1); sliding, with the deck too (contype 2).
    body.add(
        "geom",
        name="payload",
        type="box",
        size=(a, b, c),
        contype=0,
        conaffinity=3 if slide else 1,
        condim=3,
        rgba=(0.9, 0.7, 0.1, 1.0),
        friction=(payload.friction, 0.0, 0.0),
    )
    if slide:
        rear, front = deck_x
        chassis.add(
            "geom",
            name="deck",
            type="box",
            contype=2,
            conaffinity=0,
            condim=3,
            group=3,
            pos=(0.5 * (front + rear), 0.0, 0.5 * deck_top(params)),
            size=(0.5 * (front - rear), DECK_WIDTH_FRACTION * params.b, 0.5 * deck_top(params)),
            friction=(payload.friction, 0.0, 0.0),
            rgba=(0, 0, 0, 0),
        )
    else:
        # As stiff as the contacts (2 steps, critically damped): the weld does not wobble.
        root.equality.add(
            "weld",
            name="payload_weld",
            body1="payload",
            body2="chassis",
            solref=(2.0 * timestep, 1.0),
        )


__all__ = [
    "DECK_HEIGHT_FRACTION",
    "DECK_WIDTH_FRACTION",
    "PAYLOAD_MODES",
    "RIDING_TOLERANCE",
    "MassProperties",
    "Payload",
    "PayloadMode",
    "add_payload",
    "combined",
    "deck_top",
]
