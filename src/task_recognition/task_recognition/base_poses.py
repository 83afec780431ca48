"""Base placements matched to joint samples by stamp, never borrowed from another stamp.

A still-moving base read at another stamp's pose would be read as motion (a "settled" exponential tail still
moves, below the speed threshold), so a joint sample gets the base pose of its own stamp (within
``BASE_MATCH_TOLERANCE_S``) or none. :class:`BasePoseBuffer` serves the motion segmenter (a whole segment
gets its poses, or none); :class:`StampPairs` pairs a stream of joint samples one by one (a node that needs
one configuration per sample, e.g. the simulated mocap).
"""

from __future__ import annotations

from collections import deque
from typing import Sequence

import numpy as np

from .stream_events import NS

BASE_MATCH_TOLERANCE_S = 5e-4  # a base pose belongs to a joint sample if their stamps differ by at most this [s]


class BasePoseBuffer:
    """A bounded buffer of stamped base placements ``[x, y, z, qx, qy, qz, qw]``, in arrival order."""

    def __init__(self, capacity: int) -> None:
        self._times: deque[float] = deque(maxlen=capacity)
        self._poses: deque[np.ndarray] = deque(maxlen=capacity)

    def __bool__(self) -> bool:
        return bool(self._times)

    @property
    def newest_s(self) -> float | None:
        """Stamp of the newest buffered pose [s] (None when there is none)."""
        return self._times[-1] if self._times else None

    def add(self, t_s: float, pose: np.ndarray) -> None:
        """Store a pose stamped ``t_s`` [s]; a stamp older than the newest restarts the buffer (the base stream
        restarted: older poses are stale); non-finite poses are ignored."""
        pose = np.asarray(pose, dtype=float).reshape(7)
        if self._times and t_s < self._times[-1]:
            self._times.clear()
            self._poses.clear()
        if np.all(np.isfinite(pose)) and np.isfinite(t_s):
            self._times.append(float(t_s))
            self._poses.append(pose.copy())

    def matching(self, times: np.ndarray) -> np.ndarray | None:
        """Base poses (T, 7) stamped like ``times`` (nearest within the tolerance), or None if one is missing."""
        if not self._times:
            return None
        base_times = np.fromiter(self._times, dtype=float, count=len(self._times))
        order = np.argsort(base_times, kind="stable")
        base_times = base_times[order]
        right = np.clip(np.searchsorted(base_times, times), 1, base_times.size - 1) if base_times.size > 1 else \
            np.zeros(times.size, dtype=int)
        left = np.maximum(right - 1, 0)
        nearest = np.where(np.abs(base_times[left] - times) <= np.abs(base_times[right] - times), left, right)
        matched = np.abs(base_times[nearest] - times) <= BASE_MATCH_TOLERANCE_S
        if not np.all(matched):
            return None
        poses = np.array(self._poses)[order]  # (B, 7)
        return poses[nearest]


class StampPairs:
    """Pairs each joint sample with the base pose of the same stamp (within ``tolerance_s``), in stamp order.

    For a node that needs one configuration per joint sample (e.g. a simulated mocap following a robot): a
    joint sample waits for its base pose (the base stream may lag), up to ``wait_s`` of arrival time or until a
    newer base pose shows that its own is missing; it then comes out without one (None). Never another
    stamp's pose: a still-moving base would be read as motion.
    """

    def __init__(self, tolerance_s: float = 5e-4, wait_s: float = 0.2, capacity: int = 1000) -> None:
        self.tolerance_ns = int(tolerance_s * NS)
        self.wait_s = wait_s
        self._joints: deque[tuple[int, object, float]] = deque(maxlen=capacity)  # (stamp, item, arrival)
        self._bases: deque[tuple[int, np.ndarray]] = deque(maxlen=capacity)
        self.unmatched = 0  # joint samples that came out without a base pose

    def joint(self, stamp_ns: int, item: object, now_s: float) -> list[tuple[object, np.ndarray | None]]:
        self._joints.append((int(stamp_ns), item, now_s))
        return self.poll(now_s)

    def base(self, stamp_ns: int, pose: Sequence[float], now_s: float) -> list[tuple[object, np.ndarray | None]]:
        self._bases.append((int(stamp_ns), np.asarray(pose, dtype=float).reshape(7)))
        return self.poll(now_s)

    def poll(self, now_s: float) -> list[tuple[object, np.ndarray | None]]:
        """The joint samples that are ready, with their base pose or None."""
        out: list[tuple[object, np.ndarray | None]] = []
        while self._joints:
            stamp, item, arrival = self._joints[0]
            pose = self._pose(stamp)
            newer = bool(self._bases) and self._bases[-1][0] > stamp + self.tolerance_ns
            if pose is None and not newer and now_s - arrival < self.wait_s:
                break
            self._joints.popleft()
            self.unmatched += pose is None
            out.append((item, pose))
        return out

    def _pose(self, stamp_ns: int) -> np.ndarray | None:
        for base_stamp, pose in reversed(self._bases):
            if abs(base_stamp - stamp_ns) <= self.tolerance_ns:
                return pose
            if base_stamp < stamp_ns - self.tolerance_ns:
                return None
        return None
