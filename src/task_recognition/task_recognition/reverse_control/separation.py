"""Selection when the motion is not explained to its noise floor: structured model error (physics, real robots).

A robot that tracks its stack through servos, on compliant feet, does not move exactly in the row space of its
active tasks (eq. 3): servo lag, the start-up transient (the reference starts at full speed, the robot from
rest) and the body rocking on its soles leave 0.1–4 % of ∫‖q̇‖² dt outside it. That residual is structured, not
white: spurious tasks (``head``, ``chest``, the orientation rows of ``*_screw``) each absorb a large *share* of
it, so neither the noise floor nor a share test (F, BIC) can tell them from true tasks, and forward selection
ends with every pool task in. What does separate them is size (measured on seed 0 and in
``/work/shared/findings.md``): the weakest true task explains ~10–100× more motion on its own than any spurious
one can still take from the true set's residual.

So, from the forward / pruning answer (which spans nearly every joint direction), a backward path: each step
makes the cheapest simplification of the explanation — drop a task, or replace it by a pool task it subsumes
(``right_screw`` → ``right_grab``, ``head`` → ``gaze``) — with gazed points refined for the new set. Each set S
on the path has a separation

    ρ(S) = min over simplifications of S of their cost ΔR / max(R(S), ε(S))

(R the residual ∫‖P q̇‖² dt, ε the noise floor): how far the weakest piece of the explanation stands above
everything the explanation leaves unexplained (which bounds what any excluded task could still explain). The
selection is the set of largest ρ. A set that holds every pool task or one subsuming it cannot be tested
against any excluded explanation and is not chosen this way (nor accepted at the noise floor: its rows span
all but a few joint directions, see :func:`.robust.select_robust`). The result
is never reported as explained (its residual is above ε), and the separation is reported with it; below
:data:`MIN_SEPARATION` the set is reported as undecided.

Each step needs only the cheapest simplification: the sets whose gazed-point fit could not make them the
cheapest are not fitted (:func:`cheapest_simplification`; the same choice as fitting every set).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from ..pool import TaskPool
from .candidates import Candidates
from .problem import SelectionProblem
from .row_space import RowSpace

MIN_SEPARATION = 3.0  # below this ρ the chosen set is reported as not told apart from model error


@dataclass(frozen=True)
class Separation:
    """The set chosen by separation, with its ρ and the share of the motion it leaves unexplained."""

    names: list[str]
    candidates: Candidates
    ratio: float
    residual_share: float


def refined_space(problem: SelectionProblem, candidates: Candidates, names: list[str]) -> tuple[Candidates, RowSpace]:
    """Row space of ``names`` with the gazed point of each gaze task among them refined for this set."""
    from .robust import space_with  # robust imports this module

    space = problem.space_of(candidates, names)
    for name in names:
        if name in candidates.gaze_points:
            candidates, space = space_with(problem, candidates, names, name)
    return candidates, space


def cheapest_simplification(
    problem: SelectionProblem, pool: TaskPool, candidates: Candidates, names: list[str], residual: float
) -> tuple[float, list[str], Candidates, RowSpace]:
    """The cheapest of the sets one step simpler than ``names`` (one task dropped, or replaced by a pool task it
    subsumes; the first of equal ones in that order): its cost (the residual it adds), task names, candidates
    (gazed points refined for it) and row space.

    Refining a gazed point is a Levenberg–Marquardt fit; a set is spared it when it cannot be the cheapest: the
    camera's six rows in place of its gaze rows hold the gaze rows of any gazed point, so their residual bounds
    the refined set's from below (:func:`_residual_below`); a set whose bound exceeds the cheapest cost found
    by more than :data:`BOUND_MARGIN` of that set's residual costs more, whatever its point. The sets without a
    gaze task first, then the others in the order of their bounds."""
    options = []
    for name in names:
        options.append([n for n in names if n != name])
        options += [[smaller if n == name else n for n in names] for smaller in pool.subsumed_by(name)
                    if smaller not in names and smaller in candidates]
    steps: dict[int, tuple[float, list[str], Candidates, RowSpace]] = {}
    bounds: dict[int, float] = {}
    for k, simpler in enumerate(options):
        below = _residual_below(problem, candidates, simpler)
        if below is None:
            refined, space = refined_space(problem, candidates, simpler)
            steps[k] = (space.residual_norm() - residual, simpler, refined, space)
        else:
            bounds[k] = below
    for k in sorted(bounds, key=bounds.get):
        best = min(steps.values(), key=lambda s: s[0]) if steps else None
        if best is not None and bounds[k] - residual > best[0] + BOUND_MARGIN * best[3].residual_norm():
            break  # and so do the sets after it: their bounds are larger still
        refined, space = refined_space(problem, candidates, options[k])
        steps[k] = (space.residual_norm() - residual, options[k], refined, space)
    return steps[min(steps, key=lambda k: (steps[k][0], k))]


BOUND_MARGIN = 1e-6  # relative: a million times the round-off between a residual and its bound from below


def _residual_below(problem: SelectionProblem, candidates: Candidates, names: list[str]) -> float | None:
    """For a set with gaze tasks: the residual of its other tasks and the camera rows of each gaze task (a lower
    bound of the residual with any gazed point); None for a set without gaze tasks, or when the camera rows are
    not independent of the others at every sample (a rank-revealing step would drop directions the gaze rows
    may keep, and the bound would not hold)."""
    gaze = [n for n in names if n in candidates.gaze_points]
    if not gaze:
        return None
    space = problem.space_of(candidates, [n for n in names if n not in gaze])
    for name in gaze:
        space = space.added_if_independent(problem.kin.camera_jacobians[name])
        if space is None:
            return None
    return space.residual_norm()


def covers(pool: TaskPool, names: list[str], tasks: Iterable[str]) -> bool:
    """Whether every task of ``tasks`` is in ``names`` or subsumed by one of them; with the candidates as
    ``tasks``, whether ``names`` covers the pool (nothing left outside to test with)."""
    covered = set(names).union(*(pool.subsumed_by(n) for n in names)) if names else set()
    return all(n in covered for n in tasks)


def select_by_separation(
    problem: SelectionProblem, pool: TaskPool, candidates: Candidates, chosen: list[str]
) -> Separation:
    """The set of largest separation ρ on the backward path from ``chosen`` (see the module docstring)."""
    start, names = candidates, list(chosen)
    candidates, space = refined_space(problem, candidates, names)
    best: Separation | None = None
    while names:
        residual = space.residual_norm()
        cost, simpler, simpler_candidates, simpler_space = cheapest_simplification(problem, pool, candidates, names, residual)
        ratio = max(cost, 0.0) / max(residual, problem.noise.epsilon(space), 1e-300)
        if not covers(pool, names, candidates) and (best is None or ratio > best.ratio):
            best = Separation(list(names), candidates, ratio, residual / problem.motion_norm)
        names, candidates, space = simpler, simpler_candidates, simpler_space
    if best is None:  # nothing on the path could be tested: keep the forward answer, undecided
        first, space = refined_space(problem, start, list(chosen))
        return Separation(list(chosen), first, 0.0, space.residual_norm() / problem.motion_norm)
    return best
