"""What the motion segmenter (:mod:`~task_recognition.segmentation`) is configured with and hands out: its
thresholds, the segments it cuts and the results of adding samples."""

from __future__ import annotations

from dataclasses import dataclass, field

from .config import check_fields
from .trajectory import JointTrajectory


@dataclass(frozen=True)
class SegmentationParams:
    """Thresholds of the segmentation (validated by :meth:`validate`).

    Attributes:
        speed_threshold: joint speed above which the robot is moving [rad/s].
        settle_time_s: how long the speed must stay below the threshold for a motion to end [s].
        speed_window_s: window of the least-squares speed estimate [s].
        pre_roll_s: extra samples looked at before the trigger (beyond the speed window) for the onset [s].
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
        check_fields(self, checks, where)


@dataclass
class Segment:
    """One segmented motion.

    Attributes:
        trajectory: the samples of the motion, from its onset (last rest sample) to the settle margin.
        trigger_s: stamp at which the speed crossed the threshold [s].
        end_reason: ``settled`` (speed below threshold for the settle time), ``stream_stopped``
            (:meth:`MotionSegmenter.close`, or the caller's own reason passed to it) or ``buffer``
            (snapshot of the buffer, no motion detected).
        truncated: the buffer overflowed during the motion: its beginning was dropped.
        settled_from_s: stamp from which the speed stayed below the threshold (``settled`` only) [s].
        rest_before: rest was seen before the trigger (False: the start of the motion was missed).
    """

    trajectory: JointTrajectory
    trigger_s: float
    end_reason: str
    truncated: bool = False
    settled_from_s: float | None = None
    rest_before: bool = True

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
            "rest_before": self.rest_before,
        }


@dataclass
class AddResult:
    """What one :meth:`MotionSegmenter.add` call changed."""

    started: bool = False  # a motion started at this sample
    segment: Segment | None = None  # a motion ended at this sample
    discarded: int = 0  # a motion ended but had fewer than min_motion_samples samples
    dropped: int = 0  # samples dropped from the buffer by this call (buffer full)
    rejected: str = ""  # why the sample was not used (non-increasing stamp, wrong size)


@dataclass
class BatchResult:
    """What one :meth:`MotionSegmenter.add_many` call changed (events in stamp order)."""

    started_s: list[float] = field(default_factory=list)  # trigger stamps of the motions that started
    segments: list[Segment] = field(default_factory=list)  # motions that ended
    discarded: list[int] = field(default_factory=list)  # sample counts of motions too short to keep
    dropped: int = 0  # samples dropped from the buffer (buffer full)
    rejected: int = 0  # samples not used
    rejected_reason: str = ""  # why the first of them was not used
