"""``recognize()``: prepare the motion and the pool's kinematics, select the tasks, report them."""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from threadpoolctl import ThreadpoolController

from ..errors import TrajectoryError
from ..motion import Motion, prepare_motion
from ..pool import TaskPool
from ..robot import RobotModel
from ..results import Method, RecognitionResult, SegmentResult, merge_segments
from ..tasks import GazeTask
from ..trajectory import JointTrajectory
from .bounds import JointBounds, bound_warning, joint_bounds, masked_kinematics
from .candidates import Candidates, build_candidates
from .discretisation import VelocityErrors, control_steps, velocity_errors
from .gaze_point import estimate_gaze_point
from .identifiability import BoundSides, alternative_sets
from .kinematics import PoolKinematics, pool_kinematics
from .noise_floor import NoiseFloor
from .paper import select_paper
from .problem import SelectionProblem
from .regularisation import RegularisationColumns, regularisation_columns
from .report import report
from .robust import select_robust
from .separation import MIN_SEPARATION, Separation
from .switches import rest_boundaries, switch_indices
from .transient import catch_up_mask, catch_up_s, catch_up_warning, lagged

SELECTION_SAMPLES = 128  # the selection runs on at most this many evenly spaced samples of noisy data (speed)
SELECTION_SAMPLES_EXACT = 64  # ... and of exact data, where the row-space criterion holds at every sample


@dataclass
class RecognitionOptions:
    """Options of :func:`recognize`.

    Attributes:
        method: ``robust`` (default) or ``paper``.
        epsilon: termination threshold on ∫‖P q̇‖² dt; None estimates it from the data's noise floor.
        skip_ms: ignore the first milliseconds of the motion (the paper skips 100 ms on the real robot).
        candidate_fits: also fit the pool tasks that were not chosen, for the Fig. 7/9 plots
            (``first_iteration_fits``; the chosen tasks' fits are always there): plots only, so off by default.
        catch_up: on a servo-tracked motion (significant servo lag), leave each servoed joint out until it caught
            up with its reference (:mod:`.transient`); off, the whole motion as recorded.
    """

    method: Method = Method.ROBUST
    epsilon: float | None = None
    skip_ms: float = 0.0
    switches: bool = True  # look for stack switches (sequences of stacks) and report one segment per stack
    candidate_fits: bool = False
    catch_up: bool = True


def recognize(trajectory: JointTrajectory, pool: TaskPool, options: RecognitionOptions | None = None) -> RecognitionResult:
    """Recognise the active tasks of ``trajectory`` among ``pool``: prepare → select → report.

    Selection runs on evenly spaced samples (:data:`SELECTION_SAMPLES`), with the Jacobians of every pool task
    there; the report (fits, targets, residuals) on every sample, with the Jacobians of the selected tasks only
    and the gazed points the selection settled on. When the robust selection explained its samples to their
    noise floor but the report on every sample is not explained (model error between the selection's samples:
    servo lag), the selection runs again on every sample: if it does not reach the noise floor there either, the
    set is chosen by separation (and flagged); if it does, with tasks fitted to the motion between the selection
    samples, the first set is kept, flagged as not explained.

    BLAS runs on one thread meanwhile (for the whole process): the matrices are small (at most nv × samples),
    where handing work to a second thread costs more than it saves — on a busy 2-core machine, much more. And the
    process's allocator keeps freed memory for reuse (:func:`_reuse_freed_memory`).
    """
    options = options or RecognitionOptions()
    if options.epsilon is not None and not options.epsilon > 0.0:
        msg = f"epsilon must be > 0, got {options.epsilon}"
        raise TrajectoryError(msg)
    _reuse_freed_memory()
    with _blas().limit(limits=1, user_api="blas"):
        prepared = _prepare(trajectory, pool, options)
        if isinstance(prepared, RecognitionResult):  # at rest, or cut at its stretches at rest
            return prepared
        result = _recognize(trajectory, pool, options, prepared)
        transient = catch_up_mask(prepared.motion, pool) if options.catch_up and lagged(result, pool) else None
        if transient is None:
            return result
        # servo-tracked: analysed again, each joint from when it caught up, from the same preparation
        return _caught_up(result, _recognize(trajectory, pool, options, prepared, transient))


