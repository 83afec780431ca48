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

What the mask throws away still tells sets apart: *which side* of its bound each joint is held on. A bound can
only hold a joint back, never drive it. In the optimality condition of a controller with bounds (a QP, pink:
min Σ cᵢ‖Jᵢ Δq + αᵢ eᵢ‖² + δ‖Δq‖² with Δq ≤ u; a regularised least squares; a stack that locks a joint the solve
would push across), q̇ = Jᵀy − Σⱼ μⱼ sⱼ eⱼ with μⱼ ≥ 0, sⱼ the bound's side (+1 an upper bound, −1 a lower
one, :attr:`.bounds.JointBounds.side`): the tasks' part Jᵀy of the motion would take joint j past its bound,
and the bound takes it back. So a set S explains a motion with bounds only if q̇ lies in that cone at every
sample, the *held residual*

    H(S) = ∫ min over y, μ ≥ 0 of ‖q̇ − D c − J_Sᵀ y + Σⱼ μⱼ sⱼ eⱼ‖² dt

(unmasked q̇ and Jacobians; D c the regularisation as fitted on the masked motion; a bound without a side —
a chatter's — frees its coordinate) is at its floor ε (:class:`BoundSides`). The mask alone is the same with μ
of either sign: H(S) ≥ ∫‖P q̇‖² dt. A set whose tasks would leave a bound on their own — pull the joint back
inside, where the motion shows it held — does not explain why it stays there (pink+limits, seed 0, motion 019:
four sets explain the masked motion to round-off; the true one alone is held, H = 3·10⁻²¹ of the motion, the
others leave 0.3–2.3 times the motion). So where several sets explain the masked motion, those held at their
floor are the explanations, when there is any, and the others are dropped; when none is, the sets are searched
for by selection on H itself (:func:`held_selection`). The sides are read on exact data only: the smoothing of
noisy data moves the velocities at a bound (its kinks) by more than the noise floor allows for.

The cone is the optimality condition of a controller whose bounds are constraints of one optimisation (a QP, a
damped least squares). A strict hierarchy with levels in conflict does not satisfy it: sot_sim's stack that locks
the joints its solve would push across (``JointLimitMode.LOCK``) leaves its true set with H at 0.7 of the motion
(seed 1, motion 008). The sides are therefore consulted only where the masked motion does not decide — where
sets other than the answer and its supersets explain it — and never overrule a set that explains it alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from ..motion import Motion
from ..pool import TaskPool
from .bounds import JointBounds
from .candidates import Candidates
from .gaze_point import refine_gaze_point_on_axis
from .kinematics import PoolKinematics
from .problem import SelectionProblem
from .regularisation import RegularisationColumns
from .robust import fixed_point, forward
from .row_space import RANK_TOLERANCE
from .separation import covers


@dataclass(frozen=True)
class BoundSides:
    """The motion at the selection's samples as recorded (not masked), with the sides of its bounds: what the held
    residual H(S) of the module docstring needs."""

    velocities: np.ndarray  # (T, nv)
    weights: np.ndarray  # (T,)
    kin: PoolKinematics  # the pool's Jacobians, not masked
    side: np.ndarray  # (T, nv) :attr:`.bounds.JointBounds.side`
    free: np.ndarray  # (T, nv) bool: at a bound without a side (the coordinate is left to the bound)
    regressors: np.ndarray | None = None  # (T, nv, m) the regularisation's columns, not masked

    @classmethod
    def at_samples(cls, motion: Motion, bounds: JointBounds, step: int, weights: np.ndarray, kin: PoolKinematics,
                   regularisation: RegularisationColumns | None) -> "BoundSides":
        """The evidence at every ``step``-th sample of ``motion`` (as recorded), with those samples' integration
        ``weights``, the pool's unmasked kinematics ``kin`` there and the regularisation of the whole motion."""
        side = bounds.side[::step]
        return cls(motion.velocities[::step], weights, kin, side, bounds.active[::step] & (side == 0),
                   None if regularisation is None else regularisation.columns[::step])

    def held_residual(self, candidates: Candidates, names: list[str], coefficients: np.ndarray) -> float:
        """H(S) of the set ``names`` (the gazed points of ``candidates``), with the regularisation's fitted
        ``coefficients`` (m,): one non-negative least squares in the bounds' multipliers per sample."""
        keep = ~self.free
        motion = self.velocities if self.regressors is None else self.velocities - self.regressors @ coefficients
        jacobians = [self.kin.support] + [self.kin.gaze_jacobian(n, candidates.gaze_points[n]) if n in candidates.gaze_points
                                          else self.kin.jacobians[n] for n in names]
        rows = np.concatenate(jacobians, axis=1) * keep[:, None, :]  # (T, r, nv)
        _, values, vt = np.linalg.svd(rows, full_matrices=False)
        rank = values**2 > RANK_TOLERANCE * np.sum(values**2, axis=1, keepdims=True)  # as a RowSpace keeps directions
        basis = vt * rank[:, :, None]  # (T, r, nv): an orthonormal basis of the rows
        eye = np.eye(motion.shape[1])
        total = 0.0
        for t in range(motion.shape[0]):
            projector = eye - basis[t].T @ basis[t]  # onto the null space of the rows (and of the sideless bounds)
            residual = projector @ (motion[t] * keep[t])
            held = np.flatnonzero(self.side[t] * keep[t])
            if held.size:  # q̇ + Σ μⱼ sⱼ P eⱼ, μ ≥ 0: nnls of −P eⱼ sⱼ against P q̇
                _, norm = nnls(-projector[:, held] * self.side[t, held], residual)
                total += self.weights[t] * norm**2
            else:
                total += self.weights[t] * float(residual @ residual)
        return float(total)

    def holds(self, problem: SelectionProblem, candidates: Candidates, names: list[str]) -> bool:
        """Whether the set ``names`` explains the motion of ``problem`` with its bounds holding the joints back:
        H(S) at the set's noise floor ε."""
        space = problem.space_of(candidates, names)
        return self.held_residual(candidates, names, space.coefficients()) <= problem.noise.epsilon(space)

    def held(self, problem: SelectionProblem, candidates: Candidates, names: list[str]) -> Candidates | None:
        """The candidates with which the bounds hold the set ``names`` (:meth:`holds`), or None: those given,
        else, for a set with gaze tasks, with their points refined from the last optical axis too
        (:func:`.gaze_point.refine_gaze_point_on_axis`: where bounds hide most of the motion the selection's
        points can explain the masked motion to its floor far from the true point, not why the joints are held)."""
        if self.holds(problem, candidates, names):
            return candidates
        refined = _on_axis(problem, candidates, names)
        return refined if refined is not candidates and self.holds(problem, refined, names) else None


def alternative_sets(
    problem: SelectionProblem, pool: TaskPool, candidates: Candidates, chosen: list[str], sides: BoundSides | None = None
) -> tuple[list[str], Candidates, list[list[str]]]:
    """The set to report, its candidates, and the alternative sets (sorted names, in the order found) that
    explain the motion as well (see the module docstring); with the bounds' ``sides``, only the sets they hold
    count, if any does. ``chosen`` must explain the motion of ``problem`` to its noise floor; the set returned
    does too."""
    found = [(list(chosen), candidates)]
    for name in chosen:
        alt_candidates, alt = forward(problem, _without(candidates, name), [n for n in chosen if n != name])
        space = problem.space_of(alt_candidates, alt)
        if not alt or space.residual_norm() > problem.noise.epsilon(space):
            continue  # the motion needs ``name`` (the common case: pruning, which costs more, only when it does not)
        alt, alt_candidates = fixed_point(problem, pool, alt_candidates, alt)
        space = problem.space_of(alt_candidates, alt)
        if alt and set(alt) not in [set(names) for names, _ in found] and space.residual_norm() <= problem.noise.epsilon(space):
            found.append((alt, alt_candidates))
    decides = all(covers(pool, names, chosen) for names, _ in found)  # the masked motion alone decides
    if sides is not None and not decides:  # it does not: the sides do (module docstring)
        held = [(names, sides.held(problem, found_candidates, names)) for names, found_candidates in found]
        found = [(names, held_candidates) for names, held_candidates in held if held_candidates is not None] or (
            _held_sets(problem, pool, candidates, sides) or found)
    best, best_candidates = min(found, key=lambda entry: entry[1].dims(entry[0]))  # the first among equals
    if best is not chosen:
        best_candidates = _merged(candidates, best_candidates)
    others = [sorted(names) for names, _ in found if names is not best and not covers(pool, names, best)]
    return best, best_candidates, others


def _held_sets(problem: SelectionProblem, pool: TaskPool, candidates: Candidates, sides: BoundSides) -> list[tuple[list[str], Candidates]]:
    """The sets that the bounds hold, found by selection on the held residual H (:func:`held_selection`): from
    the whole pool, then without each task of the set found (as :func:`alternative_sets` searches); [] if none."""
    first = held_selection(problem, pool, candidates, sides)
    if first is None:
        return []
    found = [first]
    for name in first:
        alt = held_selection(problem, pool, _without(candidates, name), sides)
        if alt is not None and set(alt) not in [set(names) for names in found]:
            found.append(alt)
    out = []
    for names in found:  # the gazed points refined for the set, where the bounds still hold it so
        refined = _on_axis(problem, candidates, names)
        out.append((names, refined if refined is not candidates and sides.holds(problem, refined, names) else candidates))
    return out


def _on_axis(problem: SelectionProblem, candidates: Candidates, names: list[str]) -> Candidates:
    """``candidates`` with the point of each gaze task of ``names`` refined for the set, from the last optical axis
    too (:func:`.gaze_point.refine_gaze_point_on_axis`); the same object if none is."""
    refined = candidates
    for name in [n for n in names if n in candidates.gaze_points]:
        others = problem.space_of(refined, [n for n in names if n != name])
        point = refine_gaze_point_on_axis(problem.kin, name, refined.gaze_points[name], others)
        if point is not None:
            refined = refined.with_gaze_point(name, point, problem.kin, problem.motion)
    return refined


def held_selection(problem: SelectionProblem, pool: TaskPool, candidates: Candidates, sides: BoundSides) -> list[str] | None:
    """Forward selection of the task that lowers the held residual H most, until H is at the floor ε; then every
    task dropped, or replaced by a task it subsumes, while H stays there (the one step leaving the least H first),
    to a fixed point; None if the candidates never reach the floor. Each step lowers the task dimension or the
    residual, so it terminates."""
    def held(names: list[str]) -> tuple[float, float]:  # H and ε of a set
        space = problem.space_of(candidates, names)
        return sides.held_residual(candidates, names, space.coefficients()), problem.noise.epsilon(space)

    chosen: list[str] = []
    residual, floor = held(chosen)
    while residual > floor:
        trials = {n: held(chosen + [n]) for n in candidates if n not in chosen}
        if not trials:
            return None
        best = min(trials, key=lambda n: (trials[n][0], candidates[n].dim))
        chosen.append(best)
        residual, floor = trials[best]
    while True:
        steps = [[n for n in chosen if n != name] for name in chosen]
        steps += [[smaller if n == name else n for n in chosen] for name in chosen for smaller in pool.subsumed_by(name)
                  if smaller in candidates and smaller not in chosen]
        trials = [(held(names), names) for names in steps if names]
        simpler = [(h, names) for (h, eps), names in trials if h <= eps]
        if not simpler:
            return chosen
        chosen = min(simpler, key=lambda entry: entry[0])[1]


def _without(candidates: Candidates, name: str) -> Candidates:
    """The candidates without task ``name``."""
    return Candidates({n: c for n, c in candidates.tasks.items() if n != name},
                      {n: p for n, p in candidates.gaze_points.items() if n != name})


def _merged(candidates: Candidates, alternative: Candidates) -> Candidates:
    """The full candidate set with the gazed points the alternative's selection refined."""
    points = {**candidates.gaze_points, **alternative.gaze_points}
    tasks = {n: alternative.tasks.get(n, c) for n, c in candidates.tasks.items()}
    return Candidates(tasks, points)
