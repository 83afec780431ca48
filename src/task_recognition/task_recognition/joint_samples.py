"""From recorded JointState / base-pose messages to clean stamped samples, saying what was repaired.

Real recordings are not the tidy streams a simulator writes: JointState is split over several publishers
(legs + torso, arms + head) that share a stamp, a joint is given twice, a message is cut short, one float has a
flipped bit, one base pose is half a metre off. This module turns such messages into samples of a fixed joint
list, one per stamp, and records every repair in a :class:`RepairLog` whose one-line summaries become the
result's ``warnings``. It never invents a value: a sample that cannot be completed or trusted is dropped (and
counted), never filled with a reference value.

* :class:`JointStateAssembler` merges the messages of one stamp by joint name (as ``joint_state_publisher``
  does, on :class:`~task_recognition.stamp_merge.PartialSamples`, the live stream's merge too), within a small
  window of stamps so that a late partial message still finds its sample; a joint given twice with the same
  value is taken once, with different values the stamp is ambiguous and dropped.
* :class:`SpikeFilter` drops isolated samples that no motion of the robot can produce: a step faster than the
  joint's velocity limit (URDF ``velocity``, pinocchio ``model.velocityLimit``) away from *both* neighbours,
  while the neighbours themselves are consistent. A jump that is not isolated (the data change for good) is a
  :class:`~task_recognition.errors.TrajectoryError`: it is not one continuous motion of this robot.

Nothing here imports ROS or rosbags: :mod:`task_recognition.bag` feeds it.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .errors import TrajectoryError
from .stamp_merge import PartialSamples

STAMP_WINDOW = 16  # stamps kept open for late partial messages of the same stamp
LEARN_MESSAGES = 64  # without a given joint list, the joints are the names of the first messages
VELOCITY_MARGIN = 2.0  # a step is impossible beyond this many times the velocity limit
STEP_FLOOR_RAD = 5e-2  # ... plus this absolute change: mocap IK output steps up to 1.2e-2 rad beyond 2× the limit
MAX_SPIKE_RUN = 3  # at most this many consecutive impossible samples are dropped as a spike
MAX_BASE_SPEED_MPS = 5.0  # no humanoid's base moves faster (Talos walks below 1 m/s)
MAX_BASE_RATE_RADPS = 10.0  # nor turns faster
BASE_STEP_FLOOR_M = 1e-2


@dataclass
class RepairLog:
    """What was repaired or dropped in the input, counted by kind; :meth:`warnings` gives one line per kind."""

    source: str = "input"
    counts: "OrderedDict[str, int]" = field(default_factory=OrderedDict)
    first_s: dict[str, float] = field(default_factory=dict)

    def add(self, what: str, t_s: float | None = None, count: int = 1) -> None:
        """Count ``count`` occurrences of ``what`` (a phrase like "samples dropped: ..."), first at ``t_s``."""
        self.counts[what] = self.counts.get(what, 0) + count
        if t_s is not None and what not in self.first_s:
            self.first_s[what] = float(t_s)

    def __bool__(self) -> bool:
        return bool(self.counts)

    def warnings(self, prefix: bool = True) -> list[str]:
        """One line per kind of repair, in order of first occurrence (``prefix``: starting with the source)."""
        lines = []
        for what, count in self.counts.items():
            where = f" (first at t={self.first_s[what]:.3f} s)" if what in self.first_s else ""
            times = f"{count} × " if count > 1 else ""
            lines.append((f"{self.source}: " if prefix else "") + f"{times}{what}{where}")
        return lines

    def main_reason(self) -> str:
        """The most frequent repair, without the source (for a one-line refusal)."""
        if not self.counts:
            return "no message"
        what = max(self.counts, key=self.counts.get)
        return f"{self.counts[what]} × {what}" if self.counts[what] > 1 else what


class JointStateAssembler:
    """Assemble JointState messages into one sample per stamp over a fixed joint list.

    ``joints`` is the list of joints to assemble (None: the names of the first :data:`LEARN_MESSAGES` messages,
    in order of appearance, restricted to ``among`` when given, e.g. the robot's joints). Names outside the list
    are ignored. :meth:`add` returns the samples completed by
    a message, :meth:`flush` the rest at the end; both in stamp order, as ``(stamp [ns], positions (n,))``.
    """

    def __init__(self, joints: Sequence[str] | None, log: RepairLog, t0_ns: int | None = None,
                 window: int = STAMP_WINDOW, among: Sequence[str] | None = None) -> None:
        self.log = log
        self.among = None if among is None else set(among)
        self.ignored: dict[str, None] = {}  # names of the messages outside ``among``
        self.window = window
        self.joints: list[str] | None = list(joints) if joints is not None else None
        self._index: dict[str, int] = {}
        self._learning: list[tuple[int, list[str], np.ndarray]] = []
        self._open = PartialSamples(0)  # exact stamps; +inf in a row: poisoned (dropped when released)
        self._last_emitted: int | None = None
        self.t0_ns = t0_ns
        self.messages = 0
        self.samples = 0
        self.stamps = 0  # stamps closed, kept or dropped
        if self.joints is not None:
            self._set_joints(self.joints)

    def _set_joints(self, joints: list[str]) -> None:
        if len(set(joints)) != len(joints):
            joints = list(dict.fromkeys(joints))
        self.joints = joints
        self._index = {name: k for k, name in enumerate(joints)}
        self._open.reset(len(joints))
    def _t(self, stamp_ns: int) -> float:
        if self.t0_ns is None:
            self.t0_ns = stamp_ns
        return (stamp_ns - self.t0_ns) * 1e-9

    def add(self, stamp_ns: int, names: Sequence[str], positions: Sequence[float]) -> list[tuple[int, np.ndarray]]:
        self.messages += 1
        names = [str(n) for n in names]
        values = np.asarray(positions, dtype=float).reshape(-1)
        if self.joints is None:
            self._learning.append((int(stamp_ns), names, values))
            if len(self._learning) < LEARN_MESSAGES:
                return []
            return self._learn()
        return self._add(int(stamp_ns), names, values)

    def _learn(self) -> list[tuple[int, np.ndarray]]:
        learning, self._learning = self._learning, []
        seen: dict[str, None] = {}
        for _, names, values in learning:
            if len(names) == values.size:
                seen.update(dict.fromkeys(n for n in names if self.among is None or n in self.among))
                self.ignored.update(dict.fromkeys(n for n in names if self.among is not None and n not in self.among))
        if not seen:
            first = [n for _, names, _ in learning[:1] for n in names][:3]
            msg = f"{self.log.source}: none of the robot's joints are in the JointState messages (first names: {first})"
            raise TrajectoryError(msg)
        self._set_joints(list(seen))
        out = []
        for stamp_ns, names, values in learning:
            out += self._add(stamp_ns, names, values)
        return out

    def _add(self, stamp_ns: int, names: list[str], values: np.ndarray) -> list[tuple[int, np.ndarray]]:
        t_s = self._t(stamp_ns)
        if len(names) != values.size:
            self.log.add("JointState messages dropped: names and positions of different lengths", t_s)
            return []
        if self._last_emitted is not None and stamp_ns <= self._last_emitted and stamp_ns not in self._open:
            if stamp_ns == self._last_emitted:
                self.log.add("JointState messages ignored: their stamp's sample was already complete", t_s)
            else:
                self.log.add(f"JointState messages dropped: stamp older than the {self.window} open samples", t_s)
            return []
        row = self._open.row(stamp_ns) if stamp_ns in self._open else self._open.open(stamp_ns)
        for name, value in zip(names, values):
            k = self._index.get(name)
            if k is None:
                continue
            if not np.isfinite(value):
                self.log.add(f"samples dropped: non-finite position of joint {name!r}", t_s)
                row[:] = np.inf
            elif np.isinf(row[k]):
                continue  # already poisoned
            elif np.isnan(row[k]):
                row[k] = value
            elif row[k] != value:
                self.log.add(f"samples dropped: joint {name!r} given twice with different positions", t_s)
                row[:] = np.inf  # poisoned: dropped when it leaves the window
            else:
                self.log.add(f"duplicate positions of joint {name!r} taken once", t_s)
        return self._emit(final=False)

    def _emit(self, final: bool) -> list[tuple[int, np.ndarray]]:
        out = []
        # an incomplete sample waits (and the samples after it) while it is in the window
        waits = None if final else (lambda _: len(self._open) <= self.window)
        for stamp_ns, row, complete in self._open.release(waits=waits):
            self._last_emitted = stamp_ns
            self.stamps += 1
            if np.isinf(row).all():
                continue
            if not complete:
                missing = [self.joints[k] for k in np.flatnonzero(np.isnan(row))]
                shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
                self.log.add(f"samples dropped: no position of {shown}", self._t(stamp_ns))
                continue
            self.samples += 1
            out.append((stamp_ns, row))
        return out

    def flush(self) -> list[tuple[int, np.ndarray]]:
        """The samples still open at the end of the recording (incomplete ones are dropped and counted)."""
        out = self._learn() if self.joints is None and self._learning else []
        if self.joints is None:
            return out  # no message at all
        return out + self._emit(final=True)


def joint_step_check(limits: np.ndarray, names: Sequence[str]) -> Callable[[np.ndarray, np.ndarray, float], str]:
    """A step check for joint positions: '' if ``a → b`` in ``dt`` s is possible, else what is impossible."""
    limits = np.asarray(limits, dtype=float)
    finite = np.isfinite(limits) & (limits > 0.0)

    def check(a: np.ndarray, b: np.ndarray, dt: float) -> str:
        allowed = np.where(finite, VELOCITY_MARGIN * limits * dt, np.inf) + STEP_FLOOR_RAD
        excess = np.abs(b - a) / allowed
        k = int(np.argmax(excess))
        if excess[k] <= 1.0:
            return ""
        return (f"joint {names[k]!r} moved {abs(b[k] - a[k]):.3g} rad in {dt * 1e3:.3g} ms "
                f"(velocity limit {limits[k]:g} rad/s)")

    return check


def base_step_check(a: np.ndarray, b: np.ndarray, dt: float) -> str:
    """Step check of base placements ``[x, y, z, qx, qy, qz, qw]``: '' if possible, else what is impossible."""
    distance = float(np.linalg.norm(b[:3] - a[:3]))
    if distance > MAX_BASE_SPEED_MPS * dt + BASE_STEP_FLOOR_M:
        return f"base moved {distance:.3g} m in {dt * 1e3:.3g} ms (more than {MAX_BASE_SPEED_MPS:g} m/s)"
    qa, qb = a[3:] / np.linalg.norm(a[3:]), b[3:] / np.linalg.norm(b[3:])
    angle = 2.0 * float(np.arccos(min(1.0, abs(float(qa @ qb)))))
    if angle > MAX_BASE_RATE_RADPS * dt + BASE_STEP_FLOOR_M:
        return f"base turned {angle:.3g} rad in {dt * 1e3:.3g} ms (more than {MAX_BASE_RATE_RADPS:g} rad/s)"
    return ""


def finite_pose(pose: np.ndarray) -> bool:
    """Whether a base placement has finite values and a usable quaternion."""
    return bool(np.all(np.isfinite(pose)) and np.linalg.norm(pose[3:]) > 1e-6)


class SpikeFilter:
    """Drop isolated impossible samples of a stamped stream (see the module docstring); one sample of delay.

    ``check(a, b, dt)`` says why the step from ``a`` to ``b`` in ``dt`` s is impossible ('' when possible).
    :meth:`add` returns the samples accepted so far; a jump that lasts more than :data:`MAX_SPIKE_RUN` samples
    raises a :class:`TrajectoryError`. ``what`` names the stream in the log ("joint samples", "base poses").
    """

    def __init__(self, check: Callable[[np.ndarray, np.ndarray, float], str], log: RepairLog, what: str,
                 source: str, t0_ns: int | None = None) -> None:
        self.check = check
        self.log = log
        self.what = what
        self.source = source
        self.t0_ns = t0_ns
        self._good: tuple[int, np.ndarray] | None = None  # last accepted sample
        self._suspects: list[tuple[int, np.ndarray, str]] = []
        self._first: list[tuple[int, np.ndarray]] = []  # the first samples, until two agree

    def _t(self, stamp_ns: int) -> float:
        if self.t0_ns is None:
            self.t0_ns = stamp_ns
        return (stamp_ns - self.t0_ns) * 1e-9

    def add(self, stamp_ns: int, value: np.ndarray) -> list[tuple[int, np.ndarray]]:
        if self._good is None:
            return self._start(stamp_ns, value)
        t_good, good = self._good
        reason = self.check(good, value, (stamp_ns - t_good) * 1e-9)
        if not reason:
            if self._suspects:
                self.log.add(f"{self.what} dropped: {self._suspects[0][2]}, back in the next samples",
                             self._t(self._suspects[0][0]), count=len(self._suspects))
                self._suspects = []
            self._good = (stamp_ns, value)
            return [(stamp_ns, value)]
        self._suspects.append((stamp_ns, value, reason))
        if len(self._suspects) > MAX_SPIKE_RUN:
            t_s = self._t(self._suspects[0][0])
            msg = f"{self.source}: {self.suspects_reason()} at t={t_s:.3f} s and stays there: not one continuous motion"
            raise TrajectoryError(msg)
        return []

    def suspects_reason(self) -> str:
        return self._suspects[0][2] if self._suspects else ""

    def _start(self, stamp_ns: int, value: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Before any sample is trusted: accept once two consecutive samples agree; drop earlier ones."""
        self._first.append((stamp_ns, value))
        if len(self._first) < 2:
            return []
        (ta, a), (tb, b) = self._first[-2], self._first[-1]
        if self.check(a, b, (tb - ta) * 1e-9):
            if len(self._first) > MAX_SPIKE_RUN + 1:
                msg = f"{self.source}: {self.check(a, b, (tb - ta) * 1e-9)} at t={self._t(ta):.3f} s, again and again"
                raise TrajectoryError(msg)
            return []
        dropped = self._first[:-2]
        if dropped:
            self.log.add(f"{self.what} dropped: impossible step to the next sample at the start",
                         self._t(dropped[0][0]), count=len(dropped))
        self._first = []
        self._good = (tb, b)
        return [(ta, a), (tb, b)]

    def flush(self) -> list[tuple[int, np.ndarray]]:
        """At the end: samples still waiting for a second sample are accepted, trailing suspects dropped."""
        out = []
        if self._good is None and self._first:
            out = [self._first[-1]] if len(self._first) == 1 else []
            if len(self._first) > 1:
                self.log.add(f"{self.what} dropped: no two consecutive samples agree", self._t(self._first[0][0]),
                             count=len(self._first))
            self._first = []
        if self._suspects:
            self.log.add(f"{self.what} dropped: {self._suspects[0][2]} at the end",
                         self._t(self._suspects[0][0]), count=len(self._suspects))
            self._suspects = []
        return out
