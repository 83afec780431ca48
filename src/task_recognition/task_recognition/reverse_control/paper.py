"""The ``paper`` selection: Alg. 1 as published.

At each iteration fit every remaining task on its coupling-compensated task-space motion (eq. 9), select the
argmin of the normalised residue (eq. 8), project (eq. 4), stop when ∫‖P q̇‖² dt ≤ ε. A task whose own
task-space motion is nearly zero gets the score 1 (its fit explains nothing), see :func:`fit_behaviour`.
"""

from __future__ import annotations

import numpy as np

from .behaviour import BehaviourFit, fit_behaviour
from .candidates import Candidates
from .problem import SelectionProblem
from .row_space import RowSpace


def select_paper(problem: SelectionProblem, candidates: Candidates) -> list[str]:
    """Alg. 1: argmin of the normalised residue on the coupling-compensated motion (eq. 9)."""
    chosen: list[str] = []
    fits: dict[str, BehaviourFit] = {}
    space = problem.base
    while space.residual_norm() > problem.noise.epsilon(space) and len(chosen) < len(candidates):
        trial = {n: compensated_fit(problem, candidates, chosen, fits, n, space) for n in candidates if n not in chosen}
        best = min(trial, key=lambda n: trial[n].score)
        chosen.append(best)
        fits[best] = trial[best]
        space = space.added(candidates[best].jacobian)  # eq. (4)
    return chosen


def paper_fits(problem: SelectionProblem, candidates: Candidates, chosen: list[str]) -> dict[str, BehaviourFit]:
    """The fits Alg. 1 made of each selected task, on the coupling-compensated motion (eq. 9)."""
    fits: dict[str, BehaviourFit] = {}
    for k, name in enumerate(chosen):
        fits[name] = compensated_fit(problem, candidates, chosen[:k], fits, name, problem.space_of(candidates, chosen[:k]))
    return fits


def compensated_fit(
    problem: SelectionProblem,
    candidates: Candidates,
    chosen: list[str],
    fits: dict[str, BehaviourFit],
    name: str,
    space: RowSpace,
) -> BehaviourFit:
    """Fit of task ``name`` on ê̇ = J_i P^A q̇ + J_i J_A⁺ ê̇_A (eq. 9), ê̇_A the fitted velocities of ``chosen``
    and ``space`` the row space of ``chosen``."""
    motion = problem.motion
    cand = candidates[name]
    motion_part = space.residual  # P^A q̇ (eq. 4)
    if chosen:
        support = problem.kin.support
        jac_a = np.concatenate([support] + [candidates[n].jacobian for n in chosen], axis=1)
        edot_a = np.concatenate([np.zeros((motion.n_samples, support.shape[1]))] + [fits[n].fitted for n in chosen], axis=1)
        motion_part = motion_part + np.einsum("tnm,tm->tn", np.linalg.pinv(jac_a, rcond=1e-10), edot_a)
    edot = np.einsum("tkn,tn->tk", cand.jacobian, motion_part)
    return fit_behaviour(edot, motion.times_s, motion.weights_s, cand.eta)
