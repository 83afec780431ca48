"""The scenario data model: an ordered stack of pool tasks with gains and targets, and a simulated run of it.

A scenario is an ordered stack of pool tasks (highest priority first; the support constraint on the left sole
is always above it, implicitly), each with an exponential-decrease gain λ [1/s] (eq. 1) and a target, plus what
real stacks add (posture level, joint-limit handling, control rate). The file format is in
:mod:`sot_sim.scenario_loader`; simulation in :mod:`sot_sim.scenario_simulation`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from task_recognition.errors import ConfigError
from task_recognition.pool import TaskPool, load_pool
from task_recognition.stack import JointLimitMode, SimulationResult
from task_recognition.trajectory import JointTrajectory

DEFAULT_DURATION_S = 3.0
DEFAULT_RATE_HZ = 200.0
DEFAULT_HOLD_GAIN = 2.0  # [1/s]
GAIN_RANGE = (0.5, 5.0)  # [1/s] allowed gains (paper's motions use varied gains)


class TargetKind(enum.Enum):
    """How a task's target is obtained."""

    HOLD = "hold"
    ABSOLUTE = "absolute"
    RELATIVE = "relative"
    FINAL_OF = "final_of"


@dataclass(frozen=True)
class TargetSpec:
    """A target as written in the scenario file (resolved against the initial posture by :func:`build_stack`)."""

    kind: TargetKind
    values: tuple[float, ...] = ()  # ABSOLUTE
    offset: dict[str, Any] = field(default_factory=dict)  # RELATIVE, FINAL_OF (may be empty)
    scenario: str = ""  # FINAL_OF

    def to_dict(self) -> dict[str, Any]:
        if self.kind is TargetKind.HOLD:
            return {"hold": True}
        if self.kind is TargetKind.ABSOLUTE:
            return {"absolute": list(self.values)}
        if self.kind is TargetKind.RELATIVE:
            return {"relative": dict(self.offset)}
        out: dict[str, Any] = {"final_of": self.scenario}
        if self.offset:
            out["offset"] = dict(self.offset)
        return out


@dataclass(frozen=True)
class TaskSpec:
    """One level of a scenario's stack."""

    task: str
    gain: float  # [1/s]
    target: TargetSpec

    @property
    def hold(self) -> bool:
        return self.target.kind is TargetKind.HOLD


@dataclass(frozen=True)
class Scenario:
    """An ordered stack of tasks with gains and targets, simulated for ``duration_s`` at ``rate_hz``."""

    id: str
    stack: tuple[TaskSpec, ...]
    duration_s: float = DEFAULT_DURATION_S
    rate_hz: float = DEFAULT_RATE_HZ
    description: str = ""
    source: str = "scenario"
    posture_gain: float | None = None  # [1/s] lowest-priority posture level toward the initial posture
    joint_limits: JointLimitMode = JointLimitMode.NONE
    control_rate_hz: float | None = None  # None: the stack runs at rate_hz

    @property
    def task_names(self) -> list[str]:
        return [spec.task for spec in self.stack]

    def without(self, name: str) -> "Scenario":
        """The same scenario with task ``name`` removed from the stack."""
        return replace(self, stack=tuple(s for s in self.stack if s.task != name))


@dataclass
class ScenarioSet:
    """The scenarios of one file, by id (file order kept), and the task pool file they refer to."""

    scenarios: dict[str, Scenario]
    pool_file: Path
    source: str
    _final_cache: dict[tuple, "ScenarioRun"] = field(default_factory=dict, repr=False)

    @property
    def ids(self) -> list[str]:
        return list(self.scenarios)

    def __getitem__(self, scenario_id: str) -> Scenario:
        try:
            return self.scenarios[str(scenario_id)]
        except KeyError:
            msg = f"{self.source}: no scenario {scenario_id!r} (has: {', '.join(self.scenarios)})"
            raise ConfigError(msg) from None

    def __iter__(self):
        return iter(self.scenarios.values())

    def __len__(self) -> int:
        return len(self.scenarios)

    def load_pool(self) -> TaskPool:
        """The task pool named by the file (``pool:`` entry)."""
        return load_pool(self.pool_file)


@dataclass(frozen=True)
class GroundTruthTask:
    """A task of the executed stack as the recognizer should find it (``order`` 1 = highest priority)."""

    name: str
    order: int
    gain: float | None  # [1/s]; None for a hold task
    hold: bool
    target: list[float]

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "order": self.order, "gain": self.gain, "hold": self.hold, "target": self.target}


@dataclass
class ScenarioRun:
    """A simulated scenario: the motion, its ground truth and the final values of the pool's features."""

    scenario: Scenario
    result: SimulationResult
    ground_truth: list[GroundTruthTask]
    final_values: dict[str, list[float]]  # task name -> target_to_list(feature value at the last sample)
    final_errors: dict[str, float]  # stacked task name -> |e| at the last sample
    initial_errors: dict[str, float]  # stacked task name -> |e| at the first sample

    def ground_truth_dict(self) -> dict[str, Any]:
        """``{"scenario": id, "tasks": [...]}``: the JSON published on ``ground_truth`` and stored in bags."""
        return {"scenario": self.scenario.id, "tasks": [task.to_dict() for task in self.ground_truth]}

    def trajectory(self, robot_actuated_joints: list[str], root_nq: int = 7) -> JointTrajectory:
        """The motion as a :class:`JointTrajectory` (actuated joints in model order, base placement)."""
        q = self.result.configurations  # (T, nq)
        base = q[:, :7].copy() if root_nq == 7 else None
        return JointTrajectory(self.result.times_s.copy(), list(robot_actuated_joints), q[:, root_nq:].copy(), base,
                               source=f"scenario {self.scenario.id}")

    def joint_velocities(self, root_nv: int = 6) -> np.ndarray:
        """Actuated-joint velocities (T, n) [rad/s]."""
        return self.result.velocities[:, root_nv:].copy()

    def max_limit_margin_rad(self, pool: TaskPool) -> float:
        """Smallest distance [rad] of any actuated joint to its limits along the motion (< 0: violated).

        Joints locked at a limit by the robot description (grippers) are ignored.
        """
        robot = pool.robot
        model = robot.model
        margins = []
        for name, iq in zip(robot.actuated_joints, robot.joint_q_indices(robot.actuated_joints)):
            if robot.controlled_mask[model.joints[model.getJointId(name)].idx_v] == 0.0:
                continue
            values = self.result.configurations[:, iq]
            margins.append(min(values.min() - model.lowerPositionLimit[iq], model.upperPositionLimit[iq] - values.max()))
        return float(min(margins))
