"""The end of a motion foreseen while its last samples are still in the reorder window, for an analysis started
before the stream hands the motion out.

A :class:`~task_recognition.stream.StreamSession` holds each sample for ``reorder_window_s`` of stamps (a late
one is put back in its place) and hands samples to the segmenter in batches of ``FEED_SPAN_S``: the motion that
ends at a sample is handed out 10–25 ms (stamps) after that sample arrived, at 200 Hz. :class:`Foresight` looks
at the samples held at each message: when the motion in progress may have settled among them, a copy of the
segmenter is fed the samples as they are held (as if none came late) and the motion it cuts, if any, is
foreseen. Whatever comes late afterwards only changes the real motion: an analysis of the foreseen one is
used only for a motion that equals it bit for bit (:func:`~task_recognition.trajectory.same_trajectory`; the
recognizer's :class:`~task_recognition.analysis_worker.AnalysisProcesses`), so results never depend on
foresight, only when they come. No ROS here.
"""

from __future__ import annotations

import copy
from typing import Sequence

import numpy as np

from .segmentation import MotionSegmenter
from .segments import Segment


class Foresight:
    """At most one foreseen motion per motion of the segmenter (see the module docstring)."""

    def __init__(self) -> None:
        self._foreseen = False  # the motion in progress was foreseen

    def look(self, segmenter: MotionSegmenter | None, pending_t: Sequence[float], pending_q: Sequence[np.ndarray],
             held: Sequence[tuple[int, np.ndarray]], base_poses: bool = False) -> Segment | None:
        """The motion the segmenter will cut from the samples accepted but not yet fed (``pending_t`` [s],
        ``pending_q``) and the held ones (``held``: (stamp [ns], positions), in the order they would be handed on)
        if they come as they are, when it may end among them and was not foreseen yet; else None. With
        ``base_poses``, a motion is foreseen only once the base poses of all its samples are in (the motion handed
        out waits for them: one foreseen without them would be analysed for nothing)."""
        if segmenter is None or not segmenter.in_motion:
            self._foreseen = False
            return None
        if self._foreseen or not held or not segmenter.may_settle_by(held[-1][0] * 1e-9):
            return None
        fork = copy.deepcopy(segmenter)  # the session's conversion of stamps, so that the samples are equal
        batch = fork.add_many(np.array([*pending_t, *(stamp_ns * 1e-9 for stamp_ns, _ in held)]),
                              np.array([*pending_q, *(row for _, row in held)]))
        if not batch.segments or (base_poses and batch.segments[0].trajectory.base_poses is None):
            return None
        self._foreseen = True
        return batch.segments[0]
