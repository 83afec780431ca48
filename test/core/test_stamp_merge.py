"""The one merge-by-stamp implementation (``stamp_merge.PartialSamples``) behind the offline reader and the live
stream: parts of samples, in any order and split any way, come out as the samples, in stamp order."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from task_recognition.stamp_merge import PartialSamples

WIDTH = 5
PERIOD_NS = 5_000_000


@st.composite
def split_samples(draw):
    """Samples cut into parts (each a set of columns), the parts shuffled, with stamps jittered by less than
    the merge tolerance."""
    count = draw(st.integers(1, 12))
    parts = []
    for k in range(count):
        owner = draw(st.lists(st.integers(0, 2), min_size=WIDTH, max_size=WIDTH))
        for p in sorted(set(owner)):
            columns = np.array([j for j in range(WIDTH) if owner[j] == p])
            jitter = draw(st.integers(-500, 500))  # two parts differ by at most the tolerance
            parts.append((k * PERIOD_NS + jitter, columns, k + columns / 10.0))
    order = draw(st.permutations(range(len(parts))))
    return count, [parts[i] for i in order]


@settings(max_examples=60, deadline=None)
@given(split_samples())
def test_parts_in_any_order_come_out_as_the_complete_samples_in_stamp_order(case):
    count, parts = case
    merger = PartialSamples(WIDTH, tolerance_ns=1000)
    for stamp_ns, columns, values in parts:
        match = merger.match(stamp_ns, columns)
        if match is None:
            merger.open(stamp_ns, columns, values)
        else:
            merger.fill(match, columns, values)
    released = list(merger.release())
    assert len(merger) == 0
    assert all(complete for _, _, complete in released)
    stamps = [stamp for stamp, _, _ in released]
    assert stamps == sorted(stamps) and len(stamps) == count
    for k, (_, row, _) in enumerate(released):
        np.testing.assert_array_equal(row, k + np.arange(WIDTH) / 10.0)


def test_an_incomplete_sample_that_waits_holds_back_the_later_ones_until_it_stops_waiting():
    merger = PartialSamples(2)
    merger.open(10, np.array([0]), np.array([1.0]))
    merger.open(20, np.array([0, 1]), np.array([2.0, 3.0]))
    assert list(merger.release(waits=lambda stamp: True)) == []
    out = list(merger.release(waits=lambda stamp: False))
    assert [(stamp, complete) for stamp, _, complete in out] == [(10, False), (20, True)]


def test_a_grown_joint_set_leaves_the_new_joints_missing_in_held_samples():
    merger = PartialSamples(1)
    merger.open(10, np.array([0]), np.array([1.0]))
    merger.widen(1)
    assert not merger.is_complete(10)
    merger.fill(10, np.array([1]), np.array([2.0]))
    assert merger.is_complete(10) and merger.row(10).tolist() == [1.0, 2.0]