@functools.cache
def _blas() -> ThreadpoolController:
    """The BLAS libraries loaded in this process (numpy's and scipy's), found once."""
    return ThreadpoolController()


MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's own ceiling of its dynamic mmap threshold (64-bit)
TRIM_THRESHOLD_BYTES = 64 << 20  # ... and of its trim threshold (twice the former)


@functools.cache
def _reuse_freed_memory() -> bool:
    """Set glibc's malloc to keep freed blocks of up to :data:`MMAP_THRESHOLD_BYTES` in the heap, and up to
    :data:`TRIM_THRESHOLD_BYTES` of free heap, for reuse (once per process; False where the C library is not
    glibc). An analysis allocates and frees arrays of 0.1–10 MB (T × rows × nv); by default glibc maps the
    larger ones afresh and returns freed heap to the kernel, so every analysis page-faults its working set in
    again: 3.7k page faults and 14 ms of system time in a 2b analysis of 500 samples, none with these settings.
    The values are those glibc's dynamic thresholds reach by themselves after freeing one 32 MB block."""
    try:
        libc = ctypes.CDLL(None)  # the process's own symbols, the C library's among them (no ldconfig run)
        libc.gnu_get_libc_version  # glibc only: mallopt's parameter numbers are glibc's
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3  # <malloc.h>
    return bool(libc.mallopt(m_mmap_threshold, MMAP_THRESHOLD_BYTES) and libc.mallopt(m_trim_threshold, TRIM_THRESHOLD_BYTES))


@dataclass(frozen=True)
class _Prepared:
    """What both analyses of a motion start from (:func:`_prepare`): the motion (its control steps), the
    regularisation's and servo lag's columns along it and its joint bounds. Read, never changed, by the analyses."""

    motion: Motion
    reg: RegularisationColumns | None
    bounds: JointBounds


def _prepare(trajectory: JointTrajectory, pool: TaskPool, options: RecognitionOptions) -> _Prepared | RecognitionResult:
    """The preparation of :func:`_recognize`, once for both passes; or the whole result of a motion at rest or
    with stretches at rest (each stretch that moves analysed alone)."""
    motion = control_steps(prepare_motion(trajectory, pool.robot, pool.support.frame_id, options.skip_ms))
    if motion.at_rest:
        return at_rest_result(Method(options.method), motion, options.epsilon)
    if options.switches:  # a stretch at rest is a segment of its own; each stretch that moves is analysed alone
        rests = rest_boundaries(motion)
        if rests:
            return recognize_stacks(trajectory, pool, options, motion.times_s[rests] + options.skip_ms / 1000.0, [],
                                    switches=True)
    return _Prepared(motion, regularisation_columns(motion, pool), joint_bounds(motion, pool.robot))


