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

The test is made on exact joint data only (no smoothing: the numerical floor is the only noise). On noisy data
(mocap IK, physics) the motion a converged task still explains is buried in the noise of a short tail, so a
switch could not be told from convergence there; such motions are analysed as one stack.
"""

from __future__ import annotations

import numpy as np

from .candidates import Candidates
from .noise_floor import NUMERICAL_FLOOR
from .problem import SelectionProblem

MIN_SEGMENT_S = 0.2  # [s] a stack must last this long on both sides of a switch to be told apart
ONSET_S = 0.1  # [s] the task's contribution must be significant within this time on the other side of the switch
MERGE_S = 0.05  # [s] switches of several tasks closer than this are one switch
AT_REST = 1e-24  # a stretch carrying less of ∫‖q̇‖² dt than this is at rest: velocities 1e-12 of the motion's, round-off


def switch_indices(problem: SelectionProblem, candidates: Candidates, chosen: list[str],
                   bounded: np.ndarray | None = None) -> list[int]:
    """Sample indices s (velocity samples of ``problem.motion``) at which the stack changes: the first sample
    of each new stack, sorted; empty when the motion is one stack (or the data are not exact).

    ``problem`` must carry no global regressors (its per-sample residuals are then local, as eq. 3 is);
    ``bounded`` (T, nv) marks the coordinates at a bound (see the module docstring).
    """
    motion = problem.motion
    if motion.smoothed or not chosen:
        return []
    free = np.ones(motion.n_samples, dtype=bool) if bounded is None else ~bounded.any(axis=1)
    weights, times = problem.weights, motion.times_s
    moving = weights * np.sum(motion.velocities**2, axis=1)  # (T,) w_t ‖q̇_t‖²
    contributions = problem.sample_contributions(candidates, chosen)
    found: list[int] = []
    for name in chosen:
        excess = weights * np.maximum(contributions[name], 0.0)
        for s, before_quiet in ((_entry(excess, moving), True), (_exit(excess, moving), False)):
            if s is not None and (free[:s] if before_quiet else free[s:]).all() and _is_switch(excess, moving, times, s, before_quiet):
                found.append(s)
    return _merged(sorted(found), times)


def _quiet(excess: np.ndarray, scale: np.ndarray) -> np.ndarray | bool:
    """Whether the motion a task alone explains is at the numerical floor (elementwise on cumulated sums)."""
    return excess <= NUMERICAL_FLOOR * scale


def _entry(excess: np.ndarray, moving: np.ndarray) -> int | None:
    """First sample from which the task is needed, if it is not needed on a first stretch of the motion."""
    quiet = _quiet(np.cumsum(excess), np.cumsum(moving))  # (T,) [0, k] needs no task i
    if not quiet[0] or quiet.all():
        return None
    return int(np.argmin(quiet))


def _exit(excess: np.ndarray, moving: np.ndarray) -> int | None:
    """First sample of the last stretch on which the task is not needed, if there is one."""
    quiet = _quiet(np.cumsum(excess[::-1])[::-1], np.cumsum(moving[::-1])[::-1])  # (T,) [k, T) needs no task i
    if not quiet[-1] or quiet.all():
        return None
    return int(np.argmax(quiet))


def _is_switch(excess: np.ndarray, moving: np.ndarray, times: np.ndarray, s: int, before_quiet: bool) -> bool:
    """Both sides last :data:`MIN_SEGMENT_S`; the quiet side moves (a motion that has come to rest has ended, no
    task left it, and a robot at rest before it moves shows no stack at all); and the task's contribution is
    significant within :data:`ONSET_S` on the other side (a sharp change, not a slow fade)."""
    if s <= 0 or times[s] - times[0] < MIN_SEGMENT_S or times[-1] - times[s] < MIN_SEGMENT_S:
        return False
    if float(moving[:s].sum() if before_quiet else moving[s:].sum()) <= AT_REST * float(moving.sum()):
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
