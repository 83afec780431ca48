"""The ``robust`` selection (default): tasks chosen by the motion they explain, not by how exponential their own
task-space motion looks (side effects look exponential too, and hold tasks move nothing in their own space).

q̇(t) lies in the row space of the stacked Jacobians of the active tasks at every t (eq. 3) — and, for a set of
tasks that is not active, it does not. So: greedy forward selection of the task whose rows remove most of the
residual motion ∫‖P q̇‖² dt (eq. 4 applied incrementally), until the residual reaches the noise floor; then
backward pruning of every task whose removal leaves the residual at the noise floor (a task whose removal would
not change the motion cannot be known from it); then substitution of a task by a pool task it subsumes (e.g.
``right_screw`` → ``right_grab``) when the smaller one explains the motion as well; repeated to a fixed point.
A task's contribution counts only above the noise and the systematic velocity errors of the data that its rows
take (:meth:`.NoiseFloor.errors_taken`).
Whenever a gaze task enters a set, its gazed point is refined for that set (:func:`refine_gaze_point`): every
step takes the :class:`Candidates` it works on and returns the ones it leaves, refined points included.
When that fixed point does not explain the motion to its noise floor (structured model error: servo lag,
compliant feet), the set is chosen by separation instead (:mod:`.separation`) — and so it is when the fixed
point covers the pool (every pool task in it or subsumed by one of it): its rows span all but a few joint
directions, so reaching the floor says nothing of it (stiff servos seed 1 random 035, truth {com, two_feet}: the
six-task covering set at 2·10⁻⁷ of the motion, below the numerical floor).
"""

from __future__ import annotations

import numpy as np

from ..pool import TaskPool
from .candidates import Candidates
from .gaze_point import diverged, refine_gaze_point, refine_gaze_point_on_axis
from .problem import SelectionProblem
from .row_space import RowSpace
from .separation import Separation, covers, refined_space, select_by_separation

# A pruning pass that changes no task but refines a gazed point (while trying a substitution) runs again, up to
# this many times: the refined point is a better start for the next try (min-jerk seed 1 #007: head → gaze)
REFINED_PRUNING_REPEATS = 2


def select_robust(
    problem: SelectionProblem, pool: TaskPool, candidates: Candidates
) -> tuple[list[str], Candidates, Separation | None]:
    """Forward selection by explained motion, then backward pruning and substitution, repeated to a fixed point;
    if that leaves the motion above its noise floor, or covers the pool, the set of largest separation
    (:mod:`.separation`).

    Returns the selected names (in selection order), the candidates with the gazed points refined on the way,
    and the separation (None when the motion is explained to its noise floor).
    """
    chosen, candidates = fixed_point(problem, pool, candidates)
    space = problem.space_of(candidates, chosen)
    at_floor = problem.floor_residual(space.residual_norm(), space.moments) <= problem.noise.epsilon(space)
    if not chosen or (at_floor and not covers(pool, chosen, candidates)):
        return chosen, candidates, None
    separation = select_by_separation(problem, pool, candidates, chosen)
    return separation.names, separation.candidates, separation


def fixed_point(
    problem: SelectionProblem, pool: TaskPool, candidates: Candidates, start: list[str] | None = None
) -> tuple[list[str], Candidates]:
    """Forward selection (from the tasks ``start``, default none), then pruning and substitution, repeated to a
    fixed point (or a cycle)."""
    chosen: list[str] = list(start or [])
    seen: set[frozenset[str]] = set()
    settled: tuple[Candidates, list[str]] | None = None  # what the last pruning step found nothing to do on
    while True:
        candidates, chosen = forward(problem, candidates, chosen)
        if settled is not None and settled[0] is candidates and settled[1] == chosen:
            return chosen, candidates  # forward added nothing: pruning (deterministic) would find nothing again
        changed, repeats = False, 0
        while True:
            before = candidates
            candidates, pruned = prune_once(problem, pool, candidates, chosen)
            if pruned is None:
                if candidates is not before and repeats < REFINED_PRUNING_REPEATS:
                    repeats += 1  # it refined a gazed point without using it: the refined point may allow a step
                    continue
                settled = (before, list(chosen)) if candidates is before else None
                break
            chosen, changed = pruned, True
        if not changed or frozenset(chosen) in seen:  # a fixed point (or a cycle: stop there)
            return chosen, candidates
        seen.add(frozenset(chosen))


