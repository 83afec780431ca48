"""A relay's output held while unmatched (``held_output.HeldOutput``): what was produced before the first
subscriber matched comes out once it does, in order, the newest ``capacity`` of it; what is dropped is counted
and said once per unmatched stretch."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from task_recognition.held_output import HeldOutput


@settings(max_examples=200, deadline=None)
@given(capacity=st.integers(0, 8), matched=st.lists(st.booleans(), min_size=1, max_size=40),
       releases=st.lists(st.booleans(), min_size=40, max_size=40))
def test_items_come_out_once_in_order_and_only_the_oldest_are_dropped(capacity: int, matched: list[bool],
                                                                      releases: list[bool]) -> None:
    """Items offered while unmatched, then while matched (with timer releases in between): every item comes out
    at most once, in the order offered; nothing comes out while unmatched; the ones missing are the oldest of
    an unmatched stretch beyond ``capacity``, and counted."""
    held = HeldOutput(capacity, "joint_states")
    out: list[int] = []
    for k, is_matched in enumerate(matched):
        sent = held.offer(k, is_matched)
        assert is_matched or sent == []
        out.extend(sent)
        if releases[k]:
            sent = held.release(is_matched)
            assert is_matched or sent == []
            out.extend(sent)
    out.extend(held.release(True))
    assert out == sorted(set(out))  # once each, in order
    assert len(out) + held.dropped == len(matched)
    def newest(items: list[int]) -> list[int]:
        return items[max(len(items) - capacity, 0):]

    stretch: list[int] = []  # expected: of each unmatched stretch, the newest `capacity` items
    expected: list[int] = []
    for k, is_matched in enumerate(matched):
        if is_matched:
            expected.extend(newest(stretch))
            stretch = []
            expected.append(k)
        else:
            stretch.append(k)
    expected.extend(newest(stretch))
    assert out == expected


def test_a_stretch_that_drops_warns_once_and_the_release_says_what_was_sent() -> None:
    """Five frames before any subscriber, capacity 3: one warning at the first drop (not one per frame), nothing
    sent; once matched, the 3 newest held frames then the new one, in order, and an info line with both counts."""
    held = HeldOutput(3, "/mocap/joint_states")
    assert all(held.offer(k, False) == [] for k in range(5))
    notes = held.take_notes()
    assert [level for level, _ in notes] == ["warn"] and "/mocap/joint_states" in notes[0][1]
    assert held.held == 3 and held.dropped == 2
    assert held.offer(5, True) == [2, 3, 4, 5]
    (level, text), = held.take_notes()
    assert level == "info" and "3 held item(s) sent" in text and "2 older one(s) were dropped" in text
    assert held.offer(6, True) == [6] and held.release(True) == [] and held.take_notes() == []


def test_without_a_subscriber_nothing_is_sent_and_a_matched_output_passes_items_through() -> None:
    held = HeldOutput(10)
    assert held.release(False) == [] and held.release(True) == []
    assert held.offer("a", True) == ["a"] and held.take_notes() == []
    assert held.offer("b", False) == [] and held.release(False) == [] and held.held == 1
    assert held.release(True) == ["b"] and held.held == 0 and held.sent_held == 1
