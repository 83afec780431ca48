"""Answers that another task set explains as well (issue 9): with half the joints at bounds, the masked motion of
two different sets can be the same to round-off; the result then says the answer is ambiguous and names the
other sets, in the JSON, the table and the diagnostics (:mod:`task_recognition.reverse_control.identifiability`)."""

from __future__ import annotations

import json

from task_recognition.analyze import format_table
from task_recognition.bench.families import MotionSpec, load_family
from task_recognition.nodes.conversions import result_caveat, result_flagged
from task_recognition.pool import TaskPool
from task_recognition.reverse_control import recognize


def _pink_limits(pool: TaskPool, index: int):
    """pink+limits motion ``index`` of the tuning seed 0."""
    return load_family("pink+limits").build(MotionSpec("pink+limits", f"pink+limits {index:03d}", 0, {"index": index}), pool)


def test_a_set_that_bounds_leave_unidentifiable_is_reported_ambiguous_not_confident(pool: TaskPool):
    """Tuning seed 0, pink+limits motion 19: 24 joints at bounds; the true set and the greedy one both explain the
    masked motion to round-off (the greedy one was reported "explained", and wrong). The answer is the smallest
    set that explains it, ambiguous, with its alternatives: sets without one of its tasks that explain the motion
    to its floor, none of them merely a superset of it."""
    motion = _pink_limits(pool, 19)
    result = recognize(motion.trajectory, pool)
    assert result.explained and result.ambiguous and not result.confident
    assert sorted(result.names) == sorted(motion.truth) or result.alternatives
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