def forward(
    problem: SelectionProblem, candidates: Candidates, chosen: list[str], exclude: frozenset[str] = frozenset()
) -> tuple[Candidates, list[str]]:
    """Add, while the motion is not explained (the verdict, :meth:`.NoiseFloor.explained`: on exact data the
    residual above ε; on noisy data also above the verdict's tolerance, below ε's margin), the task whose rows
    explain most of the residual (:func:`_largest_significant`). A set the verdict flags is no place to stop
    while a significant task is left: mocap seed 1, random 006, {gaze} at 1.41x its expected noise, CoM left out.
    But a set so reached was selected to pass the verdict, which then is no independent check: the problem records
    it (``went_on_below_epsilon``) and the result is flagged (mocap seed 2, random 029: {chest, gaze} at 1.93x, then
    right_screw, and {chest, gaze, right_screw} at 1.24x with two_feet, 0.78x its threshold, missing)."""
    noise = problem.noise
    chosen = list(chosen)
    space = problem.space_of(candidates, chosen)
    while not noise.explained(space) and len(chosen) + len(exclude) < len(candidates):
        added = _largest_significant(problem, candidates, chosen, exclude, space)
        if added is None:
            break
        problem.went_on_below_epsilon |= space.residual_norm() <= noise.epsilon(space)
        best, candidates, space = added
        chosen.append(best)
    return candidates, chosen


def _largest_significant(
    problem: SelectionProblem, candidates: Candidates, chosen: list[str], exclude: frozenset[str], space: RowSpace
) -> tuple[str, Candidates, RowSpace] | None:
    """The task not in ``chosen`` (nor ``exclude``) whose rows explain most of ``space``'s residual, with the
    candidates and row space once it is added, if what it explains is significant (above the noise of its
    dimensions, and above the data's systematic errors in its rows); None if it is not.

    On noisy data the next tasks are tried in turn (by explained motion) when the first is not significant: the
    significance test counts the noise of a task's dimensions, so a 3-dimensional task can be significant where a
    6-dimensional one that explains a little more is not. Several small tasks missed together leave a residual
    well above the noise that no single task of the largest explained motion stands out of (mocap, seed 1, random
    012: two_feet, the largest, 1.02x its threshold, short of the 1.09x its systematic errors raise it to;
    right_grab, 1.31x, was never tried, and the selection ended in separation with two of its six tasks). And when
    the set has a gaze task, a task is also tried with the gazed points refined for the set with it. On exact data
    the first one only, with the points held, as before (its threshold is round-off and discretisation error)."""
    noise = problem.noise
    names = [n for n in candidates if n not in chosen and n not in exclude]
    gains = dict(zip(names, space.reductions([candidates[n].jacobian for n in names]).tolist()))
    top = max(gains.values())
    # largest explained motion; among (nearly) equal ones the smaller task (sorted is stable: ties keep pool order)
    ranked = sorted(names, key=lambda n: (round(gains[n] / max(top, 1e-300), 6), -candidates[n].dim), reverse=True)
    refine = problem.motion.smoothed and any(n in candidates.gaze_points for n in chosen)
    for best in ranked if problem.motion.smoothed else ranked[:1]:
        dim = candidates[best].dim
        if noise.significant(gains[best], dim):
            trial_candidates, trial = space_with(problem, candidates, chosen + [best], best)
            if _significant_gain(noise, space, trial, dim):
                return best, trial_candidates, trial
        if refine:
            # a gazed point fitted without the task has taken up part of its motion (head = gaze + CoM): the gain
            # of the set with it is measured with the points refined for that set, as a gaze task's own is
            trial_candidates, trial = refined_space(problem, candidates, chosen + [best])
            if _significant_gain(noise, space, trial, dim):
                return best, trial_candidates, trial
        # else what it explains is the data's systematic error in its rows
    return None


def _significant_gain(noise, space: RowSpace, trial: RowSpace, dim: int) -> bool:
    """Whether the ``dim`` rows that make ``trial`` of ``space`` explain significant motion, above the data's
    systematic errors in them."""
    return noise.significant(space.residual_norm() - trial.residual_norm(), dim, noise.errors_taken(space, trial, dim))


