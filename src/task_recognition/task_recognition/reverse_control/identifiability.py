"""Is the set found the only explanation? Alternative task sets when joint bounds hide coordinates.

Forward selection (:mod:`.robust`) is greedy: it takes, at each step, the task that explains most of the
residual, and stops at the noise floor. That the set it ends with is *the* answer rests on the pool's tasks
being told apart by the motion: a different set cannot reach the floor too. Joint bounds break that. A joint at
a bound is removed from the data and from every Jacobian at that sample (:mod:`.bounds`); with half the joints
bounded for most of the motion, the masked rows of two different sets can span the masked motion equally well
(pink+limits, seed 1, motion 048: {chest, com, ...} and {two_feet, ...}, both to round-off; seed 0, 019), and
the greedy order alone decided which one was reported — "explained", and wrong.

:func:`alternative_sets` tests this on motions with bounds: for each selected task, the selection is run again
without it (the pool minus that task; forward from the other selected tasks and, when that reaches the floor,
backward pruning and substitution to a fixed point). A set so found that explains the motion to its noise floor
shows that the motion does not need that task — the task is not identifiable from the masked data (truth, :func:`sot_sim.pink_random.pink_truth`, calls
a task identifiable when the motion changes without it). Such a set is another explanation unless it merely
contains the reported one (each reported task in it, or subsumed by one of its tasks: ``left_screw`` for
``left_grab`` always explains as well). Among the sets that explain the motion, the one reported is the smallest
in task dimensions (the rule of the backward pruning; the first found among equals: the greedy one); the others
are its *alternatives*, whatever their dimension — under the mask, a task's dimension says little about the
motion it can take. The result then says so (``"ambiguous": true`` and the alternative sets in the JSON, a
warning; see :mod:`task_recognition.results`).

Motions without bounds are not tested: there the pool's tasks are told apart by the motion (paper 9/9, random
stacks 200/200, every unbounded controller family at or near 100 % exact), and the test would cost one
selection per selected task.
"""

from __future__ import annotations

from ..pool import TaskPool
from .candidates import Candidates
from .problem import SelectionProblem
from .robust import fixed_point, forward


def alternative_sets(
    problem: SelectionProblem, pool: TaskPool, candidates: Candidates, chosen: list[str]
) -> tuple[list[str], Candidates, list[list[str]]]:
    """The set to report, its candidates, and the alternative sets (sorted names, in the order found) that
    explain the motion as well (see the module docstring). ``chosen`` must explain the motion of ``problem`` to
    its noise floor; the set returned does too, with at most its task dimension."""
    found = [(list(chosen), candidates)]
    for name in chosen:
        others = Candidates({n: c for n, c in candidates.tasks.items() if n != name},
                            {n: p for n, p in candidates.gaze_points.items() if n != name})
        alt_candidates, alt = forward(problem, others, [n for n in chosen if n != name])
        space = problem.space_of(alt_candidates, alt)
        if not alt or space.residual_norm() > problem.noise.epsilon(space):
            continue  # the motion needs ``name`` (the common case: pruning, which costs more, only when it does not)
        alt, alt_candidates = fixed_point(problem, pool, alt_candidates, alt)
        space = problem.space_of(alt_candidates, alt)
        if alt and set(alt) not in [set(names) for names, _ in found] and space.residual_norm() <= problem.noise.epsilon(space):
            found.append((alt, alt_candidates))
    best, best_candidates = min(found, key=lambda entry: entry[1].dims(entry[0]))  # the first among equals
    if best is not chosen:
        best_candidates = _merged(candidates, best_candidates)
    others = [sorted(names) for names, _ in found if names is not best and not _covers(pool, names, best)]
    return best, best_candidates, others


def _covers(pool: TaskPool, names: list[str], reported: list[str]) -> bool:
    """Whether the set ``names`` holds every task of ``reported`` or a task that subsumes it."""
    return all(r in names or any(r in pool.subsumed_by(n) for n in names) for r in reported)


def _merged(candidates: Candidates, alternative: Candidates) -> Candidates:
    """The full candidate set with the gazed points the alternative's selection refined."""
    points = {**candidates.gaze_points, **alternative.gaze_points}
    tasks = {n: alternative.tasks.get(n, c) for n, c in candidates.tasks.items()}
    return Candidates(tasks, points)
