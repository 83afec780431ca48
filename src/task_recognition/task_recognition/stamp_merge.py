"""Samples assembled from partial JointState messages by stamp and joint name (as ``joint_state_publisher``
merges its sources): the one merge-by-stamp implementation, behind both the offline reader
(:class:`~task_recognition.joint_samples.JointStateAssembler`) and the live stream
(:class:`~task_recognition.stream.StreamSession`).

A *part* is a message's positions for some columns of a joint set of ``width`` joints, stamped in ns. Parts
whose stamps are within ``tolerance_ns`` of a held sample that has none of their joints yet fill that sample
(the nearest one); otherwise a part opens a new sample. Samples are held in stamp order, whatever order the
parts came in, and :meth:`PartialSamples.release` hands them on oldest first. A sample is *complete* once no
position is NaN. What a conflict means (a joint given twice) and how long an incomplete sample may wait are
the callers' policies: the offline reader compares the two values, the live stream keeps the first message;
the offline reader holds a window of samples, the live stream a window of stamps.
"""

from __future__ import annotations

import bisect
from typing import Callable, Iterator

import numpy as np


class PartialSamples:
    """Samples being assembled from parts, keyed by stamp [ns], in stamp order (see the module docstring)."""

    def __init__(self, width: int, tolerance_ns: int = 0) -> None:
        self.width = width
        self.tolerance_ns = int(tolerance_ns)
        self._stamps: list[int] = []  # sorted
        self._rows: dict[int, np.ndarray] = {}  # stamp -> positions (width,), NaN = not given yet
        self._whole: set[int] = set()  # stamps opened with every column (complete without a NaN test)

    def __len__(self) -> int:
        return len(self._stamps)

    def __contains__(self, stamp_ns: int) -> bool:
        return stamp_ns in self._rows

    @property
    def oldest(self) -> int:
        return self._stamps[0]

    def row(self, stamp_ns: int) -> np.ndarray:
        """The held sample of this exact stamp (modified in place by callers that fill it joint by joint)."""
        self._whole.discard(stamp_ns)
        return self._rows[stamp_ns]

    def is_complete(self, stamp_ns: int) -> bool:
        return stamp_ns in self._whole or not np.isnan(self._rows[stamp_ns]).any()

    def overlaps(self, stamp_ns: int, columns: np.ndarray) -> bool:
        """Whether the held sample of this stamp already has one of these joints."""
        return not np.isnan(self._rows[stamp_ns][columns]).all()

    def match(self, stamp_ns: int, columns: np.ndarray | None = None) -> int | None:
        """Stamp of the held sample that a part stamped ``stamp_ns`` (joints ``columns``; None: any) completes:
        the nearest within the tolerance that has none of these joints yet (None: the part is a new sample)."""
        if not self._stamps:
            return None
        k = bisect.bisect_left(self._stamps, stamp_ns - self.tolerance_ns)
        best = None
        while k < len(self._stamps) and self._stamps[k] <= stamp_ns + self.tolerance_ns:
            candidate = self._stamps[k]
            free = columns is None or np.isnan(self._rows[candidate][columns]).all()
            if free and (best is None or abs(candidate - stamp_ns) < abs(best - stamp_ns)):
                best = candidate
            k += 1
        return best

    def open(self, stamp_ns: int, columns: np.ndarray | None = None, values: np.ndarray | None = None) -> np.ndarray:
        """Hold a new sample at ``stamp_ns`` (NaN but for ``values`` at ``columns``); its row."""
        complete = columns is not None and columns.size == self.width
        row = np.empty(self.width) if complete else np.full(self.width, np.nan)
        if columns is not None:
            row[columns] = values
        if complete:
            self._whole.add(stamp_ns)
        self._rows[stamp_ns] = row
        bisect.insort(self._stamps, stamp_ns)
        return row

    def fill(self, stamp_ns: int, columns: np.ndarray, values: np.ndarray) -> None:
        self._rows[stamp_ns][columns] = values

    def widen(self, extra: int) -> None:
        """The joint set grew by ``extra`` joints (appended): held samples lack them."""
        self.width += extra
        self._whole.clear()
        for stamp_ns, row in self._rows.items():
            self._rows[stamp_ns] = np.concatenate([row, np.full(extra, np.nan)])

    def reset(self, width: int | None = None) -> None:
        """Drop every held sample (and change the width)."""
        self._stamps.clear()
        self._rows.clear()
        self._whole.clear()
        if width is not None:
            self.width = width

    def complete_run(self) -> list[tuple[int, np.ndarray]]:
        """The held samples, oldest first, up to the first incomplete one (what :meth:`release` would hand on
        if no part came any more), as ``(stamp, row)``; held still."""
        run = []
        for stamp_ns in self._stamps:
            if not self.is_complete(stamp_ns):
                break
            run.append((stamp_ns, self._rows[stamp_ns]))
        return run

    def release(self, upto_ns: int | None = None,
                waits: Callable[[int], bool] | None = None) -> Iterator[tuple[int, np.ndarray, bool]]:
        """Hand on, oldest first, the held samples stamped at or before ``upto_ns`` (all if None), as
        ``(stamp, row, complete)``. An incomplete sample for which ``waits(stamp)`` is true stops the release:
        it, and the samples after it, wait for its other parts. Safe against :meth:`reset` between items."""
        while self._stamps and (upto_ns is None or self._stamps[0] <= upto_ns):
            stamp_ns = self._stamps[0]
            complete = self.is_complete(stamp_ns)
            if not complete and waits is not None and waits(stamp_ns):
                return
            self._stamps.pop(0)
            self._whole.discard(stamp_ns)
            yield stamp_ns, self._rows.pop(stamp_ns), complete
