"""Sequences of stacks: a task that enters or leaves the stack mid-motion is found with its switch time, a
stretch at rest before or after a stack is a segment without tasks, and a constant stack is never cut
(:mod:`task_recognition.reverse_control.switches`); a motion at rest throughout is reported at rest."""

from __future__ import annotations

import numpy as np
import pytest

from task_recognition.bench.families import MotionSpec, load_family
from task_recognition.analyze import format_table
from task_recognition.results import AT_REST_NOTE
from task_recognition.reverse_control import RecognitionOptions, recognize
from task_recognition.trajectory import JointTrajectory

SWITCH_TOLERANCE_S = 0.05  # issue 9: switch time within ±50 ms


@pytest.fixture(scope="module")
def switch_motion():
    """A pink motion (weighted QP, not our stack of tasks) in which ``left_screw`` leaves the stack at 1.201 s."""
    from task_recognition.config import config_file
    from task_recognition.pool import load_pool

    pool = load_pool(config_file("task_pool.yaml"))
    motion = load_family("switch").build(MotionSpec("switch", "switch 001", 0, {"index": 1}), pool)
    assert len(motion.switch_times_s) == 1 and len(motion.truth_segments) == 2
    return pool, motion


@pytest.fixture(scope="module")
def switch_result(switch_motion):
    pool, motion = switch_motion
    return recognize(motion.trajectory, pool)


def test_a_task_leaving_the_stack_gives_two_segments_at_the_switch_time(switch_motion, switch_result):
    _, motion = switch_motion
    result = switch_result
    assert len(result.segments) == 2
    assert abs(result.segments[1].start_s - motion.switch_times_s[0]) <= SWITCH_TOLERANCE_S
    assert result.segments[0].end_s == result.segments[1].start_s
    for segment, truth in zip(result.segments, motion.truth_segments):
        assert sorted(segment.result.names) == sorted(truth)
    assert sorted(result.names) == sorted(motion.truth)  # top level: the union of the stacks


def test_the_json_report_carries_one_segment_per_stack(switch_motion, switch_result):
    _, motion = switch_motion
    report = switch_result.to_dict()
    assert [sorted(t["name"] for t in s["tasks"]) for s in report["segments"]] == [sorted(t) for t in motion.truth_segments]
    assert report["segments"][0]["start_s"] == 0.0


def test_a_task_entering_late_with_less_motion_than_the_floor_of_the_whole_motion_is_found(pool):
    """Pink motion (seed 0, motion 48): two_feet enters at 1.345 s, when left_screw has nearly converged; the
    motion it alone explains is below the noise floor of the whole motion (whose discretisation error is that of
    its fast start), so the set without it looked explained. The residual of that set is at the numerical floor
    before 1.345 s and far above the floor of the stretch after it: a switch, and each stack is exact."""
    motion = load_family("switch").build(MotionSpec("switch", "switch 048", 0, {"index": 48}), pool)
    assert motion.truth_segments == [["left_screw"], ["left_screw", "two_feet"]]
    result = recognize(motion.trajectory, pool)
    assert len(result.segments) == 2
    assert abs(result.segments[1].start_s - motion.switch_times_s[0]) <= SWITCH_TOLERANCE_S
    assert [sorted(s.result.names) for s in result.segments] == [sorted(t) for t in motion.truth_segments]
    assert sorted(result.names) == sorted(motion.truth) and result.explained


def test_switch_search_can_be_turned_off(switch_motion):
    pool, motion = switch_motion
    assert recognize(motion.trajectory, pool, RecognitionOptions(switches=False)).segments == []


def test_constant_stacks_are_not_cut(repo_root, pool):
    """The nine recorded paper motions (one stack each, every task converging at its own rate, after 0.5 s
    standing still) give two segments: the rest, without tasks, and the stack from its onset to the end."""
    from task_recognition.bag import read_trajectory

    bags = sorted((repo_root / "bags" / "paper").iterdir())
    assert len(bags) == 9
    for bag in bags:
        trajectory = read_trajectory(bag)
        onset = int(np.argmax(np.any(trajectory.positions[1:] != trajectory.positions[0], axis=1)))  # last at rest
        result = recognize(trajectory, pool)
        assert len(result.segments) == 2 and result.segments[0].result.at_rest, bag.name
        assert abs(result.segments[1].start_s - (trajectory.times_s[onset] - trajectory.times_s[0])) < 1e-9, bag.name
        assert result.segments[1].end_s == trajectory.duration_s and not result.segments[1].result.segments


