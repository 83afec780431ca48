"""Live joint stream → complete, ordered samples → motions: what a recognizer node does between messages and
``recognize()``, without ROS (so that it is tested under plain pytest).

A :class:`StreamSession` takes ``JointState``-like messages (stamp [ns], joint names, positions) and base
poses as they arrive and hands out events (:class:`MotionReady`, :class:`MotionRefused`, :class:`Notice`).
What it does with the stream, in order:

1. **Names.** Columns are matched by name, in whatever order each message has them (the order may change
   per message). The joint set is the union of the names seen; a message with a duplicated or unknown-size
   name list is rejected and counted.
2. **Merging.** Messages with the same stamp (within ``merge_tolerance_s``) that carry different joints are
   one sample (as ``joint_state_publisher`` merges sources: legs+torso and arms+head from two publishers). A
   sample is complete once it holds every joint of the set; an incomplete one is dropped and counted.
3. **Order.** Samples are held for ``reorder_window_s`` of stamps (one still lacking a part, and the stream's
   first ones while the joint set is being learnt, up to ``merge_wait_s``), so a sample that arrives late by less than
   that is put back in its place. One older than what was already handed on is dropped and counted as late,
   unless the stream goes on from it: then the stream *restarted* (a bag played again, a new run, stamps
   back to 0) and the motion in progress is closed before the new run starts in an empty buffer. A single
   swapped pair of stamps is therefore never a restart.
4. **Stamps.** Stamp 0 means "unstamped" only when the stream's first message has it; the arrival time
   then stamps every sample. In a stamped stream 0 is a stamp like any other (a restart at 0).
5. **Gaps** are counted from the stamps against the stream's own period (median of recent steps): each
   missing period is a lost sample. A gap longer than ``stream_timeout_s`` ends the motion in progress and
   starts a new buffer (timeouts are judged on stamps).
6. **Stops.** When no message comes, :meth:`StreamSession.poll` ends the motion in progress after
   ``stream_timeout_s`` of *idle* time. Idle time only grows by at most ``MAX_IDLE_STEP_S`` per poll, and held
   samples are only flushed by a second poll without messages: a stall of the process itself (its timer fires
   once, late, before the messages that waited in the middleware, stamps continuous) never splits a motion.
7. **Motions** come from :class:`~task_recognition.segmentation.MotionSegmenter`. A motion is refused — an
   event that says why, never something to analyse — if it is shorter than ``min_motion_samples``, if its
   start was missed (no rest before it: the first samples were already moving), or if the stream lacks
   joints that the pool needs (``required_joints``). A motion that is analysed carries warnings for every
   sample lost, dropped or repaired during it, and for an end that was not a settled rest.
8. **Base poses** are matched by stamp (see the segmenter); a motion waits up to ``stream_timeout_s`` of idle
   time for the base poses of its last samples.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, fields
from typing import Callable, Sequence

import numpy as np

from .errors import ConfigError
from .segmentation import MotionSegmenter, Segment, SegmentationParams
from .stamp_merge import PartialSamples
from .trajectory import JointTrajectory

NS = 1_000_000_000
MAX_IDLE_STEP_S = 0.1  # idle time grows by at most this per poll (a stalled process polls late, not idle)
PERIOD_HISTORY = 64  # stamp steps kept to estimate the stream's period
GAP_FACTOR = 1.5  # a step longer than this many periods is a gap
MIN_STEPS_FOR_GAPS = 8  # gaps are counted once the period is known from this many steps
SHRINK_AFTER = 50  # this many consecutive samples lacking the same joints: the joint set shrinks to what is left
FEED_SPAN_S = 0.01  # samples go to the segmenter in batches spanning about this long (stamps)
RECENT_STAMPS = 4096  # exact stamps kept to stamp results with their motion's last sample
LOSS_HISTORY = 10_000  # loss events remembered to attribute them to motions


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
        for name, ok, rule in checks:
            value = getattr(self, name)
            if not ok or not np.isfinite(value):
                msg = f"{where}: {name}={value!r} {rule}"
                raise ConfigError(msg)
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


@dataclass
class MotionRefused:
    """A motion that must not be analysed, and why (one line)."""

    reason: str
    start_s: float
    end_s: float
    samples: int


Event = Notice | MotionReady | MotionRefused


@dataclass
class _Awaiting:
    segment: Segment
    warnings: list[str]
    deadline: float  # session idle clock [s]


class StreamSession:
    """Reads one joint stream (see the module docstring); events come out of :meth:`take_events`.

    Args:
        params: how the stream is read.
        segmentation: how motions are cut (:class:`SegmentationParams`).
        source: name of the stream in messages (e.g. the topic).
        required_joints: joints the pool needs; a motion of a stream lacking one is refused.
        use_base_pose: motions wait for base poses of their stamps (when the source publishes any).
        recording_start: the stream is a recording that may begin with its motion (a bag cut at the motion's
            first sample): the first motion is analysed with a warning instead of refused when no rest was seen
            before it. Live streams leave it False.
        on_sample: called with (stamp [ns], positions (n,) in :attr:`joint_names` order) for every complete sample,
            in stamp order (offline readers that analyse a recording whole).
    """

    def __init__(self, params: StreamParams, segmentation: SegmentationParams, source: str = "joint stream",
                 required_joints: Sequence[str] = (), use_base_pose: bool = False, recording_start: bool = False,
                 on_sample: Callable[[int, np.ndarray], None] | None = None) -> None:
        params.validate()
        segmentation.validate()
        self.params = params
        self.segmentation = segmentation
        self.source = source
        self.required_joints = list(required_joints)
        self.use_base_pose = use_base_pose
        self.recording_start = recording_start
        self.on_sample = on_sample
        self._motions_seen = 0  # motions that ended, refused or not (recording_start applies to the first)
        self.stats = StreamStats()
        self.segmenter: MotionSegmenter | None = None
        self.last_motion: MotionReady | None = None  # last motion handed out, for on-demand analysis
        self._events: list[Event] = []
        self._names: list[str] = []  # the joint set, in first-seen order
        self._column: dict[str, int] = {}
        self._layouts: dict[tuple[str, ...], tuple[np.ndarray, bool] | None] = {}
        self._stamped: bool | None = None  # decided by the first message
        self._held = PartialSamples(0)  # samples being assembled from their parts (tolerance: _set_stamped)
        self._newest_ns: int | None = None  # newest stamp of the current run
        self._released_ns: int | None = None  # last stamp handed on
        self._restart_candidate: tuple[int, tuple[str, ...], np.ndarray] | None = None
        self._feed_t: list[float] = []
        self._recent_ns: deque[int] = deque(maxlen=RECENT_STAMPS)  # exact stamps of the last samples
        self._feed_q: list[np.ndarray] = []
        self._steps: deque[int] = deque(maxlen=PERIOD_HISTORY)
        self._period_ns: int | None = None
        self._steps_since_estimate = 0
        self._losses: deque[tuple[float, str, int]] = deque(maxlen=LOSS_HISTORY)  # (stamp s, kind, samples)
        self._missing_streak = 0
        self._missing_names: frozenset[str] = frozenset()
        self._early_base: deque[tuple[float, np.ndarray]] = deque(maxlen=segmentation.max_buffer_samples)
        self._awaiting: list[_Awaiting] = []
        self._clock = 0.0  # idle clock [s]: wall time, each step capped at MAX_IDLE_STEP_S
        self._wall: float | None = None
        self._last_sample_clock = 0.0
        self._quiet_polls = 0  # polls since the last joint message

    # ------------------------------------------------------------------------------------------ input
    def joint_state(self, stamp_ns: int, names: Sequence[str], positions: Sequence[float], now_s: float) -> None:
        """One ``JointState`` message: stamp [ns] (0: maybe unstamped), names, positions [rad]; arrival [s]."""
        self._tick(now_s)
        self.stats.messages += 1
        self._last_sample_clock = self._clock
        self._quiet_polls = 0
        key = tuple(names)
        positions = np.asarray(positions, dtype=float)
        if not key:
            self._reject("no joint names")
            return
        if positions.shape != (len(key),):
            self._reject(f"{len(key)} names but {positions.size} positions")
            return
        if not np.all(np.isfinite(positions)):
            self._reject("non-finite position")
            return
        if self._stamped is None:
            self._set_stamped(stamp_ns != 0)
            if not self._stamped:
                self._notice("info", f"{self.source}: header stamps are 0: the stream is unstamped, samples are "
                                     "stamped on arrival", "unstamped")
        if not self._stamped:
            if stamp_ns != 0:
                self._notice("warn", f"{self.source}: a stamped message in an unstamped stream: stamps used from "
                                     "now on, buffer restarted", "stamped")
                self._set_stamped(True)
                self._restart("the stream became stamped")
            else:
                stamp_ns = int(round(now_s * NS))
        self._on_message(int(stamp_ns), key, positions)
        self._feed_if_due()

    def _set_stamped(self, stamped: bool) -> None:
        """Stamped parts merge within ``merge_tolerance_s``; arrival-stamped ones within the reorder window."""
        self._stamped = stamped
        self._held.tolerance_ns = int((self.params.merge_tolerance_s if stamped else self.params.reorder_window_s) * NS)

    def base_pose(self, stamp_ns: int, pose: Sequence[float], now_s: float) -> None:
        """One base placement ``[x, y, z, qx, qy, qz, qw]`` stamped ``stamp_ns`` [ns]; arrival [s]."""
        self._tick(now_s)
        entry = (stamp_ns * 1e-9, np.asarray(pose, dtype=float).reshape(7))
        if self.segmenter is None:
            self._early_base.append(entry)
        else:
            self.segmenter.add_base_pose(*entry)
        self._check_awaiting()

    def poll(self, now_s: float) -> None:
        """Time passes without messages: hand on held samples, end a stopped stream's motion."""
        self._tick(now_s)
        self._quiet_polls += 1
        idle = self._clock - self._last_sample_clock
        # the first poll after a stall comes before the messages that waited: only a second one without any
        # message between them means the stream is quiet
        if self._quiet_polls >= 2 and idle >= self.params.reorder_window_s:
            self._drop_restart_candidate()
            self._release(None)
            self._feed()
        if idle >= self.params.stream_timeout_s and self.segmenter is not None and self.segmenter.in_motion:
            self._notice("info", f"{self.source} stopped during a motion: motion ended", "stopped")
            self._close("stream_stopped")
        self._check_awaiting()

    @property
    def joint_names(self) -> list[str]:
        """The joint set the stream settled on (columns of the samples), in first-seen order."""
        return list(self._names)

    def repair_warnings(self) -> list[str]:
        """One line per kind of sample the stream lost or had repaired so far (empty if none)."""
        stats = self.stats
        lines = [f"{stats.lost} sample(s) missing from the stamps ({stats.gaps} gap(s))" if stats.lost else "",
                 f"{stats.late} sample(s) arrived after the reorder window: dropped" if stats.late else "",
                 f"{stats.incomplete} sample(s) lacked joints: dropped" if stats.incomplete else "",
                 f"{stats.rejected} message(s) malformed (sizes, duplicated names, non-finite): dropped"
                 if stats.rejected else "",
                 f"{stats.duplicates} message(s) repeated joints of a stamp: first values kept"
                 if stats.duplicates else "",
                 f"the stream restarted {stats.restarts} time(s) (stamps went back)" if stats.restarts else ""]
        return [line for line in lines if line]

    def take_events(self) -> list[Event]:
        """Events since the last call, in order."""
        events, self._events = self._events, []
        return events

    def analysis_target(self) -> MotionReady | MotionRefused | None:
        """What an on-demand analysis should analyse: the last motion of the current joint set, else the whole
        buffer (refused if it cannot be analysed), else None (no samples yet)."""
        self._feed()
        if self.last_motion is not None:
            return self.last_motion
        if self.segmenter is None:
            return None
        snapshot = self.segmenter.snapshot()
        if snapshot is None:
            return None
        return self._vet(snapshot, ignore_start=True)

    # --------------------------------------------------------------------------------- names and parts
    def _layout(self, key: tuple[str, ...]) -> tuple[np.ndarray, bool] | None:
        """(columns of the message's joints in the joint set, whether it covers the whole set); None if bad."""
        cached = self._layouts.get(key, False)
        if cached is not False:
            return cached  # type: ignore[return-value]
        layout: tuple[np.ndarray, bool] | None
        if len(set(key)) != len(key):
            layout = None
        else:
            new = [name for name in key if name not in self._column]
            if new:
                self._grow_joint_set(new)
            columns = np.fromiter((self._column[name] for name in key), dtype=np.intp, count=len(key))
            layout = (columns, len(key) == len(self._names))
        self._layouts[key] = layout
        return layout

    def _grow_joint_set(self, new: list[str]) -> None:
        if self.segmenter is not None and self._released_ns is not None:
            before = len(self._names)
            self._release(None)
            self._feed()
            self._close("joint_set_changed")
            self._notice("info", f"{self.source}: joint set changed ({before} → {before + len(new)} joints, new: "
                                 f"{_names(new)}): buffer restarted", "joints")
            self._new_joint_set(self._names + new)
            return
        for name in new:  # still assembling the first samples: widen what is held
            self._column[name] = len(self._names)
            self._names.append(name)
        self._held.widen(len(new))
        self._layouts.clear()

    def _new_joint_set(self, names: list[str]) -> None:
        self._names = list(names)
        self._column = {name: k for k, name in enumerate(self._names)}
        self._layouts.clear()
        self._held.reset(len(self._names))
        self._feed_t.clear()
        self._feed_q.clear()
        self.segmenter = None
        self.last_motion = None  # it was another robot's (or another joint set's) motion
        self._released_ns = None
        self._missing_streak = 0

    def _on_message(self, stamp_ns: int, key: tuple[str, ...], positions: np.ndarray) -> None:
        if self._is_old(stamp_ns):
            self._restart_check(stamp_ns, key, positions)
            return
        if self._restart_candidate is not None:
            self._drop_restart_candidate()  # the stream went on in its old run: the candidate was just late
        layout = self._layout(key)
        if layout is None:
            self._reject("duplicated joint names")
            return
        columns, complete = layout
        self._place(stamp_ns, columns, positions, complete)
        if self._newest_ns is None or stamp_ns > self._newest_ns:
            self._newest_ns = stamp_ns
        self._release(self._newest_ns - int(self.params.reorder_window_s * NS))

    def _is_old(self, stamp_ns: int) -> bool:
        return self._released_ns is not None and stamp_ns <= self._released_ns and \
            not (len(self._held) and self._held.match(stamp_ns) is not None)

    def _place(self, stamp_ns: int, columns: np.ndarray, positions: np.ndarray, complete: bool) -> None:
        """Hold the message as a new sample, or as the missing part of the held sample of its stamp."""
        if stamp_ns in self._held and (complete or self._held.overlaps(stamp_ns, columns)):
            self.stats.duplicates += 1
            self._notice("warn", f"{self.source}: joints received twice for stamp {stamp_ns / NS:.6f} s: first "
                                 "values kept", "duplicate")
            return
        match = None if complete else self._held.match(stamp_ns, columns)
        if match is None:
            self._held.open(stamp_ns, columns, positions)
            if len(self._held) > self.params.max_pending:
                self._release(self._held.oldest)
            return
        self._held.fill(match, columns, positions)

    # ------------------------------------------------------------------------------------ order and time
    def _release(self, upto_ns: int | None) -> None:
        """Hand on the held samples stamped at or before ``upto_ns`` (all if None), in stamp order. A sample still
        waiting for a part blocks the ones after it until ``merge_wait_s`` of newer stamps have come."""
        give_up = None if upto_ns is None or self._newest_ns is None else \
            self._newest_ns - int(self.params.merge_wait_s * NS)
        if self._released_ns is None and give_up is not None and len(self._held) and self._held.oldest > give_up:
            return  # the stream's first samples: every publisher gets merge_wait_s to show its joints
        # an incomplete sample's other part may still come (a publisher that lags)
        waits = None if give_up is None else (lambda stamp_ns: stamp_ns > give_up)
        for stamp_ns, values, complete in self._held.release(upto_ns, waits):
            if not complete:
                self._incomplete(stamp_ns, values)
                continue
            self._missing_streak = 0
            self._accept(stamp_ns, values)

    def _incomplete(self, stamp_ns: int, values: np.ndarray) -> None:
        missing = frozenset(self._names[k] for k in np.flatnonzero(np.isnan(values)))
        self.stats.incomplete += 1
        self._loss(stamp_ns, "incomplete", 1)
        self._missing_streak = self._missing_streak + 1 if missing == self._missing_names else 1
        self._missing_names = missing
        if self._missing_streak == 1:
            self._notice("warn", f"{self.source}: sample at {stamp_ns / NS:.6f} s lacks {len(missing)} joint(s) "
                                 f"({_names(sorted(missing))}): dropped", "incomplete")
        if self._missing_streak >= SHRINK_AFTER:
            kept = [name for name in self._names if name not in missing]
            self._feed()
            self._close("joint_set_changed")
            self._notice("warn", f"{self.source}: {SHRINK_AFTER} samples in a row without {_names(sorted(missing))}: "
                                 f"joint set reduced to {len(kept)} joints, buffer restarted", "joints")
            self._new_joint_set(kept)

    def _accept(self, stamp_ns: int, values: np.ndarray) -> None:
        previous = self._released_ns
        self._released_ns = stamp_ns
        if previous is not None:
            step = stamp_ns - previous
            if step > self.params.stream_timeout_s * NS:
                self._feed()
                self.stats.gaps += 1
                if self.segmenter is not None and self.segmenter.in_motion:
                    self._notice("warn", f"{self.source}: no sample for {step / NS:.3f} s (stamps) during a motion: "
                                         "motion ended, buffer restarted", "gap")
                self._close("stream_gap")
                if self.segmenter is not None:
                    self.segmenter.reset()
                self._steps.clear()
                self._period_ns = None
            else:
                self._count_gap(previous, step)
        self._recent_ns.append(stamp_ns)
        self._feed_t.append(stamp_ns * 1e-9)
        self._feed_q.append(values)
        self.stats.samples += 1
        if self.on_sample is not None:
            self.on_sample(stamp_ns, values)

    def _count_gap(self, previous_ns: int, step_ns: int) -> None:
        period = self._period_ns
        if period is not None and step_ns > GAP_FACTOR * period:
            lost = int(round(step_ns / period)) - 1
            if lost > 0:
                self.stats.lost += lost
                self.stats.gaps += 1
                self._loss(previous_ns + step_ns // 2, "lost", lost)
                return  # a gap does not enter the period estimate
        self._steps.append(step_ns)
        self._steps_since_estimate += 1
        if len(self._steps) >= MIN_STEPS_FOR_GAPS and (period is None or self._steps_since_estimate >= PERIOD_HISTORY):
            self._period_ns = int(np.median(np.fromiter(self._steps, dtype=np.int64)))
            self._steps_since_estimate = 0

    def _restart_check(self, stamp_ns: int, key: tuple[str, ...], positions: np.ndarray) -> None:
        """A message older than what was handed on: late (dropped), or the first of a restarted stream."""
        candidate = self._restart_candidate
        if candidate is None:
            self._restart_candidate = (stamp_ns, key, positions)
            return
        if stamp_ns >= candidate[0]:  # the stream goes on from the candidate: it restarted
            self._restart_candidate = None
            self._notice("info", f"{self.source}: stamps went back to {candidate[0] / NS:.6f} s and the stream "
                                 "went on from there: stream restarted", "restart")
            self._restart("the stream restarted")
            self.stats.restarts += 1
            self._on_message(*candidate)
            self._on_message(stamp_ns, key, positions)
            return
        self._drop_restart_candidate()
        self._restart_candidate = (stamp_ns, key, positions)

    def _drop_restart_candidate(self) -> None:
        if self._restart_candidate is None:
            return
        stamp_ns = self._restart_candidate[0]
        self._restart_candidate = None
        self.stats.late += 1
        self._loss(stamp_ns, "late", 1)
        self._notice("warn", f"{self.source}: sample stamped {stamp_ns / NS:.6f} s came after "
                             f"{(self._released_ns or 0) / NS:.6f} s (beyond the reorder window): dropped", "late")

    def _restart(self, why: str) -> None:
        self._release(None)
        self._feed()
        self._close("stream_restarted")
        if self.segmenter is not None:
            self.segmenter.reset()
        self._held.reset()
        self._newest_ns = None
        self._released_ns = None
        self._steps.clear()
        self._period_ns = None

    def _tick(self, now_s: float) -> None:
        if self._wall is not None:
            self._clock += min(max(now_s - self._wall, 0.0), MAX_IDLE_STEP_S)
        self._wall = now_s

    # ------------------------------------------------------------------------------------------ motions
    def _feed_if_due(self) -> None:
        if self._feed_t and (self._feed_t[-1] - self._feed_t[0] >= FEED_SPAN_S or len(self._feed_t) >= 64):
            self._feed()

    def _feed(self) -> None:
        """Hand the accepted samples to the segmenter; collect the motions that ended."""
        if not self._feed_t:
            return
        if self.segmenter is None:
            self.segmenter = MotionSegmenter(self._names, self.segmentation, source=self.source)
            for early in self._early_base:
                self.segmenter.add_base_pose(*early)
            self._early_base.clear()
            missing = [name for name in self.required_joints if name not in self._column]
            if missing:
                self._notice("warn", f"{self.source} lacks {len(missing)} joint(s) the pool needs "
                                     f"({_names(missing)}): its motions will not be analysed", "required")
        times = np.array(self._feed_t)
        positions = np.array(self._feed_q)
        self._feed_t.clear()
        self._feed_q.clear()
        batch = self.segmenter.add_many(times, positions)
        for t in batch.started_s:
            self._notice("info", f"motion started at t={t:.3f} s", "started")
        for count in batch.discarded:
            self._refuse(f"motion of {count} samples ignored (min_motion_samples="
                         f"{self.segmentation.min_motion_samples})", times[0], times[-1], count)
        if batch.dropped:
            self._notice("warn", f"{self.source}: buffer full (max_buffer_samples="
                                 f"{self.segmentation.max_buffer_samples}): oldest samples dropped", "buffer")
        for segment in batch.segments:
            self._on_segment(segment)

    def _close(self, reason: str) -> None:
        if self.segmenter is None:
            return
        closed = self.segmenter.close(reason)
        if closed.discarded:
            end = self.segmenter.last_stamp_s or 0.0
            self._refuse(f"motion of {closed.discarded} samples ended by {reason.replace('_', ' ')} ignored "
                         f"(min_motion_samples={self.segmentation.min_motion_samples})", end, end, closed.discarded)
        if closed.segment is not None:
            self._on_segment(closed.segment)

    def _on_segment(self, segment: Segment) -> None:
        first = self._motions_seen == 0
        self._motions_seen += 1
        vetted = self._vet(segment, ignore_start=first and self.recording_start)
        if isinstance(vetted, MotionRefused):
            self._emit_refused(vetted)
            return
        if self.use_base_pose and self.segmenter is not None and self.segmenter.has_base_poses and \
                not self.segmenter.attach_base_poses(segment):
            self._awaiting.append(_Awaiting(segment, vetted.warnings, self._clock + self.params.stream_timeout_s))
            return
        self._deliver(vetted)

    def _vet(self, segment: Segment, ignore_start: bool = False) -> MotionReady | MotionRefused:
        """Refuse what must not be analysed; otherwise the motion with its warnings."""
        missing = [name for name in self.required_joints if name not in self._column]
        reason = ""
        if missing:
            reason = f"the stream lacks {len(missing)} joint(s) the pool needs ({_names(missing)})"
        elif not segment.rest_before and not ignore_start:
            reason = "its start was missed (already moving at the first sample, no rest seen before it)"
        if reason:
            return MotionRefused(f"motion {segment.start_s:.3f}-{segment.end_s:.3f} s not analysed: {reason}",
                                 segment.start_s, segment.end_s, segment.n_samples)
        return MotionReady(segment, self._warnings(segment))

    def _warnings(self, segment: Segment) -> list[str]:
        warnings = []
        start, end = segment.start_s, segment.end_s
        totals: dict[str, int] = {}
        for stamp_s, kind, count in self._losses:
            if start <= stamp_s <= end:
                totals[kind] = totals.get(kind, 0) + count
        what = {"lost": "missing from the stamps (gaps)", "late": "arrived too late and were dropped",
                "incomplete": "lacked joints and were dropped"}
        for kind, count in totals.items():
            warnings.append(f"{count} sample(s) {what[kind]} during the motion "
                            f"({count / max(segment.n_samples + count, 1):.1%} of it)")
        if segment.truncated:
            warnings.append("the motion outlived the buffer (max_buffer_samples="
                            f"{self.segmentation.max_buffer_samples}): its beginning was dropped")
        if segment.end_reason not in ("settled", "buffer"):
            warnings.append(f"the motion ended by {segment.end_reason.replace('_', ' ')}, before it settled")
        if not segment.rest_before:
            warnings.append("no rest seen before the motion: analysed from the first sample received "
                            "(its start may have been missed)")
        return warnings

    def _refuse(self, reason: str, start_s: float, end_s: float, samples: int) -> None:
        self._emit_refused(MotionRefused(reason, start_s, end_s, samples))

    def _emit_refused(self, refused: MotionRefused) -> None:
        self.stats.refused += 1
        self._events.append(refused)

    def _check_awaiting(self) -> None:
        for entry in list(self._awaiting):
            complete = self.segmenter is not None and self.segmenter.attach_base_poses(entry.segment)
            if complete or self._clock >= entry.deadline:
                self._awaiting.remove(entry)
                if not complete:
                    entry.warnings.append("base_pose does not cover every sample of the motion: the base is "
                                          "reconstructed from the support foot")
                self._deliver(MotionReady(entry.segment, entry.warnings))

    def _deliver(self, motion: MotionReady) -> None:
        end_s = motion.segment.end_s
        motion.end_ns = next((ns for ns in reversed(self._recent_ns) if ns * 1e-9 == end_s), None)
        if self.use_base_pose and motion.segment.trajectory.base_poses is None and \
                not any("base_pose" in w for w in motion.warnings):
            motion.warnings.append("no base_pose for the motion: the base is reconstructed from the support foot")
        self.stats.motions += 1
        self.last_motion = motion
        self._events.append(motion)

    # -------------------------------------------------------------------------------------------- misc
    def _reject(self, why: str) -> None:
        self.stats.rejected += 1
        self._notice("warn", f"{self.source}: message ignored: {why}", "rejected")

    def _loss(self, stamp_ns: float, kind: str, count: int) -> None:
        self._losses.append((stamp_ns * 1e-9, kind, count))

    def _notice(self, level: str, text: str, key: str) -> None:
        self._events.append(Notice(level, text, key))


def _names(names: Sequence[str], shown: int = 3) -> str:
    """``a, b, c (+2 more)``."""
    head = ", ".join(names[:shown])
    return head + (f" (+{len(names) - shown} more)" if len(names) > shown else "")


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


def decimated(trajectory: JointTrajectory, max_rate_hz: float) -> tuple[JointTrajectory, int]:
    """Every k-th sample of ``trajectory`` so that its rate is at most ``max_rate_hz`` (0: no limit); (trajectory, k).

    A 1 kHz stream carries five times the samples of the paper's 200 Hz for the same motion; the analysis needs
    the motion, not the rate (exact samples stay exact), and its cost grows with the samples."""
    if max_rate_hz <= 0.0 or trajectory.n_samples < 3:
        return trajectory, 1
    rate_hz = 1.0 / float(np.median(np.diff(trajectory.times_s)))
    step = int(np.ceil(rate_hz / max_rate_hz - 1e-9))
    if step <= 1:
        return trajectory, 1
    keep = slice(0, None, step)
    base = None if trajectory.base_poses is None else trajectory.base_poses[keep]
    return JointTrajectory(trajectory.times_s[keep], list(trajectory.joint_names), trajectory.positions[keep], base,
                           trajectory.source), step
