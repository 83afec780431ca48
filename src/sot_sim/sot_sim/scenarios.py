"""Scenarios of the simulated stack of tasks: the nine motions of the paper's Table I, and random stacks.

One import for every scenario job, each in its own module: the data model (:mod:`sot_sim.scenario_model`), the
file format and loading (:mod:`sot_sim.scenario_loader`), target resolution (:mod:`sot_sim.scenario_targets`),
simulation (:mod:`sot_sim.scenario_simulation`), identifiability (:mod:`sot_sim.identifiability`) and random
stacks (:mod:`sot_sim.random_stacks`).
"""

from __future__ import annotations

from .identifiability import IDENTIFIABILITY_TOLERANCE_RAD, IdentifiabilityCheck, identifiable_tasks
from .random_stacks import random_scenarios, random_stack, random_task_specs
from .scenario_loader import load_scenarios
from .scenario_model import (DEFAULT_DURATION_S, DEFAULT_HOLD_GAIN, DEFAULT_RATE_HZ, GAIN_RANGE, GroundTruthTask, Scenario,
                             ScenarioRun, ScenarioSet, TargetKind, TargetSpec, TaskSpec)
from .scenario_simulation import build_stack, simulate_scenario
from .scenario_targets import resolve_target

__all__ = [
    "DEFAULT_DURATION_S",
    "DEFAULT_HOLD_GAIN",
    "DEFAULT_RATE_HZ",
    "GAIN_RANGE",
    "IDENTIFIABILITY_TOLERANCE_RAD",
    "GroundTruthTask",
    "IdentifiabilityCheck",
    "Scenario",
    "ScenarioRun",
    "ScenarioSet",
    "TargetKind",
    "TargetSpec",
    "TaskSpec",
    "build_stack",
    "identifiable_tasks",
    "load_scenarios",
    "random_scenarios",
    "random_stack",
    "random_task_specs",
    "resolve_target",
    "simulate_scenario",
]
