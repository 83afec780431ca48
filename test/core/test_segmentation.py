"""Properties of the motion segmentation (task_recognition.segmentation), on synthetic joint streams."""

from __future__ import annotations

import numpy as np
import pytest

from task_recognition.errors import ConfigError, TrajectoryError
from task_recognition.segmentation import MotionSegmenter, SegmentationParams

RATE_HZ = 200.0
DT = 1.0 / RATE_HZ
N_JOINTS = 32
NAMES = [f"joint_{k}" for k in range(N_JOINTS)]
PARAMS = SegmentationParams(speed_threshold=0.05, settle_time_s=0.3, speed_window_s=0.1, pre_roll_s=0.05,
                            max_buffer_samples=5000, min_motion_samples=20)


def exponential_motion(rng: np.random.Generator, rest_before_s: float, rest_after_s: float, noise: float):
    """Rest, then an exponential convergence (eq. 1: fastest at its start) on a few joints, then rest.

    Returns stamps (T,), positions (T, n), the motion start t0 and the time the slowest joint's speed falls
    under the threshold for good.
    """
    gains = rng.uniform(1.5, 5.0, size=N_JOINTS)  # λ [1/s]
    amplitudes = np.where(rng.random(N_JOINTS) < 0.3, rng.uniform(0.2, 0.8, size=N_JOINTS), 0.0)  # [rad]
    amplitudes[0] = 0.5
    t0 = rest_before_s
    # speed a λ e^{-λ τ} drops under the threshold at τ = ln(a λ / thr) / λ
    with np.errstate(divide="ignore"):
        tau = np.where(amplitudes > 0, np.log(amplitudes * gains / PARAMS.speed_threshold) / gains, 0.0)
    t_slow = t0 + float(tau.max())
    duration = t_slow + rest_after_s
    times = np.arange(0.0, duration, DT)
    tau_t = np.clip(times - t0, 0.0, None)[:, None]  # (T, 1)
    positions = amplitudes * (1.0 - np.exp(-gains * tau_t))  # (T, n)
    positions = positions + noise * rng.standard_normal(positions.shape)
    return times + 100.0, positions, t0 + 100.0, t_slow + 100.0


def feed(segmenter: MotionSegmenter, times: np.ndarray, positions: np.ndarray):
    results = [segmenter.add(t, q) for t, q in zip(times, positions)]
    return [r.segment for r in results if r.segment is not None], results


@pytest.mark.parametrize("seed", range(6))
def test_motion_between_rests_is_cut_to_its_moving_span_plus_settle_margin(seed: int) -> None:
    """One segment per motion: it starts at the last rest sample before t0 at the latest (the first moving
    sample is included, even though exponential tasks start at full speed) and no earlier than the
    pre-roll; it ends between the settle time and settle time + speed window after the speed fell under
    the threshold."""
    rng = np.random.default_rng(seed)
    noise = [0.0, 1e-4, 5e-4][seed % 3]
    times, positions, t0, t_slow = exponential_motion(rng, rest_before_s=rng.uniform(0.3, 1.0), rest_after_s=1.5,
                                                      noise=noise)
    segmenter = MotionSegmenter(NAMES, PARAMS)
    segments, _ = feed(segmenter, times, positions)
    assert len(segments) == 1
    segment = segments[0]
    assert segment.end_reason == "settled" and not segment.truncated
    last_rest = times[times <= t0][-1]
    assert segment.start_s <= last_rest  # so the first moving sample, right after it, is in the segment
    assert segment.start_s >= t0 - PARAMS.speed_window_s - PARAMS.pre_roll_s - 2 * DT
    margin = PARAMS.settle_time_s
    blur = 400.0 * noise  # noise moves the threshold crossing of the slow exponential tail (≈ 0.2 s at 0.5 mrad)
    lower = t_slow + margin - PARAMS.speed_window_s - 2 * DT - blur
    assert lower <= segment.end_s <= t_slow + margin + PARAMS.speed_window_s + 2 * DT + blur
    np.testing.assert_array_equal(segment.trajectory.positions[0], positions[np.searchsorted(times, segment.start_s)])
    assert segmenter.last_segment is segment and not segmenter.in_motion


def test_motion_at_the_very_first_sample_is_kept_from_sample_zero() -> None:
    """A stream that starts moving at once (the paper's motions start at t = 0) keeps its first sample."""
    rng = np.random.default_rng(7)
    times, positions, t0, _ = exponential_motion(rng, rest_before_s=0.0, rest_after_s=1.0, noise=0.0)
    segments, _ = feed(MotionSegmenter(NAMES, PARAMS), times, positions)
    assert len(segments) == 1 and segments[0].start_s == times[0] == t0


