"""Live joint messages → complete samples in stamp order: the intake of a
:class:`~task_recognition.stream.StreamSession` (steps 1–5 of its docstring: names, merging, order, stamps,
gaps), without ROS.

:class:`StreamIntake` reads ``JointState``-like messages (stamp [ns], names, positions) by joint name, merges
the parts of one stamp (:class:`~task_recognition.stamp_merge.PartialSamples`), holds samples for the reorder
window, tells a late sample from a restarted stream, and counts what is lost in the session's
:class:`~task_recognition.stream_events.StreamStats`. Complete samples go, in stamp order, to a
:class:`SampleSink` (the session), which is also told when a run of samples ends (a gap, a restart, a new
joint set), so that it closes the motion in progress.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol, Sequence

import numpy as np

from .stamp_merge import PartialSamples
from .stream_events import NS, StreamParams, StreamStats, joint_list

PERIOD_HISTORY = 64  # stamp steps kept to estimate the stream's period
GAP_FACTOR = 1.5  # a step longer than this many periods is a gap
MIN_STEPS_FOR_GAPS = 8  # gaps are counted once the period is known from this many steps
SHRINK_AFTER = 50  # this many consecutive samples lacking the same joints: the joint set shrinks to what is left


class SampleSink(Protocol):
    """Where the intake's samples go (the stream session), in the order of the calls."""

    in_motion: bool  # a motion is in progress
    started: bool  # samples of the current joint set were handed on

    def accept_sample(self, stamp_ns: int, values: np.ndarray) -> None:
        """A complete sample (positions in joint-set order), in stamp order."""

    def flush_samples(self) -> None:
        """Process the samples accepted so far (before a run ends)."""

    def close_motion(self, reason: str) -> None:
        """The run of samples ended (``reason``: stream_gap, stream_restarted, joint_set_changed)."""

    def reset_motion(self) -> None:
        """The next samples start a new buffer (after :meth:`close_motion`)."""

    def forget_joint_set(self) -> None:
        """The joint set changed: what was gathered for the old one is dropped."""

    def notice(self, level: str, text: str, key: str) -> None: ...

    def record_loss(self, stamp_ns: float, kind: str, count: int) -> None:
        """``count`` samples lost (``kind``: lost, late, incomplete) around ``stamp_ns``."""


