"""Typed results of the reverse-control analysis (JSON at the edges only: :meth:`RecognitionResult.to_dict`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .methods import Method

AT_REST_NOTE = "robot at rest: no joint moved beyond its noise floor, no task to recognise"


@dataclass
class DetectedTask:
    """One recognised task.

    Attributes:
        name: pool name of the task.
        order: detection order, 1-based.
        score: selection score (lower is better; the normalised fitting residue of eq. 8 for ``paper``).
        gain: fitted exponential-decrease gain λ [1/s] (eq. 1); None for a hold task (no motion of its own).
        target: fitted target s*, as ``Task.target_to_list`` (for gaze: gazed point [m] then image target).
        hold: the task keeps its initial value (its own task-space motion is at the noise level).
        subsumes: pool tasks that this task makes redundant (e.g. ``right_screw`` subsumes ``right_grab``).
        gazed_point: for a gaze task, the estimated world point it looks at [m]; None otherwise.
        share: share of ∫‖q̇‖² dt that this task alone explains (the residual rises by this much without it);
            None where it was not computed.
    """

    name: str
    order: int
    score: float
    gain: float | None
    target: list[float]
    hold: bool = False
    subsumes: list[str] = field(default_factory=list)
    gazed_point: list[float] | None = None
    share: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "order": self.order,
            "score": self.score,
            "share": self.share,
            "params": self.params(),
            "subsumes": self.subsumes,
        }

    def params(self) -> dict[str, Any]:
        out: dict[str, Any] = {"gain": self.gain, "target": self.target, "hold": self.hold}
        if self.gazed_point is not None:
            out["gazed_point"] = self.gazed_point
        return out


@dataclass
class CandidateFit:
    """The fit of one candidate's behaviour model in its task space (for Fig. 7/9 plots)."""

    name: str
    times_s: np.ndarray  # (T,)
    observed: np.ndarray  # (T, k) observed task-space trajectory e(t) - e(0)
    fitted: np.ndarray  # (T, k) model trajectory
    score: float
    selected: bool


@dataclass
class RecognitionResult:
    """What reverse control found in one motion.

    ``motion_norm`` is ∫‖q̇‖² dt; ``residual_norms[i]`` is ∫‖P q̇‖² dt after projecting out the first i+1
    detected tasks (Fig. 6/15/17); ``final_residual`` the last of them (or ``motion_norm`` if none).

    Never confidently wrong: ``explained`` is False when no subset of the pool explains the motion down to its
    noise floor (``unexplained_share`` says how much is left); ``warnings`` lists, one line each, what was
    repaired, dropped or doubtful in the input or the answer. ``regularisation`` describes the posture /
    regularisation task accounted for (never one of ``tasks``), or None. ``segments`` holds one result per
    constant stack or per motion of a recording, times from the recording's first sample; when there are
    segments, ``tasks`` is their union. ``at_rest``: no joint moved beyond its noise floor — no task is
    reported and nothing is left to explain (``explained`` holds, ``unexplained_share`` is 0); a recording
    cut into segments is at rest when every segment is, and a segment at rest has ``"tasks": []``.
    ``alternatives``: other task sets (sorted names) that explain the motion to its noise floor with the same
    task dimension as ``tasks`` — the data cannot tell them apart (joints at bounds hide what would,
    :mod:`~task_recognition.reverse_control.identifiability`); ``ambiguous`` holds when there is one, here or
    in a segment. An answer is ``confident`` when it is explained and not ambiguous.
    """

    method: Method
    tasks: list[DetectedTask]
    motion_norm: float
    residual_norms: list[float]
    final_residual: float
    epsilon: float
    samples: int
    duration_s: float
    first_iteration_fits: list[CandidateFit] = field(default_factory=list)
    explained: bool = True
    warnings: list[str] = field(default_factory=list)
    regularisation: dict[str, Any] | None = None
    segments: list["SegmentResult"] = field(default_factory=list)
    at_rest: bool = False
    alternatives: list[list[str]] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return [task.name for task in self.tasks]

    @property
    def ambiguous(self) -> bool:
        """Another task set explains the motion (or one of its segments) as well as ``tasks``."""
        return bool(self.alternatives) or any(segment.result.ambiguous for segment in self.segments)

    @property
    def confident(self) -> bool:
        """The answer is explained by the pool to its noise floor and no other set explains it as well."""
        return self.explained and not self.ambiguous

    @property
    def unexplained_share(self) -> float:
        """∫‖P q̇‖² dt left after the detected tasks, as a share of ∫‖q̇‖² dt (0 at rest: what moved is noise)."""
        if self.at_rest or not self.motion_norm > 0.0:
            return 0.0
        return self.final_residual / self.motion_norm

    def to_dict(self) -> dict[str, Any]:
        """The JSON report of ``task-recognition analyze --json``."""
        return {
            "method": self.method.value,
            "tasks": [t.to_dict() for t in self.tasks],
            "at_rest": self.at_rest,
            "explained": self.explained,
            "unexplained_share": self.unexplained_share,
            "ambiguous": self.ambiguous,
            "alternatives": [list(names) for names in self.alternatives],
            "warnings": list(self.warnings),
            "regularisation": self.regularisation,
            "segments": [segment.to_dict() for segment in self.segments],
            "motion_norm": self.motion_norm,
            "residual_norms": list(self.residual_norms),
            "final_residual": self.final_residual,
            "epsilon": self.epsilon,
            "samples": self.samples,
            "duration_s": self.duration_s,
        }