def prune_once(
    problem: SelectionProblem, pool: TaskPool, candidates: Candidates, chosen: list[str]
) -> tuple[Candidates, list[str] | None]:
    """One backward step (None if there is none) and the candidates it leaves: drop a task when the motion it
    alone explains is at the noise level — or, for exact data, when the motion is explained to its floor (numerical
    and discretisation, :mod:`.discretisation`) without it; replace it by a task it subsumes when that loses no significant
    motion, or when the smaller task completed by forward selection explains the motion to the noise floor with
    fewer task dimensions. Every step lowers the total task dimension, so repeated steps terminate. Gazed points
    refined while trying a substitution are kept even when the substitution is not."""
    noise = problem.noise
    exact = not problem.motion.smoothed
    current_space = problem.space_of(candidates, chosen)
    current = current_space.residual_norm()
    explained_now = noise.explained(current_space)
    unique = problem.unique_contributions(candidates, chosen)
    at_floor = exact and current <= noise.epsilon(current_space)  # the same for every name
    floors = problem.floors_without_each(candidates, chosen) if at_floor else None
    for name in reversed(chosen):
        dim = candidates[name].dim
        rest = [n for n in chosen if n != name]
        if not noise.significant(unique[name], dim) or not _above_errors(problem, candidates, chosen, name, unique[name]):
            return candidates, rest
        if at_floor:
            if floors is not None:
                residual, epsilon = floors[name]
            else:
                without = problem.space_of(candidates, rest)
                residual, epsilon = without.residual_norm(), noise.epsilon(without)
            if residual <= epsilon:  # exact data explained to its floor without it
                return candidates, rest
        for smaller in pool.subsumed_by(name):
            if smaller in chosen or smaller not in candidates:
                continue
            swapped = [smaller if n == name else n for n in chosen]
            candidates, space = space_with(problem, candidates, swapped, smaller)
            if not noise.significant_rows(space.residual_norm() - current, space, current_space):
                return candidates, swapped
            # the smaller task may need another one to explain what the bigger one covered (head = gaze + CoM):
            # keep the smaller explanation if it also reaches the noise floor with fewer task dimensions — and, on
            # noisy data, passes the verdict when the current set does: a set at ε's margin but above the noise is
            # missing motion (mocap seed 0, random 031: left_screw -> left_grab at 1.93x the noise, {gaze,
            # right_grab, left_screw} at 0.9x; on exact data the verdict is ε)
            completing, completed = forward(problem, candidates, swapped, exclude=frozenset([name]))
            completing, completed_space = space_with(problem, completing, completed, smaller)
            if (completing.dims(completed) < completing.dims(chosen)
                    and completed_space.residual_norm() <= noise.epsilon(completed_space)
                    and (noise.explained(completed_space) or not explained_now)):
                return completing, completed
            # exact data: the points refined on the way are kept (as before). On noisy data forward refines them for
            # the tasks it adds (_largest_significant), which a completion not taken must not leave behind (mocap
            # seed 0, random 035: right_screw -> right_grab + chest was not taken, but the point refined for it made
            # {gaze, right_screw} 2.4x its noise, and separation)
            if not problem.motion.smoothed:
                candidates = completing
    return candidates, None


def _above_errors(problem: SelectionProblem, candidates: Candidates, chosen: list[str], name: str, unique: float) -> bool:
    """Whether the motion only ``name`` explains in ``chosen`` (``unique``) is more than the systematic velocity
    errors its rows take there (:meth:`NoiseFloor.errors_taken`; the row space without it is built only when
    ``unique`` is within the errors' whole energy)."""
    noise, dim = problem.noise, candidates[name].dim
    if noise.significant(unique, dim, noise.error_bound()):
        return True
    rest = problem.space_of(candidates, [n for n in chosen if n != name])
    return noise.significant(unique, dim, noise.errors_taken(rest, problem.space_of(candidates, chosen), dim))


def space_with(
    problem: SelectionProblem, candidates: Candidates, names: list[str], added: str
) -> tuple[Candidates, RowSpace]:
    """Row space of ``names`` after ``added`` joined them: if ``added`` is a gaze task, with its gazed point
    refined for this set first (the candidates returned carry the refined point when it helps; they are the
    candidates given, unchanged, when the point is not refined or is refined to the same point: a pruning pass is
    repeated only for a changed point, :func:`fixed_point`). The refinement is computed once per set and start
    (:meth:`SelectionProblem.refined_point`)."""
    if added not in candidates.gaze_points:
        return candidates, problem.space_of(candidates, names)
    others = problem.space_of(candidates, [n for n in names if n != added])
    point = problem.refined_point(candidates, names, added,
                                  lambda: _refined_point(problem, candidates, names, others, added))
    if point is not None and not np.array_equal(point, candidates.gaze_points[added]):
        candidates = candidates.with_gaze_point(added, point, problem.kin, problem.motion)
    return candidates, others.added(candidates[added].jacobian)


def _refined_point(
    problem: SelectionProblem, candidates: Candidates, names: list[str], others: RowSpace, added: str
) -> np.ndarray | None:
    """The point gaze task ``added`` is refined to with the rows of ``others`` (the other tasks of ``names``; None:
    its point is kept): from its point, and from its first estimate when it has left it (each fit computed once per
    set and start, :meth:`SelectionProblem.refined_point`: the estimate is the point of the first fit of a set);
    from the optical axis too when the point kept has diverged (:func:`.gaze_point.diverged`)."""
    kin = problem.kin

    def fitted(start: np.ndarray) -> np.ndarray | None:
        return problem.refined_point(
            candidates, names, added, start=start, kind="fit",
            refine=lambda: refine_gaze_point(kin, added, start, others, others.added(kin.gaze_jacobian(added, start))))

    point = fitted(candidates.gaze_points[added])
    first = candidates.estimate(added)
    if first is not None:  # refined in another set, the point may have left the true one: also from the estimate
        best = others.added(candidates[added].jacobian if point is None else kin.gaze_jacobian(added, point))
        other = fitted(first)
        other_space = others.added(kin.gaze_jacobian(added, first if other is None else other))
        if other_space.residual_norm() < best.residual_norm():
            point = first if other is None else other
    kept = candidates.gaze_points[added] if point is None else point
    if diverged(kin, added, kept):  # a walk out along a flat valley, not a fit: from the optical axis too
        restart = refine_gaze_point_on_axis(kin, added, kept, others)
        point = point if restart is None else restart
    return point
