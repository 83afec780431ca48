"""Sequences of stacks (the case the paper excludes): where a task enters or leaves the stack mid-motion.

Within a constant stack, q̇(t) lies in the row space of the stacked Jacobians of the active tasks at *every*
sample (eq. 3). So, for a task i of the set U found on the whole motion, the motion only i explains at sample t,

    e_i(t) = ‖P_{U∖i}(t) q̇(t)‖² − ‖P_U(t) q̇(t)‖²        (eq. 4 for the two sets)

is at the numerical floor wherever i is not in the stack, and not where it is: a task that enters the stack at
τ has e_i ≈ 0 on [0, τ) (before, its rows are not needed to explain the motion), a task that leaves it at τ has
e_i ≈ 0 on [τ, T]. A task that has merely converged is still needed (it holds its value against the motion of
the others), so its e_i stays well above the floor; and where nothing moves any more the motion has ended.

Where a joint is at a position or velocity bound (:mod:`.bounds`), the bound's direction joins the row space
and takes over the part of the motion a task would explain along it: there, a task's e_i at the floor does not
say the task is out of the stack (heavily saturated stretches of a weighted-QP motion look like a stack of
fewer tasks). So a stretch on which a bound is active is never taken as the quiet side of a switch.

A robot at rest shows no stack at all (:func:`rest_samples`: no joint moves by
:data:`~task_recognition.joint_speed.ONSET_FLOOR_RAD` over the whole motion at that speed). A stretch at rest is
a segment of its own, with no task (:func:`rest_boundaries`): at the start (a stack that starts from rest starts
at the motion's onset), between stacks, and at the end when the motion stops at once (a task left, the others
hold still). A motion that comes to rest by converging (every task at its target, the velocity decaying by
e^{-λΔt} a sample) has not changed its stack: its rest is the end of that stack's segment.

The test is made on exact joint data only (no smoothing: the numerical floor is the only noise). On noisy data
(mocap IK, physics) the motion a converged task still explains is buried in the noise of a short tail, so a
switch could not be told from convergence there; such motions are analysed as one stack.
"""

from __future__ import annotations

import numpy as np

from ..joint_speed import ONSET_FLOOR_RAD
from ..motion import Motion
from .candidates import Candidates
from .noise_floor import NUMERICAL_FLOOR
from .problem import SelectionProblem

MIN_SEGMENT_S = 0.2  # [s] a stack must last this long on both sides of a switch to be told apart
ONSET_S = 0.1  # [s] the task's contribution must be significant within this time on the other side of the switch
MERGE_S = 0.05  # [s] switches of several tasks closer than this are one switch
STOP_RATIO = 1e3  # a motion stops at once when its last moving speed is this many times the rest speed (a decay
# crosses the rest speed by e^{λΔt} a sample)


def switch_indices(problem: SelectionProblem, candidates: Candidates, chosen: list[str],
                   bounded: np.ndarray | None = None) -> list[int]:
    """Sample indices s (velocity samples of ``problem.motion``) at which the stack changes: the first sample
    of each new stack, sorted; empty when the motion is one stack (or the data are not exact).

    ``problem`` must carry no global regressors (its per-sample residuals are then local, as eq. 3 is);
    ``bounded`` (T, nv) marks the coordinates at a bound (see the module docstring); the systematic velocity
    errors of its noise floor bound the residual where a task that ``chosen`` lacks is looked for
    (:func:`_unexplained_switches`).
    """
    motion = problem.motion
    if motion.smoothed or not chosen:
        return []
    free = np.ones(motion.n_samples, dtype=bool) if bounded is None else ~bounded.any(axis=1)
    weights, times = problem.weights, motion.times_s
    moving = weights * np.sum(motion.velocities**2, axis=1)  # (T,) w_t ‖q̇_t‖²
    rest = rest_samples(motion)
    contributions = problem.sample_contributions(candidates, chosen)
    found: list[int] = []
    for name in chosen:
        excess = weights * np.maximum(contributions[name], 0.0)
        for s, before_quiet in ((_entry(excess, moving), True), (_exit(excess, moving), False)):
            if s is not None and (free[:s] if before_quiet else free[s:]).all() and _is_switch(excess, moving, rest, times, s, before_quiet):
                found.append(s)
    found += _unexplained_switches(problem, candidates, chosen, moving, rest, free)
    return _merged(sorted(found), times)


def _unexplained_switches(problem: SelectionProblem, candidates: Candidates, chosen: list[str], moving: np.ndarray,
                          rest: np.ndarray, free: np.ndarray) -> list[int]:
    """Where a task that ``chosen`` lacks enters or leaves: the residual motion r_t = w_t ‖P_U(t) q̇(t)‖² of the
    set U found on the whole motion is at the numerical floor on one side of s and, on the other, is significant
    within :data:`ONSET_S` and above that side's own floor — its numerical floor and the systematic velocity
    errors outside U's rows there. A task entering late, when the motion has nearly converged, can explain less
    than the floor of the whole motion (whose errors are those of its fast start): on the whole motion the set
    without it looks explained; on its own stretch it is not. (A posture task's pull is not taken for one: it
    grows from zero with the distance to its reference, above the floor within milliseconds of the onset, so
    no stretch of :data:`MIN_SEGMENT_S` before it is quiet.)"""
    residual, outside = problem.sample_residuals(candidates, chosen)
    residual, errors = np.maximum(residual, 0.0), np.sum(np.maximum(outside, 0.0), axis=0)  # (T,) each
    times, found = problem.motion.times_s, []
    for s, before_quiet in ((_entry(residual, moving), True), (_exit(residual, moving), False)):
        if s is None or not (free[:s] if before_quiet else free[s:]).all():
            continue
        other = slice(s, None) if before_quiet else slice(0, s)
        floor = float(errors[other].sum()) + NUMERICAL_FLOOR * float(moving[other].sum())
        if float(residual[other].sum()) > floor and _is_switch(residual, moving, rest, times, s, before_quiet):
            found.append(s)
    return found


