"""Properties of the live stream session (task_recognition.stream), without ROS: what real robots do to a
JointState stream (split publishers, changing joint order, late samples, stalls, gaps, restarts, missing
joints) either leaves the motion intact or is refused / reported, never a silent wrong motion."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from stream_data import NS, Stream, motion_stream

from task_recognition.segmentation import SegmentationParams
from task_recognition.stream import MotionReady, MotionRefused, Notice, StreamParams, StreamSession

SEGMENTATION = SegmentationParams(speed_threshold=0.05, settle_time_s=0.3, speed_window_s=0.1, pre_roll_s=0.05,
                                  max_buffer_samples=5000, min_motion_samples=20)
PARAMS = StreamParams(stream_timeout_s=0.5, reorder_window_s=0.01)
POLL_S = 0.05  # the node's timer period


@dataclass
class Message:
    arrival_s: float
    stamp_ns: int
    names: list[str]
    positions: np.ndarray


def messages(stream: Stream, latency_s: float = 0.002) -> list[Message]:
    return [Message(a, int(t), list(stream.names), q)
            for a, t, q in zip(stream.arrivals(latency_s), stream.stamps_ns, stream.positions)]


def run(messages_in: list[Message], session: StreamSession | None = None, polls_after_s: float = 1.0,
        required: tuple[str, ...] = (), stalls: list[tuple[float, float]] = ()) -> tuple[StreamSession, list]:
    """Feed messages in arrival order, polling every POLL_S (as the node's timer does) except while the process
    is stalled (``stalls``: (from, to) arrival times; the timer then fires once, late, at the end of the stall),
    then keep polling for ``polls_after_s``."""
    session = session or StreamSession(PARAMS, SEGMENTATION, "test", required_joints=required)
    events: list = []
    next_poll = messages_in[0].arrival_s + POLL_S if messages_in else 0.0
    for msg in messages_in:
        while msg.arrival_s >= next_poll:
            stalled = [end for begin, end in stalls if begin <= next_poll < end]
            next_poll = max(stalled) if stalled else next_poll
            session.poll(next_poll)
            next_poll += POLL_S
        session.joint_state(msg.stamp_ns, msg.names, msg.positions, msg.arrival_s)
        events += session.take_events()
    end = messages_in[-1].arrival_s if messages_in else 0.0
    for k in range(int(polls_after_s / POLL_S)):
        session.poll(end + (k + 1) * POLL_S)
    events += session.take_events()
    return session, events


def stall(msgs: list[Message], k: int, duration_s: float) -> tuple[float, float]:
    """The receiving process stalls for ``duration_s`` from message k's arrival: later messages wait."""
    begin = msgs[k].arrival_s
    for msg in msgs[k:]:
        msg.arrival_s = max(msg.arrival_s, begin + duration_s)
    return begin, begin + duration_s


def motions(events: list) -> list[MotionReady]:
    return [e for e in events if isinstance(e, MotionReady)]


def refusals(events: list) -> list[MotionRefused]:
    return [e for e in events if isinstance(e, MotionRefused)]


def reference(stream: Stream) -> MotionReady:
    _, events = run(messages(stream))
    (motion,) = motions(events)
    return motion


def assert_same_motion(motion: MotionReady, expected: MotionReady) -> None:
    """Same stamps, same joints and the same positions per joint name (the column order is first-seen)."""
    got, want = motion.segment.trajectory, expected.segment.trajectory
    np.testing.assert_array_equal(got.times_s, want.times_s)
    assert sorted(got.joint_names) == sorted(want.joint_names)
    columns = [got.joint_names.index(name) for name in want.joint_names]
    np.testing.assert_array_equal(got.positions[:, columns], want.positions)


def test_clean_stream_gives_one_motion_from_its_onset_without_warnings() -> None:
    """A stream at rest, then moving, then at rest: one motion starting at the last rest sample, settled,
    no warning, nothing counted as lost."""
    stream = motion_stream(seed=1)
    session, events = run(messages(stream))
    (motion,) = motions(events)
    assert motion.warnings == [] and motion.segment.end_reason == "settled"
    assert motion.segment.start_s == pytest.approx(stream.stamps_ns[stream.onset_index] * 1e-9)
    assert refusals(events) == []
    assert session.stats.missing == 0 and session.stats.restarts == 0 and session.stats.samples == len(stream.stamps_ns)


def split(stream: Stream, parts: list[list[int]], rng: np.random.Generator, shuffle_order: bool) -> list[Message]:
    """Each sample as one message per part (joint indices), parts in random order, joints shuffled."""
    out = []
    for a, t, q in zip(stream.arrivals(), stream.stamps_ns, stream.positions):
        for p, part in enumerate(rng.permutation(len(parts))):
            columns = np.array(parts[part])
            if shuffle_order:
                columns = rng.permutation(columns)
            out.append(Message(a + 1e-5 * p, int(t), [stream.names[c] for c in columns], q[columns]))
    return out


def test_joint_state_split_over_two_publishers_is_merged_into_one_motion() -> None:
    """Legs+torso and arms+head from two publishers with the same stamps: the same motion as one publisher."""
    stream = motion_stream(seed=2)
    expected = reference(stream)
    half = len(stream.names) // 2
    msgs = split(stream, [list(range(half)), list(range(half, len(stream.names)))], np.random.default_rng(0), False)
    session, events = run(msgs)
    (motion,) = motions(events)
    assert_same_motion(motion, expected)
    assert motion.warnings == [] and session.stats.missing == 0
    assert not [e for e in events if isinstance(e, Notice) and e.key == "joints"]


def test_joint_order_changing_per_message_is_read_by_name() -> None:
    """Every message lists the joints in another order: read by name, the motion is unchanged."""
    stream = motion_stream(seed=3)
    msgs = split(stream, [list(range(len(stream.names)))], np.random.default_rng(1), True)
    _, events = run(msgs)
    (motion,) = motions(events)
    assert_same_motion(motion, reference(stream))


def test_process_stall_with_continuous_stamps_does_not_split_the_motion() -> None:
    """The recognizer stalls 0.8 s in the middle of the motion (its timer fires late, then the queued messages
    arrive at once): one motion, identical to the unstalled one."""
    stream = motion_stream(seed=4)
    msgs = messages(stream)
    stalled = stall(msgs, stream.onset_index + 60, 0.8)
    _, events = run(msgs, stalls=[stalled])
    (motion,) = motions(events)
    assert_same_motion(motion, reference(stream))
    assert motion.segment.end_reason == "settled"


def test_stream_that_stops_during_a_motion_ends_it_with_a_warning() -> None:
    """No message for longer than stream_timeout_s (the timer keeps running): the motion ends there, and the
    result says it ended before it settled."""
    stream = motion_stream(seed=5)
    cut = stream.onset_index + 100
    _, events = run(messages(stream)[:cut])
    (motion,) = motions(events)
    assert motion.segment.end_reason == "stream_stopped"
    assert any("before it settled" in w for w in motion.warnings)


def test_restart_at_zero_starts_a_new_motion_cleanly() -> None:
    """A second run stamped from 0 (a simulator restarted): two motions, the second made only of the second
    run's samples, one restart counted, nothing lost or late."""
    first = motion_stream(seed=6, t0_s=50.0)
    second = motion_stream(seed=7, t0_s=0.0)
    msgs = messages(first)
    offset = msgs[-1].arrival_s + 0.02
    msgs += [Message(offset + k * 0.005, int(t), list(second.names), q)
             for k, (t, q) in enumerate(zip(second.stamps_ns, second.positions))]
    session, events = run(msgs)
    found = motions(events)
    assert len(found) == 2
    assert found[1].segment.trajectory.times_s[0] >= 0.0 and found[1].segment.end_s < 10.0
    assert_same_motion(found[1], reference(second))
    assert session.stats.restarts == 1 and session.stats.missing == 0


def test_one_swapped_pair_of_stamps_is_reordered_not_a_restart() -> None:
    """Two consecutive samples arriving in swapped order: put back in order, no restart, nothing dropped."""
    stream = motion_stream(seed=8)
    msgs = messages(stream)
    k = stream.onset_index + 30
    msgs[k].arrival_s, msgs[k + 1].arrival_s = msgs[k + 1].arrival_s, msgs[k].arrival_s
    msgs.sort(key=lambda m: m.arrival_s)
    session, events = run(msgs)
    (motion,) = motions(events)
    assert_same_motion(motion, reference(stream))
    assert session.stats.restarts == 0 and session.stats.late == 0


def test_sample_later_than_the_reorder_window_is_dropped_and_counted_not_a_restart() -> None:
    """One sample delayed by 20 samples (100 ms ≫ the 10 ms window): dropped, counted late, named in the motion's
    warnings; no restart, the motion is still found."""
    stream = motion_stream(seed=9)
    msgs = messages(stream)
    k = stream.onset_index + 30
    msgs[k].arrival_s += 0.1
    msgs.sort(key=lambda m: m.arrival_s)
    session, events = run(msgs)
    (motion,) = motions(events)
    assert session.stats.restarts == 0 and session.stats.late == 1
    assert any("too late" in w for w in motion.warnings)


def test_gaps_in_the_stamps_are_counted_as_lost_samples_and_reported() -> None:
    """5 samples missing in the middle of the motion: lost == 5, and the motion's warning says 5."""
    stream = motion_stream(seed=10)
    msgs = messages(stream)
    k = stream.onset_index + 40
    del msgs[k:k + 5]
    session, events = run(msgs)
    (motion,) = motions(events)
    assert session.stats.lost == 5 and session.stats.gaps == 1
    assert any(w.startswith("5 sample(s) missing") for w in motion.warnings)


def test_gap_longer_than_the_timeout_ends_the_motion_and_the_rest_is_refused_as_start_missed() -> None:
    """A 0.6 s hole in the stamps during a motion: the motion ends at the hole (with a warning); after it the
    robot is already moving, so what follows is refused (its start was not seen)."""
    stream = motion_stream(seed=11, motion_s=3.0)
    msgs = messages(stream)
    k = stream.onset_index + 30
    msgs = msgs[:k] + msgs[k + 120:]
    for msg in msgs[k:]:  # messages keep arriving: only the stamps jump
        msg.arrival_s -= 0.6
    _, events = run(msgs)
    found = motions(events)
    assert len(found) == 1 and found[0].segment.end_reason == "stream_gap"
    assert any("start was missed" in r.reason for r in refusals(events))


def test_unstamped_stream_is_stamped_on_arrival() -> None:
    """Every header stamp 0: the arrival times stamp the samples and the motion is found."""
    stream = motion_stream(seed=12)
    msgs = messages(stream)
    for msg in msgs:
        msg.stamp_ns = 0
    session, events = run(msgs)
    (motion,) = motions(events)
    assert motion.segment.start_s == pytest.approx(msgs[stream.onset_index].arrival_s, abs=1e-6)
    assert session.stats.restarts == 0


def test_stream_that_begins_in_the_middle_of_a_motion_is_refused() -> None:
    """The recognizer joins while the robot moves: no rest before the trigger, the motion is refused with a
    reason, never handed out for analysis."""
    stream = motion_stream(seed=13)
    _, events = run(messages(stream)[stream.onset_index + 10:])
    assert motions(events) == []
    (refused,) = refusals(events)
    assert "start was missed" in refused.reason


def test_stream_lacking_joints_the_pool_needs_is_refused_naming_them() -> None:
    stream = motion_stream(seed=14)
    _, events = run(messages(stream), required=("joint_0", "elbow"))
    assert motions(events) == []
    assert any("elbow" in r.reason for r in refusals(events))


def test_fragment_shorter_than_the_minimum_is_refused() -> None:
    """A bump of a few samples is refused (min_motion_samples), never analysed."""
    stream = motion_stream(seed=15)
    positions = np.full_like(stream.positions, 0.2)
    positions[stream.onset_index:stream.onset_index + 3, 0] += 0.05
    bump = Stream(stream.stamps_ns, stream.names, positions, stream.onset_index)
    session = StreamSession(PARAMS, SegmentationParams(speed_threshold=0.05, settle_time_s=0.05, speed_window_s=0.02,
                                                       pre_roll_s=0.0, min_motion_samples=50), "test")
    _, events = run(messages(bump), session)
    assert motions(events) == [] and refusals(events)


def test_analysis_after_a_joint_name_change_is_not_the_previous_robots_motion() -> None:
    """After a motion of robot A, robot B (other joint names) publishes: the on-demand target is B's buffer,
    never A's last motion."""
    a = motion_stream(seed=16)
    b = motion_stream(seed=17, t0_s=200.0)
    b.names = [f"other_{k}" for k in range(len(b.names))]
    session, events = run(messages(a))
    assert len(motions(events)) == 1 and session.analysis_target() is motions(events)[0]
    for count in (5, 400):
        run(messages(b)[:count], session, polls_after_s=0.0)
        target = session.analysis_target()
        if target is None:  # B's samples are still being sorted out (A's joints missing): nothing yet
            continue
        assert isinstance(target, MotionReady)
        assert all(name.startswith("other_") for name in target.segment.trajectory.joint_names)
    assert target is not None


def test_duplicated_joint_names_and_mismatched_sizes_are_rejected_and_counted() -> None:
    session = StreamSession(PARAMS, SEGMENTATION, "test")
    session.joint_state(NS, ["a", "a"], [0.0, 1.0], 1.0)
    session.joint_state(2 * NS, ["a", "b"], [0.0], 1.0)
    session.joint_state(3 * NS, ["a", "b"], [0.0, np.nan], 1.0)
    assert session.stats.rejected == 3
    texts = [e.text for e in session.take_events() if isinstance(e, Notice)]
    assert any("duplicated" in t for t in texts) and any("2 names but 1 positions" in t for t in texts)
    session.reject_message("cannot deserialize (bytes of another type)")  # what the node could not read at all
    assert (session.stats.rejected, session.stats.messages) == (4, 4)
    assert any("cannot deserialize" in e.text for e in session.take_events() if isinstance(e, Notice))


# ------------------------------------------------------------------------------------------ properties
STREAM = motion_stream(seed=20, n_joints=6, rest_before_s=0.4, motion_s=1.0, rest_after_s=0.6)
STREAM_REFERENCE = reference(STREAM)


@dataclass(frozen=True)
class Disturbance:
    seed: int
    parts: int
    shuffle_order: bool
    swaps: int
    stalls: int

    def apply(self) -> tuple[list[Message], list[tuple[float, float]]]:
        """The stream split over ``parts`` publishers (random joint partition), joint order shuffled per message
        if ``shuffle_order``, parts arriving in random order, ``swaps`` messages overtaken by the next sample
        (late by 6 ms < the 10 ms window) and ``stalls`` stalls of the receiving process (0.1-0.9 s)."""
        rng = np.random.default_rng(self.seed)
        n = len(STREAM.names)
        labels = rng.integers(0, self.parts, n)
        labels[: self.parts] = np.arange(self.parts)  # no empty part
        parts = [list(np.flatnonzero(labels == p)) for p in range(self.parts)]
        msgs = split(STREAM, parts, rng, self.shuffle_order)
        for k in rng.choice(len(msgs), self.swaps, replace=False):
            msgs[k].arrival_s += 0.006
        msgs.sort(key=lambda m: m.arrival_s)
        stalled = [stall(msgs, int(rng.integers(0, len(msgs))), float(rng.uniform(0.1, 0.9)))
                   for _ in range(self.stalls)]
        return msgs, stalled


disturbances = st.builds(Disturbance, seed=st.integers(0, 2**32 - 1), parts=st.integers(1, 3),
                         shuffle_order=st.booleans(), swaps=st.integers(0, 20), stalls=st.integers(0, 3))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(disturbances)
# found by hypothesis: a stall begins between the two parts of a sample, right after an on-time poll without
# messages; the late poll at the stall's end was counted as the second quiet poll and flushed the held sample
@example(Disturbance(seed=1, parts=2, shuffle_order=True, swaps=5, stalls=2))
def test_property_split_shuffled_swapped_stalled_streams_give_the_clean_motion(disturbance: Disturbance) -> None:
    """Whatever the split, joint order, arrival order within the window and stalls: exactly the clean stream's
    motion, nothing lost, late, incomplete or restarted."""
    msgs, stalls = disturbance.apply()
    session, events = run(msgs, stalls=stalls)
    found = motions(events)
    assert len(found) == 1, [getattr(e, "text", getattr(e, "reason", "")) for e in events]
    assert_same_motion(found[0], STREAM_REFERENCE)
    assert session.stats.missing == 0 and session.stats.restarts == 0 and found[0].warnings == []


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(0, len(STREAM.stamps_ns) - 1), max_size=15, unique=True).map(sorted))
def test_property_dropped_samples_are_all_counted(dropped: list[int]) -> None:
    """Any set of samples missing from the stream (after the first 10, which give the period, and before the
    last, whose absence no later stamp shows): lost equals how many are missing, never more, never a restart."""
    dropped = [k for k in dropped if 10 <= k < len(STREAM.stamps_ns) - 1]
    msgs = [m for k, m in enumerate(messages(STREAM)) if k not in set(dropped)]
    session, _ = run(msgs)
    assert session.stats.lost == len(dropped) and session.stats.restarts == 0 and session.stats.late == 0