def _recognize(trajectory: JointTrajectory, pool: TaskPool, options: RecognitionOptions, prepared: _Prepared,
               transient: np.ndarray | None = None) -> RecognitionResult:
    """The analysis of :func:`recognize` of the ``prepared`` motion; with ``transient`` (:func:`.transient.catch_up_mask`),
    of each servoed joint from when it caught up with its reference (:mod:`.transient`)."""
    method = Method(options.method)
    motion, reg, bounds = prepared.motion, prepared.reg, prepared.bounds
    bounded = bounds.active if transient is None else bounds.active | (transient == 0.0)
    errors = velocity_errors(trajectory, motion, pool.robot, pool.support.frame_id, options.skip_ms, bounded)  # of the data as recorded
    warnings: list[str] = [] if transient is None else [catch_up_warning(transient, motion)]
    recorded, recorded_reg = motion, reg
    motion, reg, errors, mask = _masked(motion, reg, errors, bounds.active, transient, pool.robot, warnings)
    data = pool.robot.model.createData()  # one pinocchio work space for the coarse and the full kinematics
    coarse, computed, step = _coarse_problem(motion, pool, options.epsilon, reg, errors, mask, data)
    chosen, coarse_candidates, separation = select(method, coarse, pool)
    went_on = coarse.went_on_below_epsilon  # read now: the search for alternatives runs forward selection too
    if separation is not None:
        warnings.append(separation_warning(separation))
    alternatives: list[list[str]] = []
    if bounds.active.any() and method is Method.ROBUST and separation is None and chosen:  # (.identifiability)
        sides = None if motion.smoothed else BoundSides.at_samples(recorded, bounds, step, coarse.motion.weights_s, computed,
                                                                   recorded_reg)
        chosen, coarse_candidates, alternatives = alternative_sets(coarse, pool, coarse_candidates, chosen, sides)
        if alternatives:
            warnings.append(ambiguity_warning(chosen, alternatives))
    # the support and the selected tasks only, on every sample (those of the coarse pass are not computed again)
    kin = pool_kinematics(motion, pool, chosen, data, (computed, step) if step > 1 else None)
    if mask is not None:
        kin = masked_kinematics(kin, mask)
    candidates = build_candidates(kin, motion, {n: p for n, p in coarse_candidates.gaze_points.items() if n in chosen})
    local = None
    if options.switches and separation is None:  # a switch is found on the residual's floor: none here
        local = SelectionProblem(motion, kin, options.epsilon, None, errors)  # per-sample residuals (no global regressors)
        indices = switch_indices(local, candidates, chosen, bounded)
        if indices:
            return recognize_stacks(trajectory, pool, options, motion.times_s[indices] + options.skip_ms / 1000.0, warnings)
    full = SelectionProblem(motion, kin, options.epsilon, reg, errors, shares_rows_with=local)
    result = report(method, pool, full, candidates, chosen, coarse, coarse_candidates if options.candidate_fits else None)
    if method is Method.ROBUST and separation is None and chosen and result.final_residual > result.epsilon:
        # the selection's samples were explained to their floor (ε, its stopping rule), every sample is not: select
        # on every sample. Not on the verdict alone: on noisy data a residual below ε but above the verdict's
        # tolerance (NoiseFloor.explains) stops any selection at the same set; it is flagged, not re-selected
        result = _selected_on_every_sample(result, full, pool, options, mask, data, warnings)
    _flag_past_the_verdict(result, went_on, warnings)
    result.warnings[:0] = warnings
    result.alternatives = alternatives
    if transient is not None and "servo_lag" in (result.regularisation or {}):
        result.regularisation["servo_lag"]["catch_up_s"] = catch_up_s(transient, recorded)
    return result


def _coarse_problem(motion: Motion, pool: TaskPool, epsilon: float | None, reg: RegularisationColumns | None,
                    errors: VelocityErrors | None, mask: np.ndarray | None,
                    data: pin.Data) -> tuple[SelectionProblem, PoolKinematics, int]:
    """The selection's problem on at most :data:`SELECTION_SAMPLES` (noisy data) or :data:`SELECTION_SAMPLES_EXACT`
    evenly spaced samples of ``motion``, the whole pool's kinematics there before ``mask`` (the second pass reuses
    them), and the step between those samples."""
    step = max(1, int(np.ceil(motion.n_samples / (SELECTION_SAMPLES if motion.smoothed else SELECTION_SAMPLES_EXACT))))
    coarse_motion = motion.every(step)
    coarse_kin = computed = pool_kinematics(coarse_motion, pool, data=data)
    if mask is not None:
        coarse_kin = masked_kinematics(coarse_kin, mask[::step])
    coarse = SelectionProblem(
        coarse_motion, coarse_kin, epsilon, None if reg is None else reg.every(step),
        None if errors is None else errors.every(step),  # errors of the recorded samples, integrated on the coarse ones
    )
    return coarse, computed, step


