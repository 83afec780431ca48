"""Motion segmentation of a joint stream: a bounded sample buffer that cuts out one motion at a time.

The recognizer of the paper analyses one motion (Sec. V: each motion of Table I starts from rest in
half-sitting and converges). On a live stream the motions have to be found first. A motion *starts* when the
joint speed rises above ``speed_threshold`` and *ends* once the speed has stayed below it for
``settle_time_s`` (or when the stream stops, see :meth:`MotionSegmenter.close`).

The joint speed is the largest least-squares slope of the joint positions over the last ``speed_window_s``::

    speed(t) = max_j |Σ_k (t_k - t̄)(q_jk - q̄_j)| / Σ_k (t_k - t̄)²      [rad/s],  t - w ≤ t_k ≤ t

which averages position noise over the window instead of amplifying it like a one-sample difference (the
slope's noise is about σ·√12 / (w·√N) for N samples of noise σ), so a noisy rest (mocap IK output) does not
trigger. The speed is 0 until the samples span the window. It is computed for a whole batch of samples at
once from prefix sums (:meth:`MotionSegmenter.add_many`), so a 1 kHz stream costs a few µs per sample.

Where a motion starts: the speed estimate lags by up to ``w`` and the paper's exponential-decrease tasks
(eq. 1) move fastest at t = 0, so at the trigger the segmenter looks back ``speed_window_s + pre_roll_s`` and
cuts the segment at the motion's *onset*: the last sample that is still at the rest configuration (within
4 σ of the rest's own noise, measured on the samples before it). Rest samples before an exponential motion
are not part of the motion (they made the recognizer pick wrong sets for motions 1 and 3b).

A motion is only trusted if its start was seen: the buffer must have shown rest (a speed estimate below the
threshold over a full window) before the trigger. A stream that begins already moving (the recognizer joined
in the middle of a motion, or after a gap) yields a segment with ``rest_before=False``; what to do with it
is the caller's decision (the live :mod:`~task_recognition.stream` session refuses it).

Base placements (when the source has them) arrive on their own stream: :meth:`MotionSegmenter.add_base_pose`
keeps them in a second bounded buffer and each segment gets, per joint sample, the pose of the same stamp
(within :data:`~task_recognition.base_poses.BASE_MATCH_TOLERANCE_S`); if any sample has none, the segment carries no base poses at all and the
base is reconstructed from the support foot (:func:`~task_recognition.trajectory.to_configurations`). No pose is
ever borrowed from another stamp: a "settled" exponential tail still moves (below the speed threshold), and a
stale base pose there would be read as motion. When the joint stream runs ahead of the base stream (a burst, or
the last samples of a motion), :meth:`MotionSegmenter.attach_base_poses` completes the segment once the poses
are in.

Nothing here knows about ROS: the stream session (or ``analyze``) feeds stamped samples in and gets
:class:`Segment`s out.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .base_poses import BasePoseBuffer
from .errors import TrajectoryError
from .joint_speed import onset_index, window_speeds
from .segments import AddResult, BatchResult, Segment, SegmentationParams
from .trajectory import JointTrajectory

NOISE_MEMORY_SAMPLES = 400  # the position noise is a running mean over about this many samples


class _Ring:
    """Stamps (C,) and rows (C, n) of the newest ≤ C samples, addressed by absolute sample index."""

    def __init__(self, capacity: int, width: int) -> None:
        self.capacity = capacity
        self._times = np.empty(min(capacity, 4096))
        self._rows = np.empty((self._times.size, width))
        self.total = 0  # samples ever appended = absolute index of the next one
        self.count = 0

    @property
    def first(self) -> int:
        return self.total - self.count

    def _grow(self, needed: int) -> None:
        size = self._times.size
        if needed <= size or size >= self.capacity:
            return
        new = min(self.capacity, max(needed, 2 * size))
        order = self._index(self.first, self.total)
        times, rows = np.empty(new), np.empty((new, self._rows.shape[1]))
        first = self.first
        times[np.arange(first, self.total) % new] = self._times[order]
        rows[np.arange(first, self.total) % new] = self._rows[order]
        self._times, self._rows = times, rows

    def _index(self, begin: int, end: int) -> np.ndarray:
        return np.arange(begin, end) % self._times.size

    def append(self, times: np.ndarray, rows: np.ndarray) -> int:
        """Append (N ≤ capacity) samples; how many of the oldest were dropped."""
        n = times.size
        self._grow(self.count + n)
        where = self._index(self.total, self.total + n)
        self._times[where] = times
        self._rows[where] = rows
        self.total += n
        kept = min(self.count + n, self._times.size)
        dropped = self.count + n - kept
        self.count = kept
        return dropped

    def times(self, begin: int, end: int | None = None) -> np.ndarray:
        return self._times[self._index(begin, self.total if end is None else end)]

    def rows(self, begin: int, end: int | None = None) -> np.ndarray:
        return self._rows[self._index(begin, self.total if end is None else end)]

    def search(self, t: float) -> int:
        """Absolute index of the oldest buffered sample stamped at or after ``t`` (``total`` if none)."""
        low, high = self.first, self.total
        while low < high:
            mid = (low + high) // 2
            if self.time_at(mid) < t:
                low = mid + 1
            else:
                high = mid
        return low

    def time_at(self, index: int) -> float:
        return float(self._times[index % self._times.size])

    def clear(self) -> None:
        self.count = 0


class MotionSegmenter:
    """Bounded buffer of stamped joint samples that cuts out motions (see the module docstring).

    Samples enter with :meth:`add` or, faster, :meth:`add_many`; a completed motion comes back in the result
    and stays available as :attr:`last_segment`. :meth:`snapshot` returns the whole buffer as a trajectory.
    The buffer keeps at most ``max_buffer_samples`` samples: the oldest are dropped and counted in
    :attr:`dropped_samples`; a motion that lost its beginning that way is marked ``truncated``.
    """

    def __init__(self, joint_names: Sequence[str], params: SegmentationParams, source: str = "joint stream") -> None:
        params.validate()
        if not joint_names:
            msg = f"{source}: no joint names"
            raise TrajectoryError(msg)
        self.joint_names = list(joint_names)
        self.params = params
        self.source = source
        self._ring = _Ring(params.max_buffer_samples, len(self.joint_names))
        self._base = BasePoseBuffer(params.max_buffer_samples)
        self.dropped_samples = 0
        self.last_segment: Segment | None = None
        self._motion_start: int | None = None  # absolute index of the first sample of the current motion
        self._trigger_s = 0.0
        self._below_since: float | None = None  # stamp since which the speed is below the threshold
        self._segment_floor = 0  # absolute index before which a new motion may not start (end of last one)
        self._truncated = False
        self._rest_seen = False  # a covered-window speed below the threshold since the buffer (re)started
        self._rest_before = False  # ... before the trigger of the current motion
        self.speed = 0.0  # last speed estimate [rad/s]
        self._abs_d2 = np.zeros(len(self.joint_names))  # running mean |Δ²q| per joint [rad]
        self._d2_count = 0

    @property
    def noise_rad(self) -> np.ndarray:
        """Estimated position noise σ per joint [rad], from second differences (a smooth motion adds ≈ q̈·dt²,
        far below any sensor noise at the rates streams have): E|Δ²q| = σ·sqrt(6)·sqrt(2/π) for white noise."""
        return self._abs_d2 / (np.sqrt(6.0) * np.sqrt(2.0 / np.pi))

    @property
    def in_motion(self) -> bool:
        return self._motion_start is not None

    @property
    def n_buffered(self) -> int:
        return self._ring.count

    @property
    def last_stamp_s(self) -> float | None:
        """Stamp of the newest buffered sample [s] (None when empty)."""
        return self._ring.time_at(self._ring.total - 1) if self._ring.count else None

    def may_settle_by(self, t_s: float) -> bool:
        """Whether the motion in progress may have ended by stamp ``t_s`` (if the speed stays below the threshold)."""
        since = self._below_since if self._below_since is not None else self.last_stamp_s
        return self.in_motion and since is not None and t_s - since >= self.params.settle_time_s - 1e-9

    def add_base_pose(self, t_s: float, pose: np.ndarray) -> None:
        """Store the base placement ``[x, y, z, qx, qy, qz, qw]`` stamped ``t_s`` [s] (any order w.r.t. joints)."""
        self._base.add(t_s, pose)

    def add(self, t_s: float, positions: np.ndarray) -> AddResult:
        """Append one joint sample (stamp [s], joint positions (n,) in ``joint_names`` order)."""
        positions = np.asarray(positions, dtype=float).reshape(-1)
        if positions.size != len(self.joint_names):
            return AddResult(rejected=f"{positions.size} positions, expected {len(self.joint_names)}")
        batch = self.add_many(np.array([t_s], dtype=float), positions[None, :])
        return AddResult(started=bool(batch.started_s), segment=batch.segments[0] if batch.segments else None,
                         discarded=batch.discarded[0] if batch.discarded else 0, dropped=batch.dropped,
                         rejected=batch.rejected_reason)

    def add_many(self, times_s: np.ndarray, positions: np.ndarray) -> BatchResult:
        """Append samples (stamps (N,) [s], positions (N, n) in ``joint_names`` order), in stamp order.

        Samples with a non-finite value, or a stamp not after every earlier one, are skipped and counted.
        """
        out = BatchResult()
        times_s = np.asarray(times_s, dtype=float).reshape(-1)
        positions = np.asarray(positions, dtype=float)
        if positions.shape != (times_s.size, len(self.joint_names)):
            out.rejected, out.rejected_reason = times_s.size, \
                f"positions of shape {positions.shape}, expected ({times_s.size}, {len(self.joint_names)})"
            return out
        keep = self._usable(times_s, positions, out)
        times_s, positions = times_s[keep], positions[keep]
        chunk = max(1, self._ring.capacity // 2)  # a chunk never overwrites the history its speeds need
        for begin in range(0, times_s.size, chunk):
            self._add_chunk(times_s[begin:begin + chunk], positions[begin:begin + chunk], out)
        return out

    def _usable(self, times_s: np.ndarray, positions: np.ndarray, out: BatchResult) -> np.ndarray:
        finite = np.isfinite(times_s) & np.all(np.isfinite(positions), axis=1)
        last = self.last_stamp_s if self._ring.count else -np.inf
        previous = np.maximum.accumulate(np.concatenate([[last], np.where(finite, times_s, -np.inf)]))[:-1]
        keep = finite & (times_s > previous)
        if not keep.all():
            k = int(np.argmin(keep))
            out.rejected = int(np.count_nonzero(~keep))
            out.rejected_reason = "non-finite stamp or position" if not finite[k] else \
                f"stamp {times_s[k]:.6f} s is not after the previous one ({previous[k]:.6f} s)"
        return keep

    def _add_chunk(self, times_s: np.ndarray, positions: np.ndarray, out: BatchResult) -> None:
        if times_s.size == 0:
            return
        ring = self._ring
        first_new = ring.total
        history_from = ring.search(times_s[0] - self.params.speed_window_s - 1e-9)  # one window of history
        dropped = ring.append(times_s, positions)
        history_from = max(history_from, ring.first)
        out.dropped += dropped
        self.dropped_samples += dropped
        if self._motion_start is not None and dropped and self._motion_start < ring.first:
            self._truncated = True
        span_t, span_q = ring.times(history_from), ring.rows(history_from)
        self._update_noise(span_q, first_new - history_from)
        speeds, covered = window_speeds(span_t, span_q, first_new - history_from, self.params.speed_window_s,
                                        self.noise_rad)
        threshold, settle = self.params.speed_threshold, self.params.settle_time_s
        for k, (t, speed, full) in enumerate(zip(times_s.tolist(), speeds.tolist(), covered.tolist())):
            index = first_new + k
            if self._motion_start is None:
                if speed > threshold:
                    self._start_motion(index, t)
                    out.started_s.append(t)
                elif full:
                    self._rest_seen = True
                continue
            if speed > threshold:
                self._below_since = None
            elif self._below_since is None:
                self._below_since = t
            elif t - self._below_since >= settle - 1e-9:
                self._finish(out, "settled", end=index + 1)
        self.speed = float(speeds[-1])

    def _update_noise(self, span_q: np.ndarray, first_new: int) -> None:
        """Running mean of |Δ²q| over the new samples (those with two samples before them)."""
        first = max(first_new, 2)
        if span_q.shape[0] <= first:
            return
        d2 = np.abs(span_q[first:] - 2.0 * span_q[first - 1:-1] + span_q[first - 2:-2])  # (m, n)
        m = d2.shape[0]
        self._d2_count += m
        weight = min(1.0, m / min(self._d2_count, NOISE_MEMORY_SAMPLES))
        self._abs_d2 += weight * (d2.mean(axis=0) - self._abs_d2)

    def _start_motion(self, index: int, t_s: float) -> None:
        ring = self._ring
        reach = self.params.speed_window_s + self.params.pre_roll_s
        first = max(ring.first, self._segment_floor)
        times = ring.times(first, index + 1)
        start = first + int(np.searchsorted(times, t_s - reach - 1e-9, side="left"))
        self._rest_before = self._rest_seen
        if self._rest_before:
            start += onset_index(ring.rows(start, index + 1))
        self._motion_start = start
        self._trigger_s = t_s
        self._below_since = None
        self._truncated = False

    def _finish(self, out: BatchResult, reason: str, end: int | None = None) -> None:
        if self._motion_start is None:
            return
        ring = self._ring
        end = ring.total if end is None else end
        start = max(self._motion_start, ring.first)
        n = end - start
        settled_from = self._below_since if reason == "settled" else None
        self._motion_start = None
        self._below_since = None
        self._segment_floor = end
        if n < self.params.min_motion_samples:
            out.discarded.append(n)
            return
        segment = Segment(self._slice(start, end), self._trigger_s, reason, self._truncated, settled_from,
                          self._rest_before)
        self.last_segment = segment
        out.segments.append(segment)

    def _slice(self, begin: int, end: int | None = None) -> JointTrajectory:
        """Buffered samples of absolute indices ``begin:end``, as a trajectory."""
        times = self._ring.times(begin, end)
        return JointTrajectory(times, list(self.joint_names), self._ring.rows(begin, end),
                               self._base.matching(times), self.source)

    def attach_base_poses(self, segment: Segment) -> bool:
        """Give ``segment`` its base poses if the base buffer now covers it; whether it has them."""
        if segment.trajectory.base_poses is None:
            poses = self._base.matching(segment.trajectory.times_s)
            if poses is not None:
                segment.trajectory.base_poses = poses
        return segment.trajectory.base_poses is not None

    @property
    def has_base_poses(self) -> bool:
        """Whether base poses are buffered (the source publishes them)."""
        return bool(self._base)

    @property
    def newest_base_stamp_s(self) -> float | None:
        """Stamp of the newest buffered base pose [s] (None when there is none)."""
        return self._base.newest_s

    def close(self, reason: str = "stream_stopped") -> AddResult:
        """End the current motion now (the stream stopped, or ``reason``); its segment is returned as by :meth:`add`."""
        batch = BatchResult()
        if self._motion_start is not None:
            self._finish(batch, reason)
        return AddResult(segment=batch.segments[0] if batch.segments else None,
                         discarded=batch.discarded[0] if batch.discarded else 0)

    def snapshot(self) -> Segment | None:
        """The whole buffer as a segment (``end_reason='buffer'``), or None if it holds under 3 samples."""
        ring = self._ring
        if ring.count < 3:
            return None
        truncated = self.dropped_samples > 0
        trigger = self._trigger_s if self.in_motion else ring.time_at(ring.first)
        return Segment(self._slice(ring.first), trigger, "buffer", truncated, rest_before=self._rest_seen)

    def reset(self) -> None:
        """Forget every buffered joint sample and the current motion (e.g. the stream restarted).

        Base poses are kept: they are matched by stamp, and their buffer restarts by itself when their stamps
        go back (the poses of the new run may already have arrived)."""
        self._ring.clear()
        self._motion_start = None
        self._below_since = None
        self._segment_floor = self._ring.total
        self._rest_seen = False
        self.speed = 0.0
