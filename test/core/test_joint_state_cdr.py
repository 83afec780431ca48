"""The recognizer's reader of serialized JointStates gives what rclpy's own deserialisation gives (stamp, names,
positions), for any message rclpy serialises; what it cannot read it refuses (the node then falls back to
rclpy), never misreads."""

from __future__ import annotations

from array import array

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from task_recognition.joint_state_cdr import CdrError, JointStateReader

serialization = pytest.importorskip("rclpy.serialization")
JointState = pytest.importorskip("sensor_msgs.msg").JointState


def _message(sec: int, nanosec: int, frame_id: str, names: list[str], positions: list[float],
             velocities: list[float]) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame_id
    msg.name = names
    msg.position = array("d", positions)
    msg.velocity = array("d", velocities)
    return msg


names_st = st.lists(st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12),
                    max_size=8)
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=200, deadline=None)
@given(sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 999_999_999), frame_id=st.text(max_size=9).filter(
    lambda s: "\x00" not in s), names=names_st, positions=st.lists(floats, max_size=8),
    velocities=st.lists(floats, max_size=3))
def test_property_reader_gives_what_rclpy_deserialisation_gives(sec, nanosec, frame_id, names, positions,
                                                                 velocities) -> None:
    """Stamp, names and positions of any serialised JointState (bit for bit, NaN and inf included)."""
    raw = serialization.serialize_message(_message(sec, nanosec, frame_id, names, positions, velocities))
    reference = serialization.deserialize_message(raw, JointState)
    stamp_ns, got_names, got_positions = JointStateReader().read(raw)
    assert stamp_ns == reference.header.stamp.sec * 1_000_000_000 + reference.header.stamp.nanosec
    assert list(got_names) == list(reference.name)
    assert np.asarray(reference.position).tobytes() == got_positions.tobytes()


def test_names_of_split_publishers_are_decoded_once_and_told_apart() -> None:
    """Two publishers alternating (legs, arms): each message gets its own names, the same tuple every time."""
    reader = JointStateReader()
    legs = serialization.serialize_message(_message(1, 0, "", ["leg_1", "leg_2"], [0.1, 0.2], []))
    arms = serialization.serialize_message(_message(1, 0, "", ["arm_1", "arm_2", "arm_3"], [1.0, 2.0, 3.0], []))
    seen = [reader.read(raw) for raw in (legs, arms, legs, arms)]
    assert [list(s[1]) for s in seen] == [["leg_1", "leg_2"], ["arm_1", "arm_2", "arm_3"]] * 2
    assert seen[0][1] is seen[2][1] and seen[1][1] is seen[3][1]
    assert [s[2].tolist() for s in seen[2:]] == [[0.1, 0.2], [1.0, 2.0, 3.0]]


def test_what_the_reader_cannot_read_is_refused_not_misread() -> None:
    """Another encapsulation, a message cut anywhere, a name count beyond the message: CdrError every time."""
    raw = bytes(serialization.serialize_message(_message(5, 6, "base", ["a", "bb", "ccc"], [1.0, 2.0, 3.0], [])))
    reader = JointStateReader()
    reader.read(raw)
    with pytest.raises(CdrError):
        reader.read(b"\x00\x07" + raw[2:])  # XCDR2: the middleware's deserialisation reads it
    positions_end = raw.index(np.array([1.0, 2.0, 3.0]).tobytes()) + 24  # the rest (velocity, effort) is not read
    for cut in range(positions_end):
        with pytest.raises(CdrError):
            JointStateReader().read(raw[:cut])
    huge = bytearray(raw)
    offset = 4 + 12 + 5  # after sec, nanosec, frame_id length and "base\0" ...
    offset = (offset + 3) & ~3  # ... aligned: the name count
    huge[offset:offset + 4] = (10**6).to_bytes(4, "little")
    with pytest.raises(CdrError):
        JointStateReader().read(bytes(huge))


def test_node_reads_what_the_reader_refuses_with_rclpy() -> None:
    """The recognizer's conversion of a raw JointState falls back to rclpy's deserialisation when the reader
    refuses the bytes (an encoding it does not read), with the same fields; bytes that are no JointState raise."""
    from task_recognition.nodes.conversions import joint_state_fields

    class Refusing(JointStateReader):
        def read(self, raw):
            raise CdrError("not read here")

    raw = serialization.serialize_message(_message(7, 8, "", ["a", "b"], [0.5, -0.5], [1.0]))
    assert joint_state_fields(raw, JointStateReader())[:2] == (7_000_000_008, ("a", "b"))
    stamp_ns, names, positions = joint_state_fields(raw, Refusing())
    assert (stamp_ns, list(names), list(positions)) == (7_000_000_008, ["a", "b"], [0.5, -0.5])
    with pytest.raises(Exception):  # noqa: B017, PT011 - whatever rclpy raises: the node counts it as rejected
        joint_state_fields(b"\x00\x07\x00\x00garbage", Refusing())
