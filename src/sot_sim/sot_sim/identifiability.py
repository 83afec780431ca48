"""Identifiability: which tasks of a simulated stack leave a trace in its motion (the benchmarks' truth)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from task_recognition.pool import TaskPool

from .scenario_model import ScenarioRun, ScenarioSet, TargetKind, TargetSpec, TaskSpec
from .scenario_simulation import simulate_scenario

IDENTIFIABILITY_TOLERANCE_RAD = 1e-4  # max |Δq| below which removing a task "does not change the motion"


@dataclass(frozen=True)
class IdentifiabilityCheck:
    """Whether removing ``task`` from the stack changes the motion (max |Δq| over the actuated joints [rad])."""

    task: str
    max_joint_change_rad: float
    identifiable: bool


def identifiable_tasks(
    run: ScenarioRun,
    pool: TaskPool,
    scenarios: ScenarioSet | None = None,
    tolerance_rad: float = IDENTIFIABILITY_TOLERANCE_RAD,
) -> list[IdentifiabilityCheck]:
    """For each task of ``run``'s stack: re-simulate without it (other targets unchanged) and compare.

    A task whose removal changes no joint by more than ``tolerance_rad`` over the motion leaves no trace in
    it and cannot be recognised from it.
    """
    scenario = run.scenario
    targets = {gt.name: gt.target for gt in run.ground_truth}
    duration = float(run.result.times_s[-1])
    rate = 1.0 / float(run.result.times_s[1] - run.result.times_s[0])
    q0 = run.result.configurations[0]
    root = pool.robot.root_nq
    checks = []
    for name in scenario.task_names:
        reduced = replace(
            scenario,
            stack=tuple(TaskSpec(s.task, s.gain, TargetSpec(TargetKind.ABSOLUTE, tuple(targets[s.task])))
                        for s in scenario.stack if s.task != name),
            duration_s=duration,
            rate_hz=rate,
        )
        if reduced.stack:
            other = simulate_scenario(reduced, pool, scenarios, q0=q0, duration_s=duration, rate_hz=rate)
            change = float(np.max(np.abs(other.result.configurations[:, root:] - run.result.configurations[:, root:])))
        else:
            change = float(np.max(np.abs(run.result.configurations[:, root:] - q0[root:])))
        checks.append(IdentifiabilityCheck(name, change, change >= tolerance_rad))
    return checks
