"""What a :class:`~task_recognition.stream.StreamSession` is configured with and hands out: its parameters,
its counters, the warnings of a motion, and its events (a motion to analyse, a refused motion, a notice to log, a
motion foreseen)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Iterable, Sequence

from .config import check_fields
from .errors import ConfigError
from .segments import Segment
from .trajectory import JointTrajectory

NS = 1_000_000_000


@dataclass(frozen=True)
class StreamParams:
    """How the stream is read (validated by :meth:`validate`).

    Attributes:
        stream_timeout_s: a motion in progress ends after this long without samples: a gap in the stamps, or
            idle time without messages [s].
        reorder_window_s: samples are held this long (stamps) to put late ones back in order [s].
        merge_tolerance_s: messages whose stamps differ by at most this are parts of one sample [s].
        merge_wait_s: a sample lacking a part is held up to this long (stamps) for it, holding the later ones
            back (a publisher that lags the others) [s].
        max_pending: at most this many samples are held at once (the oldest is handed on beyond it).
    """

    stream_timeout_s: float = 0.5
    reorder_window_s: float = 0.01
    merge_tolerance_s: float = 0.0005
    merge_wait_s: float = 0.3
    max_pending: int = 10_000

    def validate(self, where: str = "stream") -> None:
        checks = [
            ("stream_timeout_s", self.stream_timeout_s > 0.0, "must be > 0 [s]"),
            ("reorder_window_s", self.reorder_window_s >= 0.0, "must be >= 0 [s]"),
            ("merge_tolerance_s", self.merge_tolerance_s >= 0.0, "must be >= 0 [s]"),
            ("merge_wait_s", self.merge_wait_s >= self.reorder_window_s, "must be >= reorder_window_s [s]"),
            ("max_pending", self.max_pending >= 1, "must be >= 1"),
        ]
        check_fields(self, checks, where)
        if self.merge_tolerance_s > self.reorder_window_s > 0.0:
            msg = f"{where}: merge_tolerance_s={self.merge_tolerance_s!r} must be <= reorder_window_s"
            raise ConfigError(msg)


@dataclass
class StreamStats:
    """Counters since the session started (all in samples, except ``messages`` and ``restarts``)."""

    messages: int = 0  # joint messages received
    samples: int = 0  # complete samples handed to the segmenter
    lost: int = 0  # samples missing from the stamps (gaps)
    late: int = 0  # samples that came after newer ones beyond the reorder window: dropped
    incomplete: int = 0  # samples lacking joints of the set: dropped
    rejected: int = 0  # malformed messages (sizes, duplicated names, non-finite values): dropped
    duplicates: int = 0  # messages repeating joints of a stamp already held (the first values are kept)
    restarts: int = 0  # the stream's stamps went back and it went on from there
    gaps: int = 0  # gaps in the stamps
    motions: int = 0  # motions handed out for analysis
    refused: int = 0  # motions refused (too short, start missed, joints missing)

    def as_dict(self) -> dict[str, int]:
        return {f.name: int(getattr(self, f.name)) for f in fields(self)}

    @property
    def missing(self) -> int:
        """Samples the recognizer did not get: lost in gaps or dropped (late, incomplete, rejected)."""
        return self.lost + self.late + self.incomplete + self.rejected

    def repair_warnings(self) -> list[str]:
        """One line per kind of sample the stream lost or had repaired so far (empty if none)."""
        lines = [f"{self.lost} sample(s) missing from the stamps ({self.gaps} gap(s))" if self.lost else "",
                 f"{self.late} sample(s) arrived after the reorder window: dropped" if self.late else "",
                 f"{self.incomplete} sample(s) lacked joints: dropped" if self.incomplete else "",
                 f"{self.rejected} message(s) malformed (sizes, duplicated names, non-finite): dropped"
                 if self.rejected else "",
                 f"{self.duplicates} message(s) repeated joints of a stamp: first values kept"
                 if self.duplicates else "",
                 f"the stream restarted {self.restarts} time(s) (stamps went back)" if self.restarts else ""]
        return [line for line in lines if line]


def motion_warnings(segment: Segment, losses: Iterable[tuple[float, str, int]], max_buffer_samples: int) -> list[str]:
    """What was lost or repaired during ``segment``, one line each: the stream's ``losses`` ((stamp [s], kind,
    samples), kind lost / late / incomplete) within it, a beginning dropped from the buffer (of
    ``max_buffer_samples``), an end that was not a settled rest, a start not seen."""
    warnings = []
    start, end = segment.start_s, segment.end_s
    totals: dict[str, int] = {}
    for stamp_s, kind, count in losses:
        if start <= stamp_s <= end:
            totals[kind] = totals.get(kind, 0) + count
    what = {"lost": "missing from the stamps (gaps)", "late": "arrived too late and were dropped",
            "incomplete": "lacked joints and were dropped"}
    for kind, count in totals.items():
        warnings.append(f"{count} sample(s) {what[kind]} during the motion "
                        f"({count / max(segment.n_samples + count, 1):.1%} of it)")
    if segment.truncated:
        warnings.append(f"the motion outlived the buffer (max_buffer_samples={max_buffer_samples}): its beginning "
                        "was dropped")
    if segment.end_reason not in ("settled", "buffer"):
        warnings.append(f"the motion ended by {segment.end_reason.replace('_', ' ')}, before it settled")
    if not segment.rest_before:
        warnings.append("no rest seen before the motion: analysed from the first sample received "
                        "(its start may have been missed)")
    return warnings


@dataclass
class Notice:
    """Something to log (``level`` ``info`` or ``warn``); ``key`` groups repeated notices for throttling."""

    level: str
    text: str
    key: str = ""


@dataclass
class MotionReady:
    """A motion to analyse, with what was lost or repaired during it (one line each)."""

    segment: Segment
    warnings: list[str] = field(default_factory=list)
    end_ns: int | None = None  # exact stamp of the motion's last sample [ns]

    def describe(self) -> str:
        """One line: duration, start, samples, how it ended, its warnings."""
        segment = self.segment
        flags = ", truncated" if segment.truncated else ""
        warnings = f"; {len(self.warnings)} warning(s): " + "; ".join(self.warnings) if self.warnings else ""
        return (f"{segment.end_s - segment.start_s:.3f} s from t={segment.start_s:.3f} s, {segment.n_samples} samples "
                f"({segment.end_reason}{flags}){warnings}")


@dataclass
class MotionForeseen:
    """The motion that ends among the samples still held (:mod:`~task_recognition.stream_foresight`), if none of
    them comes late: its :class:`MotionReady` follows, with an equal trajectory unless one did."""

    trajectory: JointTrajectory


@dataclass
class MotionRefused:
    """A motion that must not be analysed, and why (one line)."""

    reason: str
    start_s: float
    end_s: float
    samples: int


Event = Notice | MotionReady | MotionRefused | MotionForeseen


def joint_list(names: Sequence[str], shown: int = 3) -> str:
    """``a, b, c (+2 more)``."""
    head = ", ".join(names[:shown])
    return head + (f" (+{len(names) - shown} more)" if len(names) > shown else "")
