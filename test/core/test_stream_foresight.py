"""Foresight of the live stream session (task_recognition.stream_foresight), without ROS: a motion is foreseen when
its last sample arrives, and the motion handed out afterwards is the one a session without foresight hands out;
a sample that comes late inside the reorder window makes the foreseen motion differ from it (never used then)."""

from __future__ import annotations

import numpy as np
from stream_data import motion_stream
from test_stream import PARAMS, SEGMENTATION, Message, messages, motions, reference

from task_recognition.stream import MotionForeseen, MotionReady, StreamSession
from task_recognition.trajectory import same_trajectory


def _feed(msgs: list[Message], base_lag: int | None = None, foresee: bool = True) -> list[tuple[int, object]]:
    """(stamp of the message after which it came, event) for every foreseen and handed-out motion. With
    ``base_lag``, a base pose (the identity) follows each joint message, for the sample ``base_lag`` samples back."""
    session = StreamSession(PARAMS, SEGMENTATION, "test", use_base_pose=base_lag is not None, foresee=foresee)
    out = []
    for k, msg in enumerate(msgs):
        session.joint_state(msg.stamp_ns, msg.names, msg.positions, msg.arrival_s)
        if base_lag is not None and k >= base_lag:
            session.base_pose(msgs[k - base_lag].stamp_ns, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], msg.arrival_s)
        out += [(msg.stamp_ns, e) for e in session.take_events() if isinstance(e, (MotionForeseen, MotionReady))]
    return out


def test_a_motion_is_foreseen_at_its_last_samples_arrival_equal_to_the_motion_handed_out_after() -> None:
    """Clean 200 Hz stream: one foresight, right after the message of the motion's last sample, before the
    MotionReady (which waits for the reorder window); its trajectory equals that motion's bit for bit, and the
    motion handed out is the one of a session without foresight."""
    stream = motion_stream(seed=1)
    (at_foreseen, foreseen), (at_ready, ready) = _feed(messages(stream))
    assert isinstance(foreseen, MotionForeseen) and isinstance(ready, MotionReady)
    assert at_foreseen == ready.end_ns < at_ready
    assert same_trajectory(foreseen.trajectory, ready.segment.trajectory)
    assert same_trajectory(ready.segment.trajectory, reference(stream).segment.trajectory)


def test_a_sample_late_inside_the_window_makes_the_foreseen_motion_differ_from_the_one_handed_out() -> None:
    """The sample before the motion's last one arrives after it (within the 10 ms window): the motion is foreseen
    without it, so the foresight differs from the MotionReady, which has it and equals the clean stream's motion."""
    stream = motion_stream(seed=1)
    clean = reference(stream)
    msgs = messages(stream)
    last = next(k for k, msg in enumerate(msgs) if msg.stamp_ns == clean.end_ns)
    msgs[last - 1].arrival_s = msgs[last].arrival_s + 1e-4
    msgs.sort(key=lambda m: m.arrival_s)
    events = _feed(msgs)
    foreseen = [e for _, e in events if isinstance(e, MotionForeseen)]
    (ready,) = motions([e for _, e in events])
    assert foreseen and not same_trajectory(foreseen[0].trajectory, ready.segment.trajectory)
    assert foreseen[0].trajectory.n_samples == ready.segment.n_samples - 1
    assert same_trajectory(ready.segment.trajectory, clean.segment.trajectory)


def test_with_base_poses_a_motion_is_foreseen_only_with_the_base_poses_of_all_its_samples() -> None:
    """use_base_pose: with each base pose right after its joint message, the foreseen motion carries base poses and
    equals the MotionReady; with the base stream 8 samples (40 ms) behind (a mocap chain), the motion handed out
    waits for its base poses and nothing is foreseen (an analysis without them would be thrown away); that motion
    is the one of a session without foresight."""
    stream = motion_stream(seed=1)
    (_, foreseen), (_, ready) = _feed(messages(stream), base_lag=0)
    assert isinstance(foreseen, MotionForeseen) and foreseen.trajectory.base_poses is not None
    assert same_trajectory(foreseen.trajectory, ready.segment.trajectory)
    events = [e for _, e in _feed(messages(stream), base_lag=8)]
    (ready,) = motions(events)
    assert not any(isinstance(e, MotionForeseen) for e in events)
    assert ready.segment.trajectory.base_poses is not None and np.all(ready.segment.trajectory.base_poses[:, 6] == 1.0)
    (_, without), = _feed(messages(stream), base_lag=8, foresee=False)
    assert same_trajectory(ready.segment.trajectory, without.segment.trajectory) and ready.warnings == without.warnings
