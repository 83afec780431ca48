"""Answers that another task set explains as well (issue 9): with half the joints at bounds, the masked motion of
two different sets can be the same to round-off; the result then says the answer is ambiguous and names the
other sets, in the JSON, the table and the diagnostics (:mod:`task_recognition.reverse_control.identifiability`)."""

from __future__ import annotations

import json

import numpy as np

from task_recognition.analyze import format_table
from task_recognition.bench.families import MotionSpec, load_family
from task_recognition.motion import Motion
from task_recognition.nodes.conversions import result_caveat, result_flagged
from task_recognition.pool import TaskPool
from task_recognition.reverse_control import recognize
from task_recognition.reverse_control.candidates import Candidates
from task_recognition.reverse_control.identifiability import BoundSides
from task_recognition.reverse_control.kinematics import pool_kinematics


def _pink_limits(pool: TaskPool, index: int):
    """pink+limits motion ``index`` of the tuning seed 0."""
    return load_family("pink+limits").build(MotionSpec("pink+limits", f"pink+limits {index:03d}", 0, {"index": index}), pool)


def test_a_set_that_bounds_leave_unidentifiable_is_reported_ambiguous_not_confident(pool: TaskPool):
    """Tuning seed 0, pink+limits motion 19: 24 joints at bounds; the true set and the greedy one both explain the
    masked motion to round-off (the greedy one was reported "explained", and wrong). The answer is the smallest
    set that explains it with the bounds holding the joints, ambiguous, with its alternatives: sets without one
    of its tasks that do so too, none of them merely a superset of it."""
    motion = _pink_limits(pool, 19)
    result = recognize(motion.trajectory, pool)
    assert result.explained and result.ambiguous and not result.confident
    assert sorted(result.names) == sorted(motion.truth)  # found by the held selection (the greedy sets are not held)
    for names in result.alternatives:
        assert set(result.names) - set(names), names  # each lacks a reported task
        assert names == sorted(names)
    doc = json.loads(json.dumps(result.to_dict()))
    assert doc["ambiguous"] is True and doc["alternatives"] == result.alternatives
    assert any(line.startswith("ambiguous: ") for line in result.warnings)
    assert "ambiguous: as well explained by {" in format_table(result, None)
    assert result_flagged(result) and "ambiguous" in result_caveat(result)


def test_an_identifiable_set_under_bounds_stays_confident(pool: TaskPool):
    """Tuning seed 0, pink+limits motion 17 (four arm joints chatter between their bounds): no set without one of
    the true tasks explains the motion, the answer is the true set, confident, with no alternative."""
    motion = _pink_limits(pool, 17)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == sorted(motion.truth)
    assert result.confident and result.alternatives == [] and result.to_dict()["ambiguous"] is False


def test_a_recording_is_ambiguous_when_one_of_its_segments_is():
    """Alternatives stay with their segment; the recording's result is ambiguous (not confident) through it, and
    each segment's JSON says whether it is ambiguous."""
    from task_recognition.results import Method, RecognitionResult, SegmentResult, merge_segments

    def part(alternatives):
        return RecognitionResult(Method.ROBUST, [], 1.0, [], 0.0, 1e-6, 10, 0.05, alternatives=alternatives)

    merged = merge_segments([SegmentResult(0.0, 0.05, part([])), SegmentResult(0.05, 0.1, part([["com"]]))], 0.1)
    doc = merged.to_dict()
    assert merged.explained and merged.ambiguous and not merged.confident and doc["alternatives"] == []
    assert [s["ambiguous"] for s in doc["segments"]] == [False, True] and doc["segments"][1]["alternatives"] == [["com"]]


def test_a_bound_holds_a_joint_back_and_never_drives_it(pool: TaskPool):
    """q̇ = J_Sᵀy − μ s e_j (μ > 0, s the side of the bound of joint j) is held: the bound takes back what the
    tasks' motion would carry past it. q̇ = J_Sᵀy + μ s e_j — the tasks' motion would leave the bound, pulled back
    inside, and the joint still moves as if held — is not, by μ² ‖P e_j‖², though the masked motion of the two
    is the same and the mask alone cannot tell them apart."""
    robot = pool.robot
    n = 6
    q = np.tile(robot.q_reference, (n, 1))
    motion = Motion(np.arange(n) * 0.005, np.full(n, 0.005), q, np.zeros((n, robot.nv)), np.zeros(robot.nv),
                    np.zeros((robot.nv, robot.nv)), False)
    kin = pool_kinematics(motion, pool, ["right_grab"])
    rows = np.concatenate([kin.support, kin.jacobians["right_grab"]], axis=1)
    tasks = np.einsum("tkn,tk->tn", rows, np.random.default_rng(0).normal(size=rows.shape[:2]))
    j = robot.model.joints[robot.model.getJointId("arm_left_2_joint")].idx_v  # no row of the set moves it
    side = np.zeros((n, robot.nv), dtype=np.int8)
    side[:, j] = 1  # held back from increasing (at its upper bound)
    none = Candidates({}, {})
    outside = np.eye(robot.nv)[j]
    for sign, held in ((-1.0, True), (1.0, False)):
        velocities = tasks + sign * 0.3 * outside
        sides = BoundSides(velocities, motion.weights_s, kin, side, np.zeros(side.shape, dtype=bool))
        residual = sides.held_residual(none, ["right_grab"], np.zeros(0))
        assert (residual < 1e-20) == held
        if not held:
            assert np.isclose(residual, 0.3**2 * n * 0.005, rtol=1e-9)  # ‖P e_j‖ = 1: no row moves the joint
    free = BoundSides(tasks + 0.3 * outside, motion.weights_s, kin, side, side != 0)  # a bound without a side
    assert free.held_residual(none, ["right_grab"], np.zeros(0)) < 1e-20


def test_a_set_whose_tasks_would_leave_the_bounds_is_not_an_explanation(pool: TaskPool):
    """Tuning seed 0, pink+limits motion 29: three sets explain the masked motion to round-off; the greedy one
    ({com, gaze, ...}) was reported, ambiguous. Only the true set's tasks push the joints into the bounds they are
    held at (held residual 10⁻²² of the motion; the others 1.5–2); it is the answer, confident."""
    motion = _pink_limits(pool, 29)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == sorted(motion.truth)
    assert result.confident and result.alternatives == []
