"""The report of an analysis: fits, targets and residuals of the selected tasks on every sample."""

from __future__ import annotations

import numpy as np

from ..motion import Motion
from ..pool import TaskPool
from ..results import CandidateFit, DetectedTask, Method, RecognitionResult
from ..tasks import GazeTarget, GazeTask
from .behaviour import BehaviourFit, fit_behaviour
from .candidates import Candidate, Candidates
from .noise_floor import NUMERICAL_FLOOR, ROUND_OFF_FLOOR
from .paper import paper_fits
from .problem import SelectionProblem
from .regularisation import describe
from .factorisation import StackFit
from .row_space import regularised_residual


def report(
    method: Method,
    pool: TaskPool,
    problem: SelectionProblem,
    candidates: Candidates,
    chosen: list[str],
    selection: SelectionProblem,
    selection_candidates: Candidates | None = None,
) -> RecognitionResult:
    """The :class:`RecognitionResult` of the tasks ``chosen`` (in selection order), on the samples of ``problem``.

    Gains and targets come from each task's fit (eq. 8) on its own task-space motion (``robust``) or on its
    coupling-compensated motion (``paper``, eq. 9); residuals after each prefix of ``chosen`` from eq. (4).
    ``candidates`` holds (at least) the chosen tasks on those samples. The first-iteration fits of the tasks not
    chosen (for plots) are made on the samples the selection saw (``selection``, ``selection_candidates``), only
    when ``selection_candidates`` is given (else those of the chosen tasks alone), in pool order.
    """
    motion = problem.motion
    first_fits = {name: _own_fit(motion, candidates[name]) for name in chosen}
    fits = paper_fits(problem, candidates, chosen) if method is Method.PAPER else first_fits
    stack = problem.stack_fit(candidates, chosen)
    norms = stack.residual_norms
    unique = dict(zip(chosen, stack.unique))
    total = problem.motion_norm
    detected = [
        _detected(pool, problem, candidates, chosen, name, order, fits[name], first_fits[name], unique[name] / total)
        for order, name in enumerate(chosen, start=1)
    ]
    discretisation = problem.noise.errors_beyond_noise(stack.outside, stack.complement_noise)
    epsilon = problem.noise.epsilon_of_noise(stack.complement_noise, discretisation)  # noise and systematic errors
    residual = problem.floor_residual(norms[-1], stack.moments)
    explained = problem.noise.certifies(residual, stack.complement_noise, discretisation)
    warnings = [] if explained or not problem.noise.explains(residual, stack.complement_noise, discretisation) else [
        round_off_warning(residual / total)]
    fits_for_plot = []
    for name in [n for n in candidates if n in chosen] if selection_candidates is None else selection_candidates:
        samples, cand = (motion, candidates[name]) if name in chosen else (selection.motion, selection_candidates[name])
        fit = first_fits[name] if name in chosen else _own_fit(samples, cand)
        fits_for_plot.append(CandidateFit(name, samples.times_s, cand.edot, fit.fitted, fit.score, name in chosen))
    return RecognitionResult(
        method=method,
        tasks=detected,
        motion_norm=problem.motion_norm,
        residual_norms=norms[1:],
        final_residual=norms[-1],
        epsilon=epsilon,
        samples=motion.n_samples,
        duration_s=motion.duration_s,
        first_iteration_fits=fits_for_plot,
        explained=explained,
        warnings=warnings,
        regularisation=_regularisation(problem, stack),
    )


def round_off_warning(share: float) -> str:
    """The warning of a set that reached the selection's numerical floor but leaves more than round-off
    (:meth:`.NoiseFloor.certifies`)."""
    return (f"{100 * share:.2g} % of the motion is left unexplained: below the numerical floor ({100 * NUMERICAL_FLOOR:g} %) "
            f"but above the round-off of exact data ({100 * ROUND_OFF_FLOOR:g} %): model error that the tasks may absorb "
            "(not reported explained)")


def _own_fit(motion: Motion, candidate: Candidate) -> BehaviourFit:
    """Fit of eq. (8) on the candidate's own task-space motion J q̇."""
    return fit_behaviour(candidate.edot, motion.times_s, motion.weights_s, candidate.eta)


def _regularisation(problem: SelectionProblem, stack: StackFit) -> dict | None:
    """The regularisation entry when the posture or the servo lag explains a significant part of the motion (else
    None): the posture's (:func:`.regularisation.describe`), with a ``servo_lag`` entry (the fitted time constant
    of the slowest servo [s], each servo group's, and the share the lag explains, :mod:`.servo_lag`) when the lag is
    significant."""
    reg, coefficients = problem.regularisation, stack.coefficients
    if reg is None:
        return None
    m = coefficients.size
    entry = None
    posture = reg.posture_columns
    if posture >= 2 and np.any(coefficients[1:posture] > 0.0):
        # the posture's reference columns left out (θ and the lag kept)
        contribution = _without(stack, reg.upper, [k for k in range(m) if k == 0 or k >= posture])
        if problem.noise.significant(contribution, 1):
            entry = describe(reg, coefficients, contribution / problem.motion_norm)
    lags = coefficients[m - reg.lags:]
    if reg.lag and np.any(lags > 0.0):
        contribution = _without(stack, reg.upper, list(range(m - reg.lags)))
        if problem.noise.significant(contribution, reg.lags):
            entry = dict(entry or {})
            entry["servo_lag"] = {"time_constant_s": float(np.max(lags)), "share": float(contribution / problem.motion_norm),
                                  "groups": dict(zip(reg.lag_groups, lags.astype(float).tolist()))}
    return entry


def _without(stack: StackFit, upper: np.ndarray, kept: list[int]) -> float:
    """What the regressors not in ``kept`` (indices of the coefficients) explain beyond the others."""
    index = np.array([0] + [1 + k for k in kept])
    without = regularised_residual(stack.moments[np.ix_(index, index)], upper[kept])[0]
    return without - stack.residual_norms[-1]


def _detected(
    pool: TaskPool,
    problem: SelectionProblem,
    candidates: Candidates,
    chosen: list[str],
    name: str,
    order: int,
    fit: BehaviourFit,
    first_fit: BehaviourFit,
    share: float,
) -> DetectedTask:
    """One detected task; a task whose own task-space motion is below the near-zero level keeps its initial value."""
    kin, gaze_points = problem.kin, candidates.gaze_points
    hold = first_fit.energy < candidates[name].eta
    if hold and name not in gaze_points:
        target = kin.tasks[name].target_to_list(kin.initial_values[name])
    else:
        target = _target(problem, candidates, name, fit)
    subsumes = [n for n in pool.subsumed_by(name) if n not in chosen]
    gazed = [float(x) for x in gaze_points[name]] if name in gaze_points else None
    return DetectedTask(name, order, fit.score, None if hold else fit.gain, target, hold, subsumes, gazed, share)


def _target(problem: SelectionProblem, candidates: Candidates, name: str, fit: BehaviourFit) -> list[float]:
    """Fitted target s* = s(0) ⊕ (λ⁻¹ b) as a list (for gaze: the gazed point, image target at the centre)."""
    task = problem.kin.tasks[name]
    if isinstance(task, GazeTask):
        return task.target_to_list(GazeTarget(candidates.gaze_points[name], np.zeros(2)))
    return task.target_to_list(task.retract(problem.kin.initial_values[name], fit.displacement))