@pytest.fixture(scope="module")
def motion_2a(repo_root):
    from task_recognition.bag import read_trajectory

    return read_trajectory(repo_root / "bags" / "paper" / "motion_2a")


def _held(trajectory: JointTrajectory, before_s: float, after_s: float, dt: float = 0.005) -> JointTrajectory:
    """``trajectory`` (sampled every ``dt``) with its first sample held ``before_s`` before it and its last held
    ``after_s`` after it."""
    head, tail = int(round(before_s / dt)), int(round(after_s / dt))
    times = trajectory.times_s[0] + dt * np.arange(head + trajectory.n_samples + tail)
    positions = np.vstack([np.repeat(trajectory.positions[:1], head, axis=0), trajectory.positions,
                           np.repeat(trajectory.positions[-1:], tail, axis=0)])
    return JointTrajectory(times, list(trajectory.joint_names), positions, source="held")


def test_a_robot_at_rest_throughout_is_reported_at_rest_not_as_an_unexplained_motion(motion_2a, pool):
    """One posture held 3 s, exact up to round-off (1e-12 rad) or with 1 mrad of white noise: no task, "at_rest"
    in the result, its JSON and its table, explained with nothing left (not "not explained")."""
    rng = np.random.default_rng(0)
    still = _held(motion_2a.slice(0, 1), 0.0, 3.0)
    for sigma in (1e-12, 1e-3):
        noisy = JointTrajectory(still.times_s, still.joint_names, still.positions + sigma * rng.standard_normal(still.positions.shape))
        result = recognize(noisy, pool)
        assert result.at_rest and result.names == [] and result.explained, sigma
        assert result.unexplained_share == 0.0 and result.segments == []
        report = result.to_dict()
        assert report["at_rest"] is True and report["tasks"] == [] and report["explained"] is True
        table = format_table(result, None)
        assert AT_REST_NOTE in table and "not explained" not in table


def test_a_joint_that_moves_beyond_the_noise_floor_is_not_at_rest(motion_2a, pool):
    """Exact data: one joint ramping by 1e-5 rad over a held posture is a motion; so is motion 2a."""
    still = _held(motion_2a.slice(0, 1), 0.0, 1.0)
    positions = still.positions.copy()
    positions[:, motion_2a.joint_names.index("arm_right_4_joint")] += np.linspace(0.0, 1e-5, still.n_samples)
    assert not recognize(JointTrajectory(still.times_s, still.joint_names, positions), pool).at_rest
    assert not recognize(motion_2a, pool).at_rest


def test_rest_before_and_after_a_stack_are_segments_without_tasks(motion_2a, pool):
    """Motion 2a from its onset (the bag stands 0.5 s first), held 0.6 s before it and stopped at once, then
    held 0.5 s: three segments — at rest (no task), 2a's set, at rest — cut within one sample of the onset and of
    the stop; the top level is 2a's set."""
    moving = motion_2a.slice(int(np.argmax(np.any(motion_2a.positions[1:] != motion_2a.positions[0], axis=1))))
    alone = recognize(_held(moving, 0.0, 0.0), pool)  # (the base from the support foot, as in held)
    assert alone.segments == [] and not alone.at_rest
    held = _held(moving, 0.6, 0.5)
    result = recognize(held, pool)
    dt = float(np.median(np.diff(held.times_s)))
    assert len(result.segments) == 3
    first, stack, last = result.segments
    assert first.result.at_rest and last.result.at_rest and first.result.names == last.result.names == []
    assert not stack.result.at_rest and sorted(stack.result.names) == sorted(alone.names)
    assert abs(stack.start_s - 0.6) <= dt + 1e-9
    assert abs(last.start_s - (0.6 + moving.duration_s)) <= dt + 1e-9
    assert sorted(result.names) == sorted(alone.names) and result.explained and not result.at_rest
    report = result.to_dict()
    assert [s["tasks"] for s in (report["segments"][0], report["segments"][2])] == [[], []]
    assert [s["at_rest"] for s in report["segments"]] == [True, False, True]
