"""Benchmark families: the registry of motion generators that ``task-recognition bench accuracy`` evaluates.

A *family* turns ``(count, seed)`` into small picklable :class:`MotionSpec` (cheap, in the driver process) and
one spec into a :class:`BenchMotion` (the expensive part — simulation, mocap, physics — done in a Dask worker,
see :mod:`task_recognition.bench.accuracy`). The truth of a motion is its set of *identifiable* tasks.

Adding a family: write an object with ``name``, ``description``, ``specs(count, seed)`` and
``build(spec, pool)`` (the :class:`Family` protocol) in any importable module, and add one line to
:data:`FAMILIES` (``"name": "module:attribute"``; imported only when the family is used). Optional
``params`` keys read by the engine:

* ``"section"`` (str): the report groups motions by it (default: the family's ``description``); e.g. the
  mocap family has one section per noise level and motion source.

``BenchMotion.info`` (optional) holds per-motion measurements (e.g. the physics tracking error); the report
gives their median and max over each section's scored motions.

A family whose motions contain stack switches fills ``BenchMotion.switch_times_s`` (and ``truth_segments``):
the report then gives the share of true switch times found within :data:`SWITCH_TOLERANCE_S` by a segment
boundary of the result. A motion that is not a fair test (the simulated robot fell, the physics diverged)
is returned with ``excluded`` set to a one-word reason: counted and listed, never scored.
A motion made with a task the pool lacks (the ``outside-pool`` family) names in ``BenchMotion.pool_without`` the
pool tasks to remove before it is recognised.
"""

from __future__ import annotations

import importlib
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Protocol

import numpy as np

from ..errors import ConfigError
from ..pool import TaskPool
from ..trajectory import JointTrajectory

SWITCH_TOLERANCE_S = 0.05  # a true stack switch counts as found if a segment boundary is this close [s]


@dataclass(frozen=True)
class MotionSpec:
    """What a worker needs to build one motion: small and picklable (generation happens in the worker)."""

    family: str  # registry key, e.g. "pink+posture"
    name: str  # e.g. "pink+posture 017"
    seed: int
    params: dict[str, Any] = field(default_factory=dict)  # family-specific, JSON-able


@dataclass
class BenchMotion:
    """One motion as the recognizer sees it, with its truth."""

    name: str
    trajectory: JointTrajectory  # what the recognizer sees
    truth: list[str]  # identifiable task names
    truth_gains: dict[str, float]  # moving tasks only
    truth_targets: dict[str, list[float]]
    excluded: str | None = None  # e.g. "fell": counted, not scored
    switch_times_s: list[float] = field(default_factory=list)  # true stack switches (from first sample)
    truth_segments: list[list[str]] = field(default_factory=list)  # truth per constant stack, if switches
    info: dict[str, float] = field(default_factory=dict)  # per-motion measurements (e.g. physics tracking RMS)
    pool_without: list[str] = field(default_factory=list)  # pool tasks removed for its recognition (outside-pool)

    def __setstate__(self, state: dict[str, Any]) -> None:
        """A motion cached (pickled) before a field was added gets that field's default."""
        for f in fields(self):
            if f.name not in state and f.default_factory is not MISSING:
                state[f.name] = f.default_factory()
            elif f.name not in state and f.default is not MISSING:
                state[f.name] = f.default
        self.__dict__.update(state)


def infeasible_motion(spec: MotionSpec, pool: TaskPool) -> BenchMotion:
    """A motion whose draws all failed (none feasible): counted and listed as excluded, never scored."""
    q = np.tile(pool.robot.q_reference, (2, 1))
    trajectory = JointTrajectory(np.array([0.0, 0.005]), list(pool.robot.actuated_joints), q[:, pool.robot.root_nq:],
                                 q[:, :7] if pool.robot.root_nq == 7 else None, source=spec.name)
    return BenchMotion(spec.name, trajectory, [], {}, {}, excluded="infeasible")


class Family(Protocol):
    """A generator of benchmark motions."""

    name: str
    description: str

    def specs(self, count: int, seed: int) -> list[MotionSpec]: ...

    def build(self, spec: MotionSpec, pool: TaskPool) -> BenchMotion: ...


# family name -> "module:attribute" (lazy import), one line per family
FAMILIES: dict[str, str] = {
    "paper": "task_recognition.bench.scenario_families:PAPER",
    "random": "task_recognition.bench.scenario_families:RANDOM",
    "mocap": "task_recognition.bench.scenario_families:MOCAP",
    "pink": "task_recognition.bench.controller_families:PINK",
    "pink+posture": "task_recognition.bench.controller_families:PINK_POSTURE",
    "pink+limits": "task_recognition.bench.controller_families:PINK_LIMITS",
    "min-jerk": "task_recognition.bench.controller_families:MIN_JERK",
    "switch": "task_recognition.bench.controller_families:SWITCH",
    "100hz": "task_recognition.bench.controller_families:PINK_100HZ",
    "1khz": "task_recognition.bench.controller_families:PINK_1KHZ",
    "quantised": "task_recognition.bench.controller_families:QUANTISED",
    "sot_sim+posture": "task_recognition.bench.controller_families:SOT_POSTURE",
    "sot_sim+limits": "task_recognition.bench.controller_families:SOT_LIMITS",
    "sot_sim-1khz-control": "task_recognition.bench.controller_families:SOT_1KHZ_CONTROL",
    "physics": "task_recognition.bench.physics_family:PHYSICS",
    "physics-nominal": "task_recognition.bench.physics_family:PHYSICS_NOMINAL",
    "physics-soft": "task_recognition.bench.physics_family:PHYSICS_SOFT",
    "physics-stiff": "task_recognition.bench.physics_family:PHYSICS_STIFF",
    "outside-pool": "task_recognition.bench.outside_pool_family:OUTSIDE_POOL",
}


def load_family(name: str) -> Family:
    """The family registered as ``name`` (its module is imported now)."""
    if name not in FAMILIES:
        msg = f"unknown benchmark family {name!r} (known: {', '.join(FAMILIES)})"
        raise ConfigError(msg)
    module, _, attribute = FAMILIES[name].partition(":")
    family = getattr(importlib.import_module(module), attribute)
    if family.name != name:
        msg = f"benchmark family {FAMILIES[name]} is named {family.name!r}, registered as {name!r}"
        raise ConfigError(msg)
    return family