def _masked(motion: Motion, reg: RegularisationColumns | None, errors: VelocityErrors | None, bounded: np.ndarray,
            transient: np.ndarray | None, robot: RobotModel,
            warnings: list[str]) -> tuple[Motion, RegularisationColumns | None, VelocityErrors | None, np.ndarray | None]:
    """The motion, regularisation and velocity errors with the coordinates at a bound removed — the bounds'
    directions join the row space where they are active (see :mod:`.bounds`) — and those of the joints still
    catching up with their reference (``transient``, :mod:`.transient`), and the mask (None: none removed,
    everything as given). The bounds' warning joins ``warnings``."""
    if not bounded.any() and transient is None:
        return motion, reg, errors, None
    mask = 1.0 - bounded if transient is None else (1.0 - bounded) * transient
    if bounded.any():
        warnings.append(bound_warning(bounded, robot))
    return (replace(motion, velocities=motion.velocities * mask), None if reg is None else reg.masked(mask),
            None if errors is None else errors.masked(mask), mask)


def _caught_up(whole: RecognitionResult, caught_up: RecognitionResult) -> RecognitionResult:
    """The analysis with each joint from when it caught up (:mod:`.transient`). It never makes a motion explained
    that ``whole`` did not explain: what it leaves out is what the pool cannot explain, as the servo lag never makes
    a motion explained (:mod:`.servo_lag`; physics soft seed 1 random 090: a six-task set with ``head`` for ``gaze``
    reached the floor once the transient was left out)."""
    if caught_up.explained and not whole.explained:
        caught_up.explained = False
        caught_up.warnings.append(f"explained only with the start-up transient left out ({100 * whole.unexplained_share:.2g} % "
                                  "of the whole motion unexplained): not reported explained")
    return caught_up


def _flag_past_the_verdict(result: RecognitionResult, went_on: bool, warnings: list[str]) -> None:
    """A set that forward selection reached by going on from one below ε that the verdict flagged (noisy data,
    :func:`.robust.forward`) was selected to pass the verdict: it is not reported explained, with a warning."""
    if went_on and result.explained:
        result.explained = False
        warnings.append("the tasks were selected past a set whose residual was below the noise floor's margin but above "
                        "the noise: a task below the noise floor may be missing (not reported explained)")


def _selected_on_every_sample(
    result: RecognitionResult,
    full: SelectionProblem,
    pool: TaskPool,
    options: RecognitionOptions,
    mask: np.ndarray | None,
    data,
    warnings: list[str],
) -> RecognitionResult:
    """The robust selection run again on every sample of ``full`` (the whole pool's kinematics) for a set that
    explained the selection's samples but not every sample: where it ends in separation, that set (its warning
    added to ``warnings``); where it reaches the floor only with tasks fitted to what lies between the selection
    samples, ``result`` kept, with the unexplained warning."""
    method = Method.ROBUST
    every_kin = pool_kinematics(full.motion, pool, data=data)
    if mask is not None:
        every_kin = masked_kinematics(every_kin, mask)
    every = SelectionProblem(full.motion, every_kin, options.epsilon, full.regularisation, full.noise.errors)
    chosen, every_candidates, separation = select(method, every, pool)
    if separation is None:  # a fixed point at the floor of every sample too: keep the first set
        warnings.append(unexplained_warning(result))
        return result
    warnings.append(separation_warning(separation))  # chosen by separation on every sample, and flagged
    return report(method, pool, every, every_candidates, chosen, every,
                  every_candidates if options.candidate_fits else None)


def ambiguity_warning(chosen: list[str], alternatives: list[list[str]]) -> str:
    """The warning of an answer that other task sets explain as well (:mod:`.identifiability`)."""
    others = "; ".join("{" + ", ".join(names) + "}" for names in alternatives)
    return (f"ambiguous: {others} explain{'s' if len(alternatives) == 1 else ''} the motion as well as the tasks reported "
            f"({{{', '.join(sorted(chosen))}}}); the joints at bounds hide what would tell them apart")