class StreamIntake:
    """Messages in, complete samples in stamp order out to ``sink`` (see the module docstring)."""

    def __init__(self, params: StreamParams, stats: StreamStats, sink: SampleSink, source: str) -> None:
        self.params = params
        self.stats = stats
        self.sink = sink
        self.source = source
        self.names: list[str] = []  # the joint set, in first-seen order
        self.column: dict[str, int] = {}
        self._layouts: dict[tuple[str, ...], tuple[np.ndarray, bool] | None] = {}
        self._stamped: bool | None = None  # decided by the first message
        self._held = PartialSamples(0)  # samples being assembled from their parts (tolerance: _set_stamped)
        self._newest_ns: int | None = None  # newest stamp of the current run
        self._released_ns: int | None = None  # last stamp handed on
        self._restart_candidate: tuple[int, tuple[str, ...], np.ndarray] | None = None
        self._steps: deque[int] = deque(maxlen=PERIOD_HISTORY)
        self._period_ns: int | None = None
        self._steps_since_estimate = 0
        self._missing_streak = 0
        self._missing_names: frozenset[str] = frozenset()

    def message(self, stamp_ns: int, names: Sequence[str], positions: Sequence[float], now_s: float) -> None:
        """One ``JointState`` message: stamp [ns] (0: maybe unstamped), names, positions [rad]; arrival [s]."""
        key = tuple(names)
        positions = np.asarray(positions, dtype=float)
        if not key:
            self.reject("no joint names")
            return
        if positions.shape != (len(key),):
            self.reject(f"{len(key)} names but {positions.size} positions")
            return
        if not np.isfinite(positions).all():
            self.reject("non-finite position")
            return
        if self._stamped is None:
            self._set_stamped(stamp_ns != 0)
            if not self._stamped:
                self.sink.notice("info", f"{self.source}: header stamps are 0: the stream is unstamped, samples are "
                                 "stamped on arrival", "unstamped")
        if not self._stamped:
            if stamp_ns != 0:
                self.sink.notice("warn", f"{self.source}: a stamped message in an unstamped stream: stamps used "
                                 "from now on, buffer restarted", "stamped")
                self._set_stamped(True)
                self._restart("the stream became stamped")
            else:
                stamp_ns = int(round(now_s * NS))
        self._on_message(int(stamp_ns), key, positions)

    def quiet(self) -> None:
        """The stream is quiet (no message for the reorder window): hand on every held sample."""
        self._drop_restart_candidate()
        self._release(None)

    def foreseeable(self) -> list[tuple[int, np.ndarray]]:
        """The held samples that come next if none comes late: the complete ones, in stamp order, up to the first
        incomplete one; none while a message older than the released ones may be a restart."""
        return [] if self._restart_candidate is not None else self._held.complete_run()

    def _set_stamped(self, stamped: bool) -> None:
        """Stamped parts merge within ``merge_tolerance_s``; arrival-stamped ones within the reorder window."""
        self._stamped = stamped
        self._held.tolerance_ns = int((self.params.merge_tolerance_s if stamped else self.params.reorder_window_s) * NS)

    def reject(self, why: str) -> None:
        """A malformed message (``why``): dropped, counted, noticed."""
        self.stats.rejected += 1
        self.sink.notice("warn", f"{self.source}: message ignored: {why}", "rejected")

    def _layout(self, key: tuple[str, ...]) -> tuple[np.ndarray, bool] | None:
        """(columns of the message's joints in the joint set, whether it covers the whole set); None if bad."""
        cached = self._layouts.get(key, False)
        if cached is not False:
            return cached  # type: ignore[return-value]
        layout: tuple[np.ndarray, bool] | None
        if len(set(key)) != len(key):
            layout = None
        else:
            new = [name for name in key if name not in self.column]
            if new:
                self._grow_joint_set(new)
            columns = np.fromiter((self.column[name] for name in key), dtype=np.intp, count=len(key))
            layout = (columns, len(key) == len(self.names))
        self._layouts[key] = layout
        return layout

    def _grow_joint_set(self, new: list[str]) -> None:
        if self.sink.started and self._released_ns is not None:
            before = len(self.names)
            self._release(None)
            self.sink.flush_samples()
            self.sink.close_motion("joint_set_changed")
            self.sink.notice("info", f"{self.source}: joint set changed ({before} → {before + len(new)} joints, new: "
                             f"{joint_list(new)}): buffer restarted", "joints")
            self._new_joint_set(self.names + new)
            return
        for name in new:  # still assembling the first samples: widen what is held
            self.column[name] = len(self.names)
            self.names.append(name)
        self._held.widen(len(new))
        self._layouts.clear()

    def _new_joint_set(self, names: list[str]) -> None:
        self.names = list(names)
        self.column = {name: k for k, name in enumerate(self.names)}
        self._layouts.clear()
        self._held.reset(len(self.names))
        self.sink.forget_joint_set()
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
            self.reject("duplicated joint names")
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
            self.sink.notice("warn", f"{self.source}: joints received twice for stamp {stamp_ns / NS:.6f} s: first "
                             "values kept", "duplicate")
            return
        match = None if complete else self._held.match(stamp_ns, columns)
        if match is None:
            self._held.open(stamp_ns, columns, positions)
            if len(self._held) > self.params.max_pending:
                self._release(self._held.oldest)
            return
        self._held.fill(match, columns, positions)

    def _release(self, upto_ns: int | None) -> None:
        """Hand on the held samples stamped at or before ``upto_ns`` (all if None), in stamp order. A sample still
        waiting for a part blocks the ones after it until ``merge_wait_s`` of newer stamps have come."""
        if not len(self._held) or (upto_ns is not None and self._held.oldest > upto_ns):
            return  # nothing held that old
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
        missing = frozenset(self.names[k] for k in np.flatnonzero(np.isnan(values)))
        self.stats.incomplete += 1
        self.sink.record_loss(stamp_ns, "incomplete", 1)
        self._missing_streak = self._missing_streak + 1 if missing == self._missing_names else 1
        self._missing_names = missing
        if self._missing_streak == 1:
            self.sink.notice("warn", f"{self.source}: sample at {stamp_ns / NS:.6f} s lacks {len(missing)} joint(s) "
                             f"({joint_list(sorted(missing))}): dropped", "incomplete")
        if self._missing_streak >= SHRINK_AFTER:
            kept = [name for name in self.names if name not in missing]
            self.sink.flush_samples()
            self.sink.close_motion("joint_set_changed")
            self.sink.notice("warn", f"{self.source}: {SHRINK_AFTER} samples in a row without "
                             f"{joint_list(sorted(missing))}: joint set reduced to {len(kept)} joints, "
                             "buffer restarted", "joints")
            self._new_joint_set(kept)

    def _accept(self, stamp_ns: int, values: np.ndarray) -> None:
        previous = self._released_ns
        self._released_ns = stamp_ns
        if previous is not None:
            step = stamp_ns - previous
            if step > self.params.stream_timeout_s * NS:
                self.sink.flush_samples()
                self.stats.gaps += 1
                if self.sink.in_motion:
                    self.sink.notice("warn", f"{self.source}: no sample for {step / NS:.3f} s (stamps) during a "
                                     "motion: motion ended, buffer restarted", "gap")
                self.sink.close_motion("stream_gap")
                self.sink.reset_motion()
                self._steps.clear()
                self._period_ns = None
            else:
                self._count_gap(previous, step)
        self.stats.samples += 1
        self.sink.accept_sample(stamp_ns, values)

    def _count_gap(self, previous_ns: int, step_ns: int) -> None:
        period = self._period_ns
        if period is not None and step_ns > GAP_FACTOR * period:
            lost = int(round(step_ns / period)) - 1
            if lost > 0:
                self.stats.lost += lost
                self.stats.gaps += 1
                self.sink.record_loss(previous_ns + step_ns // 2, "lost", lost)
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
            self.sink.notice("info", f"{self.source}: stamps went back to {candidate[0] / NS:.6f} s and the stream "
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
        self.sink.record_loss(stamp_ns, "late", 1)
        self.sink.notice("warn", f"{self.source}: sample stamped {stamp_ns / NS:.6f} s came after "
                         f"{(self._released_ns or 0) / NS:.6f} s (beyond the reorder window): dropped", "late")

    def _restart(self, why: str) -> None:
        self._release(None)
        self.sink.flush_samples()
        self.sink.close_motion("stream_restarted")
        self.sink.reset_motion()
        self._held.reset()
        self._newest_ns = None
        self._released_ns = None
        self._steps.clear()
        self._period_ns = None