def rest_speed(motion: Motion) -> float:
    """[rad/s] the speed at or below which a joint is at rest: it would move less than
    :data:`~task_recognition.joint_speed.ONSET_FLOOR_RAD` (the floor of noise-free data) over the whole motion."""
    return ONSET_FLOOR_RAD / max(motion.duration_s, 1e-12)


def rest_samples(motion: Motion) -> np.ndarray:
    """(T,) the velocity samples of exact ``motion`` at which every coordinate is at rest (:func:`rest_speed`);
    none for smoothed data (its velocities are noise where nothing moves)."""
    if motion.smoothed:
        return np.zeros(motion.n_samples, dtype=bool)
    return np.max(np.abs(motion.velocities), axis=1, initial=0.0) <= rest_speed(motion)


def rest_boundaries(motion: Motion) -> list[int]:
    """Sample indices at which a stretch at rest of at least :data:`MIN_SEGMENT_S` begins or ends, each the
    first sample of a new segment (see the module docstring): the onset after a rest (the first sample that
    moves, followed by :data:`MIN_SEGMENT_S` of motion), and the start of a rest that follows motion when the
    motion stopped at once (:data:`STOP_RATIO`). Empty for smoothed data."""
    rest = rest_samples(motion)
    if not rest.any():
        return []
    times, speed = motion.times_s, np.max(np.abs(motion.velocities), axis=1)
    end_s = float(times[-1] + motion.weights_s[-1])
    edges = np.flatnonzero(np.diff(np.concatenate([[0], rest.astype(np.int8), [0]])))  # run starts, run ends
    found = []
    for a, b in zip(edges[::2], edges[1::2]):  # rest on [a, b)
        if (float(times[b]) if b < rest.size else end_s) - float(times[a]) < MIN_SEGMENT_S:
            continue
        if a > 0 and speed[a - 1] >= STOP_RATIO * rest_speed(motion):
            found.append(int(a))
        if b < rest.size and end_s - float(times[b]) >= MIN_SEGMENT_S:
            found.append(int(b))
    return found


def _quiet(excess: np.ndarray, scale: np.ndarray) -> np.ndarray | bool:
    """Whether the motion a task alone explains is at the numerical floor (elementwise on cumulated sums)."""
    return excess <= NUMERICAL_FLOOR * scale


def _entry(excess: np.ndarray, moving: np.ndarray) -> int | None:
    """First sample from which the task is needed, if it is not needed on a first stretch of the motion.

    The stretch is found on cumulated sums (robust to single samples at round-off), which reach the floor only
    some samples after a contribution that is small beside the motion before it begins; the switch is then the
    first sample of the run of samples, ending there, whose own contribution is above the floor."""
    quiet = _quiet(np.cumsum(excess), np.cumsum(moving))  # (T,) [0, k] needs no task i
    if not quiet[0] or quiet.all():
        return None
    s = int(np.argmin(quiet))
    while s > 1 and not _quiet(excess[s - 1], moving[s - 1]):
        s -= 1
    return s


def _exit(excess: np.ndarray, moving: np.ndarray) -> int | None:
    """First sample of the last stretch on which the task is not needed, if there is one (as :func:`_entry`,
    from the end: the switch is the first sample after the run of samples above the floor that ends there)."""
    quiet = _quiet(np.cumsum(excess[::-1])[::-1], np.cumsum(moving[::-1])[::-1])  # (T,) [k, T) needs no task i
    if not quiet[-1] or quiet.all():
        return None
    s = int(np.argmax(quiet))
    while s < excess.size - 1 and not _quiet(excess[s], moving[s]):
        s += 1
    return s


def _is_switch(excess: np.ndarray, moving: np.ndarray, rest: np.ndarray, times: np.ndarray, s: int,
               before_quiet: bool) -> bool:
    """Both sides last :data:`MIN_SEGMENT_S`; the quiet side moves (``rest``: a motion that has come to rest
    has ended, no task left it, and a robot at rest before it moves shows no stack at all — its stretches at
    rest are :func:`rest_boundaries`'); and the task's contribution is significant within :data:`ONSET_S` on the
    other side (a sharp change, not a slow fade)."""
    if s <= 0 or times[s] - times[0] < MIN_SEGMENT_S or times[-1] - times[s] < MIN_SEGMENT_S:
        return False
    if (rest[:s] if before_quiet else rest[s:]).all():
        return False
    if before_quiet:
        near = (times >= times[s]) & (times < times[s] + ONSET_S)
    else:
        near = (times < times[s]) & (times >= times[s] - ONSET_S)
    return not _quiet(float(excess[near].sum()), float(moving[near].sum()))


def _merged(indices: list[int], times: np.ndarray) -> list[int]:
    """One switch per cluster of indices closer than :data:`MERGE_S` (the earliest)."""
    out: list[int] = []
    for s in indices:
        if not out or times[s] - times[out[-1]] > MERGE_S:
            out.append(s)
    return out