@settings(max_examples=20, deadline=None)
@given(st.integers(50, len(STREAM.stamps_ns) - 50), st.floats(0.0, 5.0))
def test_property_restart_anywhere_never_mixes_runs(cut: int, back_to_s: float) -> None:
    """The stream restarts (stamps go back to any earlier time, 0 included) at any point of a first run: one
    restart, no motion holds samples of both runs, and the second run's motion is the clean one."""
    first = messages(STREAM)[:cut]
    again = motion_stream(seed=20, n_joints=6, rest_before_s=0.4, motion_s=1.0, rest_after_s=0.6, t0_s=back_to_s)
    offset = first[-1].arrival_s + 0.005
    second = [Message(offset + k * 0.005, int(t), list(again.names), q)
              for k, (t, q) in enumerate(zip(again.stamps_ns, again.positions))]
    session, events = run(first + second)
    assert session.stats.restarts == 1 and session.stats.missing == 0
    first_run_s = STREAM.stamps_ns[0] * 1e-9  # 100 s: the second run's stamps are all before it
    for motion in motions(events):
        in_first = motion.segment.trajectory.times_s >= first_run_s
        assert in_first.all() or not in_first.any()
    last = motions(events)[-1]
    assert last.segment.end_s < first_run_s
    np.testing.assert_array_equal(last.segment.trajectory.positions, STREAM_REFERENCE.segment.trajectory.positions)