@dataclass
class SegmentResult:
    """The recognition of one segment of a recording: a constant stack of tasks, or one motion of a long
    recording. ``start_s`` / ``end_s`` are seconds from the recording's first sample."""

    start_s: float
    end_s: float
    result: RecognitionResult

    def to_dict(self) -> dict[str, Any]:
        return {
            "start_s": self.start_s,
            "end_s": self.end_s,
            "tasks": [t.to_dict() for t in self.result.tasks],
            "at_rest": self.result.at_rest,
            "explained": self.result.explained,
            "unexplained_share": self.result.unexplained_share,
            "ambiguous": self.result.ambiguous,
            "alternatives": [list(names) for names in self.result.alternatives],
            "warnings": list(self.result.warnings),
        }


def merge_segments(segments: list[SegmentResult], duration_s: float, warnings: list[str] | None = None) -> RecognitionResult:
    """The top-level result of a recording cut into ``segments`` (CONTRACTS §1): ``tasks`` is the union of the
    segments' tasks (each as in the first segment that detected it, numbered in that order), the integrals and
    sample counts are the segments' sums, ``explained`` (``at_rest``) holds when every segment is explained (at rest), and ``warnings``
    are the recording's own (``warnings``) plus one line counting the segments that carry warnings of their own;
    ``alternatives`` stay with their segments (the recording is ``ambiguous`` when a segment is).
    ``residual_norms`` is empty: projections are per segment."""
    if not segments:
        msg = "merge_segments: no segment"
        raise ValueError(msg)
    union: dict[str, DetectedTask] = {}
    for segment in segments:
        for task in segment.result.tasks:
            union.setdefault(task.name, task)
    tasks = [replace(task, order=k) for k, task in enumerate(union.values(), start=1)]
    flagged = [k for k, segment in enumerate(segments, start=1) if segment.result.warnings]
    notes = list(warnings or [])
    if flagged:
        notes.append(f"{len(flagged)} of {len(segments)} segments carry warnings of their own (segments "
                     + ", ".join(str(k) for k in flagged[:10]) + (", ..." if len(flagged) > 10 else "") + ")")
    results = [segment.result for segment in segments]
    return RecognitionResult(
        method=results[0].method,
        tasks=tasks,
        motion_norm=float(sum(r.motion_norm for r in results)),
        residual_norms=[],
        final_residual=float(sum(r.final_residual for r in results)),
        epsilon=float(sum(r.epsilon for r in results)),
        samples=int(sum(r.samples for r in results)),
        duration_s=float(duration_s),
        explained=all(r.explained for r in results),
        warnings=notes,
        segments=list(segments),
        at_rest=all(r.at_rest for r in results),
    )
