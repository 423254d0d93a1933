"""Scenario configuration: the schema of every key (:mod:`~wmr_mujoco.config.schema`) and
loading, ``--set`` overrides, the :class:`Scenario` object and the bundled scenarios
(:mod:`~wmr_mujoco.config.scenario`).

::

    from wmr_mujoco import config
    scn = config.load("paper-disturbance", ["sim.duration=20"])
"""

from __future__ import annotations

from wmr_mujoco.config.limits import Limits
from wmr_mujoco.config.physics import after_the_end
from wmr_mujoco.config.plausibility import FailedAt, NotColumnwise
from wmr_mujoco.config.scenario import (
    JOINT_CHECKS,
    JointCheck,
    OverrideChecker,
    ReferenceSpec,
    Scenario,
    bundled_names,
    bundled_text,
    describe_bundled,
    from_table,
    load,
    parse_set,
    read_table,
    reference_for,
    set_dotted,
)
from wmr_mujoco.config.schema import SCHEMA, Field, ScenarioError, all_keys, key_docs

__all__ = [
    "JOINT_CHECKS",
    "SCHEMA",
    "FailedAt",
    "Field",
    "JointCheck",
    "Limits",
    "NotColumnwise",
    "OverrideChecker",
    "ReferenceSpec",
    "Scenario",
    "ScenarioError",
    "after_the_end",
    "all_keys",
    "bundled_names",
    "bundled_text",
    "describe_bundled",
    "from_table",
    "key_docs",
    "load",
    "parse_set",
    "read_table",
    "reference_for",
    "set_dotted",
]
