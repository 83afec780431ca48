"""The robot standing still before a motion: what a real robot does before its stack of tasks starts.

A live recognizer only trusts a motion whose start it saw (rest before it, see
:mod:`task_recognition.segmentation`); a simulated run therefore begins with its initial state held for a
while, stamped before the motion (the motion's own samples keep their stamps).
"""

from __future__ import annotations

import numpy as np

from task_recognition.trajectory import JointTrajectory

T0_NS = 1_700_000_000 * 1_000_000_000  # [ns] stamp of every recorded motion's first sample
LEAD_IN_S = 0.5  # [s] standing still before the motion (as sot_sim_node's lead_in_s)


def hold_first(times_s: np.ndarray, seconds: float, *series: np.ndarray) -> tuple[np.ndarray, ...]:
    """``times_s`` (T,) extended ``seconds`` back at its own period, and each of ``series`` (T, ...) with its
    first row repeated over the added stamps: (times, *series). Unchanged for ``seconds`` <= 0 or T < 2."""
    times_s = np.asarray(times_s, dtype=float)
    if seconds <= 0.0 or times_s.size < 2:
        return (times_s, *series)
    period = float(times_s[1] - times_s[0])
    count = int(round(seconds / period))
    times = np.concatenate([times_s[0] + period * np.arange(-count, 0), times_s])
    return (times, *(np.concatenate([np.repeat(s[:1], count, axis=0), s]) for s in series))


def stand_before(trajectory: JointTrajectory, velocities: np.ndarray, seconds: float) -> tuple[JointTrajectory,
                                                                                               np.ndarray]:
    """``trajectory`` and its joint ``velocities`` (T, n) preceded by ``seconds`` of its first sample held still
    (velocities 0 there); (trajectory, velocities)."""
    if seconds <= 0.0 or trajectory.n_samples < 2:
        return trajectory, velocities
    base = trajectory.base_poses if trajectory.base_poses is not None else np.zeros((trajectory.n_samples, 0))
    times, positions, base, held = hold_first(trajectory.times_s, seconds, trajectory.positions, base, velocities)
    held[: times.size - trajectory.n_samples] = 0.0
    return JointTrajectory(times, list(trajectory.joint_names), positions,
                           base if trajectory.base_poses is not None else None, trajectory.source), held