def test_two_motions_give_two_segments_that_do_not_overlap() -> None:
    """Consecutive motions separated by a rest longer than the settle time are two segments, in order."""
    rng = np.random.default_rng(3)
    t1, p1, _, _ = exponential_motion(rng, 0.5, 1.0, 0.0)
    t2, p2, _, _ = exponential_motion(rng, 0.5, 1.0, 0.0)
    times = np.concatenate([t1, t2 + (t1[-1] - t2[0]) + DT])
    positions = np.concatenate([p1, p2 + p1[-1]])
    segments, _ = feed(MotionSegmenter(NAMES, PARAMS), times, positions)
    assert len(segments) == 2
    assert segments[0].end_s < segments[1].start_s


@pytest.mark.parametrize("seed", range(4))
def test_noisy_rest_does_not_trigger(seed: int) -> None:
    """10 s of rest with 1 mrad position noise on every joint (mocap-IK level) starts no motion."""
    rng = np.random.default_rng(100 + seed)
    times = 50.0 + np.arange(0.0, 10.0, DT)
    positions = 0.3 + 1e-3 * rng.standard_normal((times.size, N_JOINTS))
    segmenter = MotionSegmenter(NAMES, PARAMS)
    _, results = feed(segmenter, times, positions)
    assert not any(r.started for r in results)
    assert segmenter.last_segment is None and segmenter.speed < PARAMS.speed_threshold


def test_bounded_buffer_drops_the_oldest_samples_and_counts_them() -> None:
    """Past max_buffer_samples the oldest samples go, each add says so, and the snapshot starts later."""
    params = SegmentationParams(max_buffer_samples=100, min_motion_samples=20)
    segmenter = MotionSegmenter(NAMES, params)
    times = np.arange(150) * DT
    _, results = feed(segmenter, times, np.zeros((150, N_JOINTS)))
    assert segmenter.n_buffered == 100 and segmenter.dropped_samples == 50
    assert [r.dropped for r in results] == [0] * 100 + [1] * 50
    snapshot = segmenter.snapshot()
    assert snapshot is not None and snapshot.truncated
    np.testing.assert_allclose(snapshot.trajectory.times_s, times[50:])


def test_motion_longer_than_the_buffer_is_marked_truncated() -> None:
    """A motion that outlives the buffer comes out with its newest samples only, flagged truncated."""
    params = SegmentationParams(speed_threshold=0.05, settle_time_s=0.2, max_buffer_samples=200)
    segmenter = MotionSegmenter(NAMES, params)
    times = np.arange(0.0, 3.0, DT)
    positions = np.zeros((times.size, N_JOINTS))
    moving = times < 2.0
    positions[:, 0] = np.where(moving, 0.2 * times, 0.4)  # 0.2 rad/s for 2 s (400 samples), then rest
    segments, _ = feed(segmenter, times, positions)
    assert len(segments) == 1 and segments[0].truncated
    assert segments[0].n_samples <= 200


def test_stream_stop_closes_the_motion_in_progress() -> None:
    """close() ends a motion whose stream stopped before it settled (reason 'stream_stopped')."""
    rng = np.random.default_rng(11)
    times, positions, _, t_slow = exponential_motion(rng, 0.2, 0.0, 0.0)
    cut = times < t_slow - 0.2
    segmenter = MotionSegmenter(NAMES, PARAMS)
    segments, _ = feed(segmenter, times[cut], positions[cut])
    assert segments == [] and segmenter.in_motion
    closed = segmenter.close().segment
    assert closed is not None and closed.end_reason == "stream_stopped" and closed.end_s == times[cut][-1]


def test_short_bump_is_discarded_not_segmented() -> None:
    """A motion of fewer than min_motion_samples samples is reported as discarded, not as a segment."""
    params = SegmentationParams(speed_threshold=0.05, settle_time_s=0.05, speed_window_s=0.02, pre_roll_s=0.0,
                                min_motion_samples=50)
    segmenter = MotionSegmenter(NAMES, params)
    times = np.arange(0.0, 1.0, DT)
    positions = np.zeros((times.size, N_JOINTS))
    positions[(times > 0.5), 0] = 0.01  # one step: a few samples of high speed
    segments, results = feed(segmenter, times, positions)
    assert segments == [] and any(r.discarded for r in results)


