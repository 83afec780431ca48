"""Motion segmentation of a joint stream: a bounded sample buffer that cuts out one motion at a time.

The recognizer of the paper analyses one motion (Sec. V: each motion of Table I starts from rest in
half-sitting and converges). On a live stream the motions have to be found first. A motion *starts* when the
joint speed rises above ``speed_threshold`` and *ends* once the speed has stayed below it for
``settle_time_s`` (or when the stream stops, see :meth:`MotionSegmenter.close`).

The joint speed is the largest least-squares slope of the joint positions over the last ``speed_window_s``::

    speed(t) = max_j |Σ_k (t_k - t̄)(q_jk - q̄_j)| / Σ_k (t_k - t̄)²      [rad/s],  t - w ≤ t_k ≤ t

which averages position noise over the window instead of amplifying it like a one-sample difference (the
slope's noise is about σ·√12 / (w·√N) for N samples of noise σ), so a noisy rest (mocap IK output) does not
trigger. The speed is 0 until the samples span the window. Because the speed estimate lags by up to ``w`` and the paper's
exponential-decrease tasks (eq. 1) move fastest at t = 0, the segment keeps a pre-roll of
``speed_window_s + pre_roll_s`` before the trigger: the first moving sample is part of the segment.

Base placements (when the source has them) arrive on their own stream: :meth:`MotionSegmenter.add_base_pose`
keeps them in a second bounded buffer and each segment gets, per joint sample, the pose of the same stamp
(within ``BASE_MATCH_TOLERANCE_S``); if any sample has none, the segment carries no base poses at all and the
base is reconstructed from the support foot (:func:`~task_recognition.trajectory.to_configurations`). No pose is
ever borrowed from another stamp: a "settled" exponential tail still moves (below the speed threshold), and a
stale base pose there would be read as motion. When the joint stream runs ahead of the base stream (a burst, or
the last samples of a motion), :meth:`MotionSegmenter.attach_base_poses` completes the segment once the poses
are in.

Nothing here knows about ROS: the recognizer node feeds stamped samples in and gets :class:`Segment`s out.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import ConfigError, TrajectoryError
from .trajectory import JointTrajectory

BASE_MATCH_TOLERANCE_S = 5e-4  # a base pose belongs to a joint sample if their stamps differ by at most this [s]


@dataclass(frozen=True)
class SegmentationParams:
    """Thresholds of the segmentation (validated by :meth:`validate`).

    Attributes:
        speed_threshold: joint speed above which the robot is moving [rad/s].
        settle_time_s: how long the speed must stay below the threshold for a motion to end [s].
        speed_window_s: window of the least-squares speed estimate [s].
        pre_roll_s: extra samples kept before the trigger (beyond the speed window) [s].
        max_buffer_samples: capacity of the buffer; the oldest samples are dropped beyond it.
        min_motion_samples: motions with fewer samples are discarded (a bump, not a motion).
    """

    speed_threshold: float = 0.05
    settle_time_s: float = 0.5
    speed_window_s: float = 0.1
    pre_roll_s: float = 0.05
    max_buffer_samples: int = 20000
    min_motion_samples: int = 20

    def validate(self, where: str = "segmentation") -> None:
        """Raise a :class:`ConfigError` naming the first invalid field."""
        checks = [
            ("speed_threshold", self.speed_threshold > 0.0, "must be > 0 [rad/s]"),
            ("settle_time_s", self.settle_time_s > 0.0, "must be > 0 [s]"),
            ("speed_window_s", self.speed_window_s > 0.0, "must be > 0 [s]"),
            ("pre_roll_s", self.pre_roll_s >= 0.0, "must be >= 0 [s]"),
            ("max_buffer_samples", self.max_buffer_samples >= 10, "must be >= 10"),
            ("min_motion_samples", self.min_motion_samples >= 3, "must be >= 3"),
        ]
        for name, ok, rule in checks:
            value = getattr(self, name)
            if not ok or not np.isfinite(value):
                msg = f"{where}: {name}={value!r} {rule}"
                raise ConfigError(msg)


@dataclass
class Segment:
    """One segmented motion.

    Attributes:
        trajectory: the samples of the motion, pre-roll and settle margin included.
        trigger_s: stamp at which the speed crossed the threshold [s].
        end_reason: ``settled`` (speed below threshold for the settle time), ``stream_stopped``
            (:meth:`MotionSegmenter.close`) or ``buffer`` (snapshot of the buffer, no motion detected).
        truncated: the buffer overflowed during the motion: its beginning was dropped.
        settled_from_s: stamp from which the speed stayed below the threshold (``settled`` only) [s].
    """

    trajectory: JointTrajectory
    trigger_s: float
    end_reason: str
    truncated: bool = False
    settled_from_s: float | None = None

    @property
    def start_s(self) -> float:
        return float(self.trajectory.times_s[0])

    @property
    def end_s(self) -> float:
        return float(self.trajectory.times_s[-1])

    @property
    def n_samples(self) -> int:
        return self.trajectory.n_samples

    def describe(self) -> dict[str, object]:
        """JSON-friendly summary (for the recognizer's report)."""
        return {
            "start_s": self.start_s,
            "end_s": self.end_s,
            "trigger_s": self.trigger_s,
            "samples": self.n_samples,
            "end_reason": self.end_reason,
            "truncated": self.truncated,
        }


@dataclass
class AddResult:
    """What one :meth:`MotionSegmenter.add` call changed."""

    started: bool = False  # a motion started at this sample
    segment: Segment | None = None  # a motion ended at this sample
    discarded: int = 0  # a motion ended but had fewer than min_motion_samples samples
    dropped: int = 0  # samples dropped from the buffer by this call (buffer full)
    rejected: str = ""  # why the sample was not used (non-increasing stamp, wrong size)


class MotionSegmenter:
    """Bounded buffer of stamped joint samples that cuts out motions (see the module docstring).

    Samples enter with :meth:`add`; a completed motion comes back in :attr:`AddResult.segment` and stays
    available as :attr:`last_segment`. :meth:`snapshot` returns the whole buffer as a trajectory. The
    buffer keeps at most ``max_buffer_samples`` samples: the oldest are dropped and counted in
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
        self._times: deque[float] = deque(maxlen=params.max_buffer_samples)
        self._positions: deque[np.ndarray] = deque(maxlen=params.max_buffer_samples)
        self._base_times: deque[float] = deque(maxlen=params.max_buffer_samples)
        self._base_poses: deque[np.ndarray] = deque(maxlen=params.max_buffer_samples)
        self._total = 0  # samples ever accepted; absolute index of the next sample
        self.dropped_samples = 0
        self.last_segment: Segment | None = None
        self._motion_start: int | None = None  # absolute index of the first sample of the current motion
        self._trigger_s = 0.0
        self._below_since: float | None = None  # stamp since which the speed is below the threshold
        self._segment_floor = 0  # absolute index before which a new motion may not start (end of last one)
        self._truncated = False
        self.speed = 0.0  # last speed estimate [rad/s]

    @property
    def in_motion(self) -> bool:
        return self._motion_start is not None

    @property
    def n_buffered(self) -> int:
        return len(self._times)

    @property
    def last_stamp_s(self) -> float | None:
        """Stamp of the newest buffered sample [s] (None when empty)."""
        return self._times[-1] if self._times else None

    def _first_index(self) -> int:
        """Absolute index of the oldest buffered sample."""
        return self._total - len(self._times)

    def _speed(self) -> float:
        """Least-squares joint speed over the last ``speed_window_s`` at the newest sample [rad/s]."""
        t_now = self._times[-1]
        k = len(self._times) - 1
        while k > 0 and t_now - self._times[k - 1] <= self.params.speed_window_s + 1e-9:
            k -= 1
        n = len(self._times) - k
        if n < 3 or t_now - self._times[k] < 0.9 * self.params.speed_window_s:
            return 0.0  # the window is not covered yet (stream start): a slope over 2 noisy samples is noise
        times = np.fromiter((self._times[i] for i in range(k, len(self._times))), dtype=float, count=n)  # (N,)
        q = np.array([self._positions[i] for i in range(k, len(self._positions))])  # (N, n_joints)
        dt = times - times.mean()
        denom = float(dt @ dt)
        if denom <= 0.0:
            return 0.0
        slopes = dt @ (q - q.mean(axis=0)) / denom  # (n_joints,) [rad/s]
        return float(np.max(np.abs(slopes)))

    def add_base_pose(self, t_s: float, pose: np.ndarray) -> None:
        """Store the base placement ``[x, y, z, qx, qy, qz, qw]`` stamped ``t_s`` [s] (any order w.r.t. joints)."""
        pose = np.asarray(pose, dtype=float).reshape(7)
        if self._base_times and t_s < self._base_times[-1]:  # the base stream restarted: older poses are stale
            self._base_times.clear()
            self._base_poses.clear()
        if np.all(np.isfinite(pose)) and np.isfinite(t_s):
            self._base_times.append(float(t_s))
            self._base_poses.append(pose.copy())

    def add(self, t_s: float, positions: np.ndarray) -> AddResult:
        """Append one joint sample (stamp [s], joint positions (n,) in ``joint_names`` order)."""
        out = AddResult()
        positions = np.asarray(positions, dtype=float).reshape(-1)
        if positions.size != len(self.joint_names):
            out.rejected = f"{positions.size} positions, expected {len(self.joint_names)}"
            return out
        if not np.all(np.isfinite(positions)) or not np.isfinite(t_s):
            out.rejected = "non-finite stamp or position"
            return out
        if self._times and t_s <= self._times[-1]:
            out.rejected = f"stamp {t_s:.6f} s is not after the previous one ({self._times[-1]:.6f} s)"
            return out
        if len(self._times) == self._times.maxlen:
            out.dropped = 1
            self.dropped_samples += 1
            if self._motion_start is not None and self._motion_start <= self._first_index():
                self._truncated = True
        self._times.append(float(t_s))
        self._positions.append(positions.copy())
        self._total += 1
        self.speed = self._speed()
        threshold = self.params.speed_threshold
        if self._motion_start is None:
            if self.speed > threshold:
                out.started = True
                self._start_motion(t_s)
            return out
        if self.speed > threshold:
            self._below_since = None
        elif self._below_since is None:
            self._below_since = t_s
        elif t_s - self._below_since >= self.params.settle_time_s:
            self._finish(out, "settled")
        return out

    def _start_motion(self, t_s: float) -> None:
        reach = self.params.speed_window_s + self.params.pre_roll_s
        start = self._total - 1
        first = max(self._first_index(), self._segment_floor)
        while start - 1 >= first and t_s - self._times[start - 1 - self._first_index()] <= reach + 1e-9:
            start -= 1
        self._motion_start = start
        self._trigger_s = t_s
        self._below_since = None
        self._truncated = False

    def _finish(self, out: AddResult, reason: str) -> None:
        if self._motion_start is None:
            return
        start = max(self._motion_start, self._first_index())
        n = self._total - start
        settled_from = self._below_since if reason == "settled" else None
        self._motion_start = None
        self._below_since = None
        self._segment_floor = self._total
        if n < self.params.min_motion_samples:
            out.discarded = n
            return
        segment = Segment(self._slice(start - self._first_index()), self._trigger_s, reason,
                          self._truncated, settled_from)
        self.last_segment = segment
        out.segment = segment

    def _slice(self, begin: int) -> JointTrajectory:
        """Buffered samples from buffer position ``begin`` on, as a trajectory."""
        times = np.fromiter((self._times[k] for k in range(begin, len(self._times))), dtype=float)
        positions = np.array([self._positions[k] for k in range(begin, len(self._positions))])
        return JointTrajectory(times, list(self.joint_names), positions, self._matching_base_poses(times),
                               self.source)

    def _matching_base_poses(self, times: np.ndarray) -> np.ndarray | None:
        """Base poses (T, 7) stamped like ``times`` (nearest within the tolerance), or None if one is missing."""
        if not self._base_times:
            return None
        base_times = np.fromiter(self._base_times, dtype=float, count=len(self._base_times))
        order = np.argsort(base_times, kind="stable")
        base_times = base_times[order]
        right = np.clip(np.searchsorted(base_times, times), 1, base_times.size - 1) if base_times.size > 1 else \
            np.zeros(times.size, dtype=int)
        left = np.maximum(right - 1, 0)
        nearest = np.where(np.abs(base_times[left] - times) <= np.abs(base_times[right] - times), left, right)
        matched = np.abs(base_times[nearest] - times) <= BASE_MATCH_TOLERANCE_S
        if not np.all(matched):
            return None
        poses = np.array(self._base_poses)[order]  # (B, 7)
        return poses[nearest]

    def attach_base_poses(self, segment: Segment) -> bool:
        """Give ``segment`` its base poses if the base buffer now covers it; whether it has them."""
        if segment.trajectory.base_poses is None:
            poses = self._matching_base_poses(segment.trajectory.times_s)
            if poses is not None:
                segment.trajectory.base_poses = poses
        return segment.trajectory.base_poses is not None

    @property
    def has_base_poses(self) -> bool:
        """Whether base poses are buffered (the source publishes them)."""
        return bool(self._base_times)

    def close(self) -> AddResult:
        """End the current motion now (the stream stopped); its segment is returned as by :meth:`add`."""
        out = AddResult()
        if self._motion_start is not None:
            self._finish(out, "stream_stopped")
        return out

    def snapshot(self) -> Segment | None:
        """The whole buffer as a segment (``end_reason='buffer'``), or None if it holds under 3 samples."""
        if len(self._times) < 3:
            return None
        truncated = self.dropped_samples > 0
        return Segment(self._slice(0), self._trigger_s if self.in_motion else float(self._times[0]), "buffer", truncated)

    def reset(self) -> None:
        """Forget every buffered joint sample and the current motion (e.g. the stream restarted).

        Base poses are kept: they are matched by stamp, and their buffer restarts by itself when their stamps
        go back (the poses of the new run may already have arrived)."""
        self._times.clear()
        self._positions.clear()
        self._motion_start = None
        self._below_since = None
        self._segment_floor = self._total
        self.speed = 0.0
