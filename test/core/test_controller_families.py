"""The benchmark families of motions from other controllers (issue 9): what one motion of a family carries."""

from __future__ import annotations

import numpy as np

from task_recognition.bench.families import load_family
from task_recognition.pool import TaskPool


def test_a_publish_rate_changes_the_samples_not_the_motion_nor_its_truth(pool: TaskPool) -> None:
    """Motion k of ``1khz`` is motion k of ``pink`` (same draw) published at 1 kHz: same truth, 5 samples per
    control period, the control samples unchanged."""
    pink = load_family("pink")
    fast = load_family("1khz")
    spec = pink.specs(1, 0)[0]
    a = pink.build(spec, pool)
    b = fast.build(fast.specs(1, 0)[0], pool)
    assert a.truth == b.truth and a.truth and set(a.truth) <= set(pool.names)
    assert np.allclose(np.diff(b.trajectory.times_s), 1e-3)
    assert np.allclose(b.trajectory.positions[::5], a.trajectory.positions, atol=1e-12)


def test_a_switch_motion_carries_its_switch_times_and_a_truth_per_constant_stack(pool: TaskPool) -> None:
    family = load_family("switch")
    motion = family.build(family.specs(1, 0)[0], pool)
    assert len(motion.switch_times_s) == 1 and 0.0 < motion.switch_times_s[0] < motion.trajectory.duration_s
    assert len(motion.truth_segments) == 2 and motion.truth_segments[0] != motion.truth_segments[1]
    assert set().union(*map(set, motion.truth_segments)) == set(motion.truth)


def test_a_motion_without_a_feasible_draw_is_excluded_not_an_abort(pool: TaskPool) -> None:
    """A draw budget that cannot be met (a bound active at every sample, one attempt) gives an excluded motion."""
    from task_recognition.bench.controller_families import SotSimFamily
    from task_recognition.stack import JointLimitMode

    family = SotSimFamily("impossible", "test", {"joint_limits": JointLimitMode.LOCK, "min_limited_share": 1.0, "max_attempts": 1})
    motion = family.build(family.specs(1, 0)[0], pool)
    assert motion.excluded == "infeasible" and motion.truth == []
