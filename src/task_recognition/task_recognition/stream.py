"""Live joint stream → complete, ordered samples → motions: what a recognizer node does between messages and
``recognize()``, without ROS (so that it is tested under plain pytest).

A :class:`StreamSession` takes ``JointState``-like messages (stamp [ns], joint names, positions) and base
poses as they arrive and hands out events (:class:`MotionReady`, :class:`MotionRefused`, :class:`Notice`).
Steps 1–5 below are its intake (:mod:`~task_recognition.stream_intake`, merging on
:mod:`~task_recognition.stamp_merge`); its parameters, counters and events are in
:mod:`~task_recognition.stream_events`.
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
9. **Foresight** (``foresee``): a motion that ends among the held samples is foreseen
   (:class:`MotionForeseen`, :mod:`~task_recognition.stream_foresight`) before its :class:`MotionReady`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .segmentation import MotionSegmenter, Segment, SegmentationParams
from .stream_events import (Event, MotionForeseen, MotionReady, MotionRefused, Notice, StreamParams, StreamStats,
                            joint_list, motion_warnings)
from .stream_foresight import Foresight
from .stream_intake import StreamIntake

MAX_IDLE_STEP_S = 0.1  # idle time grows by at most this per poll (a stalled process polls late, not idle)
FEED_SPAN_S = 0.01  # samples go to the segmenter in batches spanning about this long (stamps)
RECENT_STAMPS = 4096  # exact stamps kept to stamp results with their motion's last sample
LOSS_HISTORY = 10_000  # loss events remembered to attribute them to motions


@dataclass
class _Awaiting:
    segment: Segment
    warnings: list[str]
    deadline: float  # session idle clock [s]


class StreamSession:
    """Reads one joint stream (see the module docstring); events come out of :meth:`take_events`.

    Steps 1–5 (names, merging, order, stamps, gaps) are its
    :class:`~task_recognition.stream_intake.StreamIntake`, which hands complete samples in stamp order to the
    session (its :class:`~task_recognition.stream_intake.SampleSink`); steps 6–8 (stops, motions, base poses)
    are here.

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
        foresee: hand out :class:`MotionForeseen` events (a live analysis started early).
    """

    def __init__(self, params: StreamParams, segmentation: SegmentationParams, source: str = "joint stream",
                 required_joints: Sequence[str] = (), use_base_pose: bool = False, recording_start: bool = False,
                 on_sample: Callable[[int, np.ndarray], None] | None = None, foresee: bool = False) -> None:
        params.validate()
        segmentation.validate()
        self.params = params
        self.segmentation = segmentation
        self.source = source
        self.required_joints = list(required_joints)
        self.use_base_pose = use_base_pose
        self.recording_start = recording_start
        self.on_sample = on_sample
        self.foresight = Foresight() if foresee else None
        self._motions_seen = 0  # motions that ended, refused or not (recording_start applies to the first)
        self.stats = StreamStats()
        self.intake = StreamIntake(params, self.stats, self, source)
        self.segmenter: MotionSegmenter | None = None
        self.last_motion: MotionReady | None = None  # last motion handed out, for on-demand analysis
        self._events: list[Event] = []
        self._feed_t: list[float] = []
        self._recent_ns: deque[int] = deque(maxlen=RECENT_STAMPS)  # exact stamps of the last samples
        self._feed_q: list[np.ndarray] = []
        self._losses: deque[tuple[float, str, int]] = deque(maxlen=LOSS_HISTORY)  # (stamp s, kind, samples)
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
        self.intake.message(stamp_ns, names, positions, now_s)
        self._feed_if_due()
        if self.foresight is not None:
            self._foresee()

    def reject_message(self, why: str) -> None:
        """A joint message that could not be read at all (``why``): counted as rejected, with a notice."""
        self.stats.messages += 1
        self.intake.reject(why)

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
        late = self._wall is not None and now_s - self._wall > MAX_IDLE_STEP_S
        self._tick(now_s)
        # the first poll after a stall comes before the messages that waited: only a second one without any
        # message between them means the stream is quiet. A late poll is that first one even when an on-time
        # poll came, without messages, just before the stall began (between two parts of a sample)
        self._quiet_polls = 1 if late else self._quiet_polls + 1
        idle = self._clock - self._last_sample_clock
        if self._quiet_polls >= 2 and idle >= self.params.reorder_window_s:
            self.intake.quiet()
            self._feed()
        if idle >= self.params.stream_timeout_s and self.in_motion:
            self.notice("info", f"{self.source} stopped during a motion: motion ended", "stopped")
            self._close("stream_stopped")
        self._check_awaiting()

    @property
    def joint_names(self) -> list[str]:
        """The joint set the stream settled on (columns of the samples), in first-seen order."""
        return list(self.intake.names)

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
    def _tick(self, now_s: float) -> None:
        if self._wall is not None:
            self._clock += min(max(now_s - self._wall, 0.0), MAX_IDLE_STEP_S)
        self._wall = now_s

    # ------------------------------------------------------------- the intake's sink (stream_intake.SampleSink)
    @property
    def in_motion(self) -> bool:
        return self.segmenter is not None and self.segmenter.in_motion

    @property
    def started(self) -> bool:
        return self.segmenter is not None

    def accept_sample(self, stamp_ns: int, values: np.ndarray) -> None:
        self._recent_ns.append(stamp_ns)
        self._feed_t.append(stamp_ns * 1e-9)
        self._feed_q.append(values)
        if self.on_sample is not None:
            self.on_sample(stamp_ns, values)

    def flush_samples(self) -> None:
        self._feed()

    def close_motion(self, reason: str) -> None:
        self._close(reason)

    def reset_motion(self) -> None:
        if self.segmenter is not None:
            self.segmenter.reset()

    def forget_joint_set(self) -> None:
        self._feed_t.clear()
        self._feed_q.clear()
        self.segmenter = None
        self.last_motion = None  # it was another robot's (or another joint set's) motion

    def record_loss(self, stamp_ns: float, kind: str, count: int) -> None:
        self._losses.append((stamp_ns * 1e-9, kind, count))

    def notice(self, level: str, text: str, key: str) -> None:
        self._events.append(Notice(level, text, key))

    # ------------------------------------------------------------------------------------------ motions
    def _feed_if_due(self) -> None:
        if self._feed_t and (self._feed_t[-1] - self._feed_t[0] >= FEED_SPAN_S or len(self._feed_t) >= 64):
            self._feed()

    def _feed(self) -> None:
        """Hand the accepted samples to the segmenter; collect the motions that ended."""
        if not self._feed_t:
            return
        if self.segmenter is None:
            self.segmenter = MotionSegmenter(self.intake.names, self.segmentation, source=self.source)
            for early in self._early_base:
                self.segmenter.add_base_pose(*early)
            self._early_base.clear()
            missing = [name for name in self.required_joints if name not in self.intake.column]
            if missing:
                self.notice("warn", f"{self.source} lacks {len(missing)} joint(s) the pool needs "
                            f"({joint_list(missing)}): its motions will not be analysed", "required")
        times = np.array(self._feed_t)
        positions = np.array(self._feed_q)
        self._feed_t.clear()
        self._feed_q.clear()
        batch = self.segmenter.add_many(times, positions)
        for t in batch.started_s:
            self.notice("info", f"motion started at t={t:.3f} s", "started")
        for count in batch.discarded:
            self._refuse(f"motion of {count} samples ignored (min_motion_samples="
                         f"{self.segmentation.min_motion_samples})", times[0], times[-1], count)
        if batch.dropped:
            self.notice("warn", f"{self.source}: buffer full (max_buffer_samples="
                        f"{self.segmentation.max_buffer_samples}): oldest samples dropped", "buffer")
        for segment in batch.segments:
            self._on_segment(segment)

    def _foresee(self) -> None:
        segmenter = self.segmenter
        segment = self.foresight.look(segmenter, self._feed_t, self._feed_q, self.intake.foreseeable(),
                                      self.use_base_pose and segmenter is not None and segmenter.has_base_poses)
        if segment is not None and isinstance(self._vet(segment, self._motions_seen == 0 and self.recording_start),
                                              MotionReady):
            self._events.append(MotionForeseen(segment.trajectory))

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
        missing = [name for name in self.required_joints if name not in self.intake.column]
        reason = ""
        if missing:
            reason = f"the stream lacks {len(missing)} joint(s) the pool needs ({joint_list(missing)})"
        elif not segment.rest_before and not ignore_start:
            reason = "its start was missed (already moving at the first sample, no rest seen before it)"
        if reason:
            return MotionRefused(f"motion {segment.start_s:.3f}-{segment.end_s:.3f} s not analysed: {reason}",
                                 segment.start_s, segment.end_s, segment.n_samples)
        return MotionReady(segment, motion_warnings(segment, self._losses, self.segmentation.max_buffer_samples))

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