def test_recording_that_begins_with_its_motion_is_analysed_with_a_warning_and_samples_reach_on_sample() -> None:
    """Offline (recording_start): a bag cut at the motion's first sample gives the motion with a warning, not a
    refusal; on_sample sees every complete sample once, in stamp order, in the settled joint order."""
    stream = motion_stream(seed=18)
    msgs = split(stream, [[0, 1, 2], [3, 4, 5, 6, 7]], np.random.default_rng(2), True)[2 * stream.onset_index:]
    seen: list[int] = []
    session = StreamSession(PARAMS, SEGMENTATION, "bag", recording_start=True,
                            on_sample=lambda stamp, values: seen.append(stamp))
    _, events = run(msgs, session)
    (motion,) = motions(events)
    assert any("no rest seen" in w for w in motion.warnings) and refusals(events) == []
    assert seen == sorted(seen) == [int(t) for t in stream.stamps_ns[stream.onset_index:]]
    assert sorted(session.joint_names) == sorted(stream.names) and session.stats.repair_warnings() == []


def test_a_publisher_lagging_the_other_by_more_than_the_reorder_window_is_still_merged() -> None:
    """Arms+head messages arrive 50 ms after legs+torso (5× the reorder window, under merge_wait_s): every sample
    is still merged, the motion is the clean one, nothing dropped."""
    stream = motion_stream(seed=19)
    msgs = split(stream, [[0, 1, 2], [3, 4, 5, 6, 7]], np.random.default_rng(3), False)
    for msg in msgs:
        if "joint_3" in msg.names:
            msg.arrival_s += 0.05
    msgs.sort(key=lambda m: m.arrival_s)
    session, events = run(msgs)
    (motion,) = motions(events)
    assert_same_motion(motion, reference(stream))
    assert session.stats.missing == 0
