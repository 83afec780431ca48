"""Long recordings: a bag streamed through the live segmenter, one recognition per motion, memory bounded.

:func:`analyze_recording` reads the bag as a stream (:class:`~task_recognition.bag.SampleStream`: a few messages
of look-ahead, never the whole bag), feeds the cleaned samples to the live recognizer's
:class:`~task_recognition.segmentation.MotionSegmenter` in batches (``add_many``) and recognises each motion as
soon as it ends, keeping only its :class:`~task_recognition.results.SegmentResult`. So the memory is bounded by
the longest motion (``max_buffer_samples``), whatever the length of the recording.

A recording that holds one motion and at most ``max_buffer_samples`` samples is analysed as the paper does
(Sec. V): from the motion's onset (rest before it trimmed) to the end of the recording, so the converging tail
counts; the result then has no segments. Otherwise every motion is a segment (times in s from the recording's
first sample) and the top-level result is their union (:func:`~task_recognition.results.merge_segments`).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bag import BASE_POSE_TOPIC, JOINT_STATES_TOPIC, SampleStream, pair_base_poses
from .errors import TaskRecognitionError, TrajectoryError
from .joint_samples import RepairLog
from .pool import TaskPool
from .results import RecognitionResult, SegmentResult, merge_segments
from .reverse_control import RecognitionOptions, recognize
from .segmentation import MotionSegmenter, Segment, SegmentationParams
from .trajectory import JointTrajectory, require_joints

BATCH_SAMPLES = 256  # samples handed to the segmenter at once


@dataclass
class RecordingAnalysis:
    """What :func:`analyze_recording` found: the result, and the samples it spans when they were kept (a
    recording of at most ``max_buffer_samples`` samples), for the plots and the HTML report."""

    result: RecognitionResult
    trajectory: JointTrajectory | None


def analyze_trajectory(trajectory: JointTrajectory, pool: TaskPool, options: RecognitionOptions | None = None,
                       notes: list[str] | None = None) -> RecognitionResult:
    """:func:`recognize`, with what reading the trajectory repaired or dropped (and ``notes``) first in the warnings."""
    result = recognize(trajectory, pool, options)
    result.warnings = list(trajectory.warnings) + list(notes or []) + list(result.warnings)
    return result


def analyze_recording(
    bag: str | Path, pool: TaskPool, options: RecognitionOptions | None = None, topic: str = JOINT_STATES_TOPIC,
    base_topic: str | None = BASE_POSE_TOPIC, salvage: bool = False,
    segmentation: SegmentationParams | None = None,
) -> RecordingAnalysis:
    """Recognise the tasks of every motion of the recording ``bag`` (see the module docstring)."""
    params = segmentation or SegmentationParams()
    params.validate()
    robot = pool.robot
    stream = SampleStream(Path(bag), topic, base_topic or None, robot.actuated_joints, robot.velocity_limits(),
                          salvage)
    cutter = _MotionCutter(params, pool, options, f"bag {bag}", stream.base_topic)
    for kind, stamp_ns, value in stream:
        if kind == "joints":
            if cutter.segmenter is None:
                probe = JointTrajectory(np.zeros(1), stream.joints, value[None, :], source=f"bag {bag}",
                                        unknown_names=stream.unknown_names)
                require_joints(probe, robot)  # before streaming the rest of a long recording
            cutter.joint(stamp_ns, value, stream.joints)
        else:
            cutter.base(stamp_ns, value)
    cutter.finish()
    stream.check_usable(cutter.samples)
    return cutter.analysis(stream.log)


class _MotionCutter:
    """Feeds samples to the segmenter and recognises each motion as it ends (the first one is held back until a
    second motion shows up, since a recording of one motion is analysed whole)."""

    def __init__(self, params: SegmentationParams, pool: TaskPool, options: RecognitionOptions | None,
                 source: str, base_topic: str | None) -> None:
        self.params = params
        self.pool = pool
        self.options = options
        self.source = source
        self.base_topic = base_topic
        self.segmenter: MotionSegmenter | None = None
        self.t0_ns: int | None = None
        self.times: list[float] = []
        self.rows: list[np.ndarray] = []
        self.base_poses: OrderedDict[int, np.ndarray] = OrderedDict()  # by stamp [ns], the most recent ones
        self.whole_stamps: list[int] | None = []  # every sample, while the recording is short enough
        self.whole_rows: list[np.ndarray] = []
        self.whole_base: dict[int, np.ndarray] = {}
        self.names: list[str] = []
        self.samples = 0
        self.last_s = 0.0
        self.first_motion: Segment | None = None
        self.motions = 0
        self.segments: list[SegmentResult] = []
        self.notes: list[str] = []

    def _t(self, stamp_ns: int) -> float:
        if self.t0_ns is None:
            self.t0_ns = stamp_ns
        return (stamp_ns - self.t0_ns) * 1e-9

    def joint(self, stamp_ns: int, row: np.ndarray, names: list[str]) -> None:
        t_s = self._t(stamp_ns)
        if self.segmenter is None:
            self.names = list(names)
            self.segmenter = MotionSegmenter(self.names, self.params, self.source)
        self.samples += 1
        self.last_s = t_s
        self.times.append(t_s)
        self.rows.append(row)
        if self.whole_stamps is not None:
            if len(self.whole_stamps) < self.params.max_buffer_samples:
                self.whole_stamps.append(stamp_ns)
                self.whole_rows.append(row)
            else:
                self.whole_stamps, self.whole_rows, self.whole_base = None, [], {}
        if len(self.times) >= BATCH_SAMPLES:
            self._feed()

    def base(self, stamp_ns: int, pose: np.ndarray) -> None:
        self._t(stamp_ns)
        if self.whole_stamps is not None:
            self.whole_base[stamp_ns] = pose
        self.base_poses[stamp_ns] = pose
        while len(self.base_poses) > 2 * self.params.max_buffer_samples:
            self.base_poses.popitem(last=False)

    def _feed(self) -> None:
        if not self.times:
            return
        batch = self.segmenter.add_many(np.asarray(self.times), np.asarray(self.rows))
        self.times, self.rows = [], []
        for segment in batch.segments:
            self._motion(segment)

    def finish(self) -> None:
        if self.segmenter is None:
            return
        self._feed()
        closed = self.segmenter.close("recording_end")
        if closed.segment is not None:
            self._motion(closed.segment)

    def _motion(self, segment: Segment) -> None:
        self.motions += 1
        if self.motions == 1:
            self.first_motion = segment
            return
        if self.first_motion is not None:
            self._analyse(self.first_motion, 1)
            self.first_motion = None
        self._analyse(segment, self.motions)

    def _analyse(self, segment: Segment, number: int) -> None:
        start, end = segment.start_s, segment.end_s
        log = RepairLog(f"motion {number}")
        stamps = self.t0_ns + np.rint(segment.trajectory.times_s * 1e9).astype(np.int64)
        stamps, rows, base = pair_base_poses(stamps, segment.trajectory.positions, self.base_poses, log,
                                             self.base_topic)
        trajectory = JointTrajectory((stamps - self.t0_ns) * 1e-9, list(self.names), rows, base, self.source)
        notes = _segment_notes(segment) + log.warnings()
        try:
            result = analyze_trajectory(trajectory, self.pool, self.options, notes)
        except TaskRecognitionError as err:
            self.notes.append(f"motion {number} ({start:.3f}–{end:.3f} s) not analysed: {err}")
            return
        result.first_iteration_fits = []  # the per-sample fits of every candidate: not kept for every motion
        self.segments.append(SegmentResult(start, end, result))

    def analysis(self, log: RepairLog) -> RecordingAnalysis:
        whole = self._whole_trajectory(log)
        read_warnings = log.warnings()
        if whole is not None and self.motions <= 1:
            notes = _segment_notes(self.first_motion, whole_recording=True) if self.first_motion else \
                [f"{self.source}: no motion above {self.params.speed_threshold:g} rad/s found: the whole recording "
                 "analysed"]
            if self.first_motion is not None:
                onset = int(np.searchsorted(whole.times_s, self.first_motion.start_s - 1e-9))
                whole = whole.slice(onset)
            return RecordingAnalysis(analyze_trajectory(whole, self.pool, self.options, notes), whole)
        if self.first_motion is not None:
            self._analyse(self.first_motion, 1)
        if not self.segments:
            why = "; ".join(self.notes) or f"no motion above {self.params.speed_threshold:g} rad/s"
            msg = f"{self.source}: nothing to analyse in {self.last_s:.1f} s of recording ({why})"
            raise TrajectoryError(msg)
        result = merge_segments(self.segments, duration_s=self.last_s,
                                warnings=list(read_warnings) + self.notes)
        return RecordingAnalysis(result, whole)

    def _whole_trajectory(self, log: RepairLog) -> JointTrajectory | None:
        """Every sample (with the base poses of their stamps), if the recording was short enough to keep them."""
        if self.whole_stamps is None:
            return None
        stamps, rows, base = pair_base_poses(np.asarray(self.whole_stamps, dtype=np.int64),
                                             np.asarray(self.whole_rows), self.whole_base, log, self.base_topic)
        return JointTrajectory((stamps - self.t0_ns) * 1e-9, list(self.names), rows, base, self.source,
                               log.warnings())


def _segment_notes(segment: Segment, whole_recording: bool = False) -> list[str]:
    """Warnings that a motion's segmentation calls for."""
    notes = []
    where = f"motion at {segment.start_s:.3f} s"
    if not segment.rest_before:
        notes.append(f"{where}: already moving at the first sample received (no rest seen before it): its start "
                     "may not have been recorded")
    if segment.truncated:
        notes.append(f"{where}: longer than the segment buffer, its beginning was dropped")
    if segment.end_reason not in ("settled", "recording_end") and not whole_recording:
        notes.append(f"{where}: ended by {segment.end_reason}, not at rest")
    return notes