def at_rest_result(method: Method, motion: Motion, epsilon: float | None) -> RecognitionResult:
    """The result of a motion at rest (:func:`~task_recognition.motion.at_rest`): no task, nothing to explain.
    ε is the noise floor of the whole tangent space (no rows selected)."""
    floor = NoiseFloor.of(motion, epsilon)
    norm = motion.motion_norm()
    return RecognitionResult(method=method, tasks=[], motion_norm=norm, residual_norms=[], final_residual=norm,
                             epsilon=floor.epsilon_of_noise(floor.complement_noise()), samples=motion.n_samples,
                             duration_s=motion.duration_s, at_rest=True)


def recognize_stacks(
    trajectory: JointTrajectory, pool: TaskPool, options: RecognitionOptions, switch_times_s: np.ndarray,
    warnings: list[str], switches: bool = False,
) -> RecognitionResult:
    """One :func:`recognize` per constant stack between ``switch_times_s`` (from the trajectory's first sample);
    the top-level result is their union (:func:`~task_recognition.results.merge_segments`). A stack starts at
    the sample where it first acts and the previous one ends there too (forward differences: that sample's
    velocity is the new stack's). With ``switches`` (the times bound stretches at rest, not known stacks), each
    part is searched for switches of its own and the segments it is cut into join the list."""
    relative = trajectory.times_s - trajectory.times_s[0]
    starts = [0] + [int(np.argmin(np.abs(relative - t))) for t in switch_times_s]
    stops = starts[1:] + [trajectory.n_samples - 1]
    segments = []
    per_stack = replace(options, switches=switches, skip_ms=0.0)
    for k, (start, stop) in enumerate(zip(starts, stops)):
        sub = trajectory.slice(start + (_skipped(relative, options.skip_ms) if k == 0 else 0), stop + 1)
        result, start_s = recognize(sub, pool, per_stack), float(relative[start])
        if result.segments:  # cut further: its segments in this trajectory's time
            segments += [replace(part, start_s=start_s + part.start_s, end_s=start_s + part.end_s) for part in result.segments]
        else:
            segments.append(SegmentResult(start_s, float(relative[stop]), result))
    return merge_segments(segments, float(relative[-1]), warnings)


def _skipped(relative: np.ndarray, skip_ms: float) -> int:
    """Samples that ``skip_ms`` drops at the start."""
    return int(np.count_nonzero(relative < skip_ms / 1000.0 - 1e-12))


def unexplained_warning(result: RecognitionResult) -> str:
    """The warning of a set explained on the selection's samples only (the motion between them is not)."""
    return (f"{100 * result.unexplained_share:.2g} % of the motion is left unexplained between the selection samples "
            "(model error above the noise floor): the tasks may be incomplete or include spurious ones")


def separation_warning(separation: Separation) -> str:
    """The warning of a set chosen by separation (the motion is not explained to its noise floor)."""
    share = f"{100 * separation.residual_share:.2g} % of the motion is left unexplained (model error above the noise floor)"
    if separation.ratio < MIN_SEPARATION:
        return f"{share}; no set of tasks stands clearly above it (separation {separation.ratio:.1f} < {MIN_SEPARATION:g}): the tasks are undecided"
    return f"{share}; the tasks were chosen as the set that stands furthest above it (separation {separation.ratio:.1f})"


def select(method: Method, problem: SelectionProblem, pool: TaskPool) -> tuple[list[str], Candidates, Separation | None]:
    """The tasks ``method`` selects (in order), the candidates it ends with (their gazed points), and the
    separation of the set when the robust method chose it above the noise floor (:mod:`.separation`)."""
    kin, motion = problem.kin, problem.motion
    gaze_points = {name: estimate_gaze_point(kin, name, motion) for name, t in kin.tasks.items() if isinstance(t, GazeTask)}
    candidates = build_candidates(kin, motion, gaze_points)
    if method is Method.PAPER:
        return select_paper(problem, candidates), candidates, None
    return select_robust(problem, pool, candidates)