def test_samples_with_non_increasing_stamps_or_wrong_size_are_rejected_with_a_reason() -> None:
    """A repeated stamp or a sample of the wrong width is not buffered, and the result says why."""
    segmenter = MotionSegmenter(NAMES, PARAMS)
    assert segmenter.add(1.0, np.zeros(N_JOINTS)).rejected == ""
    assert "not after" in segmenter.add(1.0, np.zeros(N_JOINTS)).rejected
    assert "expected 32" in segmenter.add(2.0, np.zeros(3)).rejected
    assert segmenter.n_buffered == 1


@pytest.mark.parametrize(("field", "value"), [("speed_threshold", 0.0), ("settle_time_s", -1.0),
                                              ("max_buffer_samples", 2), ("min_motion_samples", 1)])
def test_invalid_parameters_are_refused_naming_the_field(field: str, value: float) -> None:
    params = SegmentationParams(**{field: value})
    with pytest.raises(ConfigError, match=field):
        MotionSegmenter(NAMES, params)


def test_empty_joint_list_is_refused() -> None:
    with pytest.raises(TrajectoryError):
        MotionSegmenter([], PARAMS)


def test_base_poses_are_matched_to_joint_samples_by_stamp_whatever_their_arrival_order() -> None:
    """Base poses given before or after their joint samples end up on the sample of the same stamp (a segment
    whose last pose is not there yet gets its poses once it is); a segment with one sample lacking its pose
    carries no base poses at all."""
    rng = np.random.default_rng(5)
    times, positions, _, _ = exponential_motion(rng, 0.3, 1.0, 0.0)
    poses = np.zeros((times.size, 7))
    poses[:, 0] = times  # x encodes the stamp
    poses[:, 6] = 1.0
    segmenter = MotionSegmenter(NAMES, PARAMS)
    for k, (t, q) in enumerate(zip(times, positions)):
        if k % 2:
            segmenter.add_base_pose(t, poses[k])
        segmenter.add(t, q)
        if not k % 2:
            segmenter.add_base_pose(t, poses[k])
    segment = segmenter.last_segment
    assert segment is not None
    assert segmenter.attach_base_poses(segment)
    np.testing.assert_allclose(segment.trajectory.base_poses[:, 0], segment.trajectory.times_s)

    missing = MotionSegmenter(NAMES, PARAMS)
    for k, (t, q) in enumerate(zip(times, positions)):
        if k != 100:
            missing.add_base_pose(t, poses[k])
        missing.add(t, q)
    assert missing.last_segment is not None and missing.last_segment.trajectory.base_poses is None


def test_restarted_streams_keep_the_new_runs_base_poses_and_forget_the_old_ones() -> None:
    """A second run with the same stamps (bag played twice): base poses of the new run that arrive before the
    joint stream's restart is noticed are kept, those of the old run are not used."""
    rng = np.random.default_rng(9)
    times, positions, _, _ = exponential_motion(rng, 0.3, 1.0, 0.0)
    segmenter = MotionSegmenter(NAMES, PARAMS)
    for run in (1.0, 2.0):
        for k, (t, q) in enumerate(zip(times, positions)):
            segmenter.add_base_pose(t, [run, 0, 0, 0, 0, 0, 1])
            if segmenter.last_stamp_s is not None and t < segmenter.last_stamp_s:
                segmenter.reset()
            segmenter.add(t, q)
    segment = segmenter.last_segment
    assert segment is not None and segment.trajectory.base_poses is not None
    assert np.all(segment.trajectory.base_poses[:, 0] == 2.0)


def test_segment_completed_before_its_base_poses_gets_them_once_they_arrive() -> None:
    """Joint stream ahead of the base stream (a burst): the segment ends without base poses and
    attach_base_poses completes it once they are in, each on the sample of its stamp."""
    rng = np.random.default_rng(13)
    times, positions, _, _ = exponential_motion(rng, 0.3, 1.0, 0.0)
    poses = np.zeros((times.size, 7))
    poses[:, 0], poses[:, 6] = times, 1.0
    segmenter = MotionSegmenter(NAMES, PARAMS)
    half = times.size // 2
    for k in range(half):
        segmenter.add_base_pose(times[k], poses[k])
    segments, _ = feed(segmenter, times, positions)
    assert len(segments) == 1 and segments[0].trajectory.base_poses is None
    assert not segmenter.attach_base_poses(segments[0])
    for k in range(half, times.size):
        segmenter.add_base_pose(times[k], poses[k])
    assert segmenter.attach_base_poses(segments[0])
    np.testing.assert_allclose(segments[0].trajectory.base_poses[:, 0], segments[0].trajectory.times_s)
