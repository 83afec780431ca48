"""Sequences of stacks: a task that enters or leaves the stack mid-motion is found with its switch time, and a
constant stack is never cut (:mod:`task_recognition.reverse_control.switches`)."""

from __future__ import annotations

import pytest

from task_recognition.bench.families import MotionSpec, load_family
from task_recognition.reverse_control import RecognitionOptions, recognize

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


def test_switch_search_can_be_turned_off(switch_motion):
    pool, motion = switch_motion
    assert recognize(motion.trajectory, pool, RecognitionOptions(switches=False)).segments == []


def test_constant_stacks_are_not_cut(repo_root, pool):
    """The nine recorded paper motions (one stack each, every task converging at its own rate) give no segments."""
    from task_recognition.bag import read_trajectory

    bags = sorted((repo_root / "bags" / "paper").iterdir())
    assert len(bags) == 9
    for bag in bags:
        assert recognize(read_trajectory(bag), pool).segments == [], bag.name
