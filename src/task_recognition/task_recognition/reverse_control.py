"""Reverse control: recognise the set of tasks that produced an observed motion (paper Sec. IV, Alg. 1).

Two selection methods share the same ingredients — per-sample Jacobians of the whole pool, projection of the
motion into the null space of the tasks found (eq. 4), behaviour fitting with the exponential model (eq. 8):

``paper``
    Alg. 1 as published: at each iteration fit every remaining task on its coupling-compensated task-space
    motion (eq. 9), select the argmin of the normalised residue, project, stop when ∫‖P q̇‖² dt ≤ ε.
    A task whose own task-space motion is nearly zero gets the score 1 (its fit explains nothing), see
    :func:`fit_behaviour`.

``robust`` (default)
    The stack of tasks produces q̇(t) = Σᵢ (Jᵢ P^A_{i-1})⁺ (…), so q̇(t) lies in the row space of the stacked
    Jacobians of the active tasks at every t (eq. 3) — and, for a set of tasks that is not active, it does not.
    Selection is therefore done on the motion each task *explains* rather than on how exponential its own
    task-space motion looks (side effects look exponential too, and hold tasks move nothing in their own
    space): greedy forward selection of the task whose rows remove most of the residual motion
    ∫‖P q̇‖² dt (eq. 4 applied incrementally), until the residual reaches the noise floor; then backward
    pruning of every task whose removal leaves the residual at the noise floor (a task whose removal would
    not change the motion cannot be known from it); then substitution of a task by a pool task it subsumes
    (e.g. ``right_screw`` → ``right_grab``) when the smaller one explains the motion as well. Gains and
    targets are then fitted on each detected task's own task-space motion (eq. 8). The gazed point, on which
    the gaze Jacobian depends, is estimated from the image-plane trajectory it must follow.

The termination threshold ε is estimated from the data (:meth:`Motion.noise_energy_per_dof`);
``RecognitionOptions.epsilon`` overrides it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares, minimize_scalar

from .configuration import Configuration
from .errors import TrajectoryError
from .motion import Motion, prepare_motion
from .pool import TaskPool
from .results import CandidateFit, DetectedTask, Method, RecognitionResult
from .tasks import GazeTarget, GazeTask, Task
from .tasks.gaze_task import MIN_DEPTH, image_jacobian
from .trajectory import JointTrajectory

GAIN_BOUNDS = (0.02, 100.0)  # [1/s] search interval of the exponential-decrease gain λ
NOISE_SIGNIFICANCE = 4.0  # a task must explain this many times the noise energy of its dimensions
NOISE_FLOOR_FACTOR = 2.0  # ε = this many times the noise expected in the complement of the selected rows
NUMERICAL_FLOOR = 1e-6  # relative to ∫‖q̇‖² dt: round-off and integration drift of "noiseless" data
NEAR_ZERO_MOTION = 1e-6  # relative task-space motion below which a fit carries no evidence (score 1)
RANK_TOLERANCE = 1e-9  # relative eigenvalue below which a direction is already in the row space
CHOLESKY_JITTER = 1e-13  # added to the unit-row Gram diagonal of the reporting factorisation
SELECTION_SAMPLES = 128  # the selection runs on at most this many evenly spaced samples of noisy data (speed)
SELECTION_SAMPLES_EXACT = 64  # ... and of exact data, where the row-space criterion holds at every sample


@dataclass
class RecognitionOptions:
    """Options of :func:`recognize`.

    Attributes:
        method: ``robust`` (default) or ``paper``.
        epsilon: termination threshold on ∫‖P q̇‖² dt; None estimates it from the data's noise floor.
        skip_ms: ignore the first milliseconds of the motion (the paper skips 100 ms on the real robot).
    """

    method: Method = Method.ROBUST
    epsilon: float | None = None
    skip_ms: float = 0.0


@dataclass
class BehaviourFit:
    """Fit of the exponential model (eq. 8) to a task-space velocity trajectory ê̇(t) (T, k).

    The model is p_x(t) = x₁ e^{−λt} + x₃, whose velocity is ė_x(t) = −λ x₁ e^{−λt}; ``amplitude`` is −λ x₁ and
    ``displacement`` = x₃ − p_x(0) = λ⁻¹ · amplitude the total task-space displacement toward the target.
    """

    gain: float  # λ [1/s]
    amplitude: np.ndarray  # (k,)
    fitted: np.ndarray  # (T, k)
    residue: float  # ∫‖ê̇ − ė_x‖² dt
    energy: float  # ∫‖ê̇‖² dt
    score: float  # normalised residue of eq. (8), made sound near zero motion

    @property
    def displacement(self) -> np.ndarray:
        return self.amplitude / self.gain


def fit_behaviour(edot: np.ndarray, times: np.ndarray, weights: np.ndarray, eta: float) -> BehaviourFit:
    """Least-squares fit of ė_x(t) = b e^{−λt} to ``edot`` (T, k): eq. (8) by variable projection.

    For a given λ the optimal b is linear; λ is found on a log grid then refined by a bounded scalar search.
    The score is (∫‖ê̇ − ė_x‖² + η) / (∫‖ê̇‖² + η): the paper's normalised residue for a moving task, and 1
    (no evidence) for a task whose task-space motion is below the noise level η — rather than 0/0.
    """
    energy = float(np.sum(weights * np.sum(edot**2, axis=1)))

    def residue_of(log_gain: float) -> tuple[float, np.ndarray]:
        basis = np.exp(-np.exp(log_gain) * times)  # (T,)
        norm = float(np.sum(weights * basis**2))
        amplitude = (weights * basis) @ edot / norm  # (k,)
        return max(energy - float(amplitude @ amplitude) * norm, 0.0), amplitude

    grid = np.linspace(np.log(GAIN_BOUNDS[0]), np.log(GAIN_BOUNDS[1]), 48)
    bases = np.exp(-np.exp(grid)[:, None] * times[None, :])  # (G, T)
    projections = (bases * weights) @ edot  # (G, k)
    values = energy - np.sum(projections**2, axis=1) / ((bases**2) @ weights)
    best = int(np.argmin(values))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
    refined = minimize_scalar(lambda u: residue_of(u)[0], bounds=(lo, hi), method="bounded", options={"xatol": 1e-7})
    log_gain = float(refined.x) if refined.fun <= values[best] else float(grid[best])
    residue, amplitude = residue_of(log_gain)
    gain = float(np.exp(log_gain))
    fitted = np.exp(-gain * times)[:, None] * amplitude[None, :]
    score = (residue + eta) / (energy + eta)
    return BehaviourFit(gain, amplitude, fitted, residue, energy, float(score))


class RowSpace:
    """Orthonormal bases Q(t) (T, nv, r) of the row spaces of the selected Jacobians, and P q̇ (eq. 4).

    ``residual`` is P^A(t) q̇(t) (T, nv) with P^A the projector onto the null space of the selected rows;
    adding a task updates both incrementally (Gram–Schmidt of its rows against Q, rank-revealing by an
    eigen-decomposition of the small k × k Gram matrix).
    """

    def __init__(self, velocities: np.ndarray, weights: np.ndarray) -> None:
        self.weights = weights
        self.basis = np.zeros((velocities.shape[0], velocities.shape[1], 0))
        self.residual = velocities.copy()

    def residual_norm(self) -> float:
        """∫‖P q̇‖² dt."""
        return float(np.sum(self.weights * np.sum(self.residual**2, axis=1)))

    def _new_directions(self, jacobian: np.ndarray) -> np.ndarray:
        """Orthonormal directions (T, nv, k) that the rows of ``jacobian`` (T, k, nv) add to the basis."""
        w = np.swapaxes(jacobian, 1, 2)  # (T, nv, k)
        scale = np.sum(w**2, axis=(1, 2))  # (T,)
        if self.basis.shape[2]:
            for _ in range(2):  # twice is enough (Kahan–Parlett)
                w = w - self.basis @ (np.swapaxes(self.basis, 1, 2) @ w)
        gram = np.swapaxes(w, 1, 2) @ w  # (T, k, k)
        floor = RANK_TOLERANCE * np.maximum(scale, 1e-300)  # (T,)
        try:  # independent rows (the usual case): W L⁻ᵀ with G = L Lᵀ is orthonormal
            chol = np.linalg.cholesky(gram)
            if np.all(np.diagonal(chol, axis1=1, axis2=2) ** 2 > floor[:, None]):
                return np.swapaxes(np.linalg.solve(chol, np.swapaxes(w, 1, 2)), 1, 2)
        except np.linalg.LinAlgError:
            pass
        eigval, eigvec = np.linalg.eigh(gram)  # rank-revealing path: drop directions already in the basis
        keep = eigval > floor[:, None]
        inv_sqrt = np.where(keep, 1.0 / np.sqrt(np.where(keep, eigval, 1.0)), 0.0)
        return w @ (eigvec * inv_sqrt[:, None, :])

    def reduction(self, jacobian: np.ndarray) -> float:
        """How much ∫‖P q̇‖² dt would decrease if the rows of ``jacobian`` (T, k, nv) were projected out.

        With W = (I − QQᵀ) Jᵀ and r = P q̇ ⊥ Q: Wᵀ r = J r and WᵀW = J Jᵀ − (JQ)(JQ)ᵀ, so the decrease
        (J r)ᵀ (WᵀW)⁺ (J r) needs no explicit W. Directions already in the row space have (J r)·v = 0, so a
        Tikhonov term at the rank tolerance replaces the pseudo-inverse.
        """
        a = np.einsum("tkn,tn->tk", jacobian, self.residual)  # (T, k)
        gram = jacobian @ np.swapaxes(jacobian, 1, 2)  # (T, k, k)
        if self.basis.shape[2]:
            jq = jacobian @ self.basis  # (T, k, r)
            gram = gram - jq @ np.swapaxes(jq, 1, 2)
        scale = np.trace(jacobian @ np.swapaxes(jacobian, 1, 2), axis1=1, axis2=2)
        gram = gram + (RANK_TOLERANCE * np.maximum(scale, 1e-300))[:, None, None] * np.eye(gram.shape[1])
        coords = np.linalg.solve(gram, a[:, :, None])[:, :, 0]
        return float(np.sum(self.weights * np.einsum("tk,tk->t", a, coords)))

    def added(self, jacobian: np.ndarray) -> "RowSpace":
        """A new row space with the rows of ``jacobian`` (T, k, nv) projected out (eq. 4)."""
        directions = self._new_directions(jacobian)
        out = RowSpace.__new__(RowSpace)
        out.weights = self.weights
        out.basis = np.concatenate([self.basis, directions], axis=2)
        coords = np.einsum("tnk,tn->tk", directions, self.residual)
        out.residual = self.residual - np.einsum("tnk,tk->tn", directions, coords)
        return out


def prefix_residuals(
    velocities: np.ndarray, weights: np.ndarray, blocks: list[np.ndarray], noise_cov: np.ndarray
) -> tuple[list[float], float]:
    """∫‖P q̇‖² dt after projecting out each prefix of ``blocks`` (Jacobians (T, k_i, nv), in order; eq. 4), and
    the velocity noise expected in the complement of all of them (as :meth:`_Selection.complement_noise`).

    One Cholesky factorisation G = L Lᵀ of the Gram matrix of all rows (rows scaled to unit norm) per sample:
    with y = L⁻¹ J q̇, the motion explained by the first j rows is Σ_{i≤j} yᵢ². Same values as adding the
    blocks one by one to a :class:`RowSpace`, at a fraction of the cost; used for reporting on every sample.
    """
    jac = np.concatenate(blocks, axis=1)  # (T, m, nv)
    jac = jac / np.maximum(np.linalg.norm(jac, axis=2, keepdims=True), 1e-300)
    gram = jac @ np.swapaxes(jac, 1, 2)  # (T, m, m)
    gram[:, np.arange(gram.shape[1]), np.arange(gram.shape[1])] += CHOLESKY_JITTER
    chol = np.linalg.cholesky(gram)  # LinAlgError if rows are dependent: the caller falls back to RowSpace
    y = np.linalg.solve(chol, np.einsum("tmn,tn->tm", jac, velocities)[:, :, None])[:, :, 0]  # (T, m)
    explained = np.cumsum(weights @ (y**2))  # (m,)
    total = float(np.sum(weights * np.sum(velocities**2, axis=1)))
    ends = np.cumsum([b.shape[1] for b in blocks]) - 1
    norms = [max(total - float(explained[e]), 0.0) for e in ends]
    noise = 0.0
    if noise_cov.any():
        proj = np.linalg.solve(gram, jac @ noise_cov @ np.swapaxes(jac, 1, 2))  # G⁻¹ J Σ Jᵀ
        inside = np.trace(proj, axis1=1, axis2=2)
        noise = float(np.sum(weights * (np.trace(noise_cov) - inside)))
    return norms, noise


@dataclass
class PoolKinematics:
    """Per-sample kinematics of the pool along the motion.

    ``jacobians[name]`` is (T, k, nv) with locked-joint columns zeroed. Every task's target is its value at
    the first sample, so ``jacobians[name] @ q̇`` is the velocity of e(t) = s(t) ⊖ s(0). Gaze Jacobians depend
    on the gazed point and are rebuilt by :meth:`gaze_jacobian` from the camera placements and Jacobians.
    """

    tasks: dict[str, Task]
    initial_values: dict[str, object]
    jacobians: dict[str, np.ndarray]
    camera_rotations: dict[str, np.ndarray] = field(default_factory=dict)  # (T, 3, 3)
    camera_positions: dict[str, np.ndarray] = field(default_factory=dict)  # (T, 3)
    camera_jacobians: dict[str, np.ndarray] = field(default_factory=dict)  # (T, 6, nv)
    support: np.ndarray | None = None  # (T, 6, nv)

    def every(self, step: int) -> "PoolKinematics":
        """Every ``step``-th sample (see :meth:`Motion.every`)."""
        if step <= 1:
            return self
        sub = {name: arr[::step] for name, arr in self.jacobians.items()}
        return PoolKinematics(
            self.tasks,
            self.initial_values,
            sub,
            {n: a[::step] for n, a in self.camera_rotations.items()},
            {n: a[::step] for n, a in self.camera_positions.items()},
            {n: a[::step] for n, a in self.camera_jacobians.items()},
            None if self.support is None else self.support[::step],
        )

    def camera_points(self, name: str, point: np.ndarray) -> np.ndarray:
        """The world point ``point`` in the camera frame of gaze task ``name`` at every sample (T, 3)."""
        rel = point[None, :] - self.camera_positions[name]
        return np.einsum("tji,tj->ti", self.camera_rotations[name], rel)

    def gaze_jacobian(self, name: str, point: np.ndarray) -> np.ndarray:
        p_c = self.camera_points(name, point)
        p_c[:, 2] = np.maximum(p_c[:, 2], MIN_DEPTH)
        return image_jacobian(p_c, self.camera_jacobians[name])


def pool_kinematics(motion: Motion, pool: TaskPool) -> PoolKinematics:
    """Compute every pool task's Jacobian at every sample (one pinocchio pass per sample)."""
    robot = pool.robot
    mask = robot.controlled_mask
    tasks = {task.name: copy.copy(task) for task in pool.tasks}
    support = copy.copy(pool.support)
    data = robot.model.createData()
    conf0 = Configuration(robot, motion.configurations[0], data)
    initial: dict[str, object] = {}
    for name, task in tasks.items():
        if not isinstance(task, GazeTask):
            task.hold(conf0)
            initial[name] = task.get_target()
    support.hold(conf0)
    n = motion.n_samples
    jac = {name: np.zeros((n, t.dim, robot.nv)) for name, t in tasks.items() if not isinstance(t, GazeTask)}
    gaze = {name: t for name, t in tasks.items() if isinstance(t, GazeTask)}
    rot = {name: np.zeros((n, 3, 3)) for name in gaze}
    pos = {name: np.zeros((n, 3)) for name in gaze}
    cam = {name: np.zeros((n, 6, robot.nv)) for name in gaze}
    sup = np.zeros((n, support.dim, robot.nv))
    for k in range(n):
        conf = Configuration(robot, motion.configurations[k], data)
        for name in jac:
            jac[name][k] = tasks[name].compute_jacobian(conf)
        for name, task in gaze.items():
            placement = conf.frame_placement(task.frame_id)
            rot[name][k], pos[name][k] = placement.rotation, placement.translation
            cam[name][k] = conf.frame_jacobian(task.frame_id)
        sup[k] = support.compute_jacobian(conf)
    for name in jac:
        jac[name] *= mask
    for name in cam:
        cam[name] *= mask
    return PoolKinematics(tasks, initial, jac, rot, pos, cam, sup * mask)


def estimate_gaze_point(kin: PoolKinematics, name: str, motion: Motion) -> np.ndarray:
    """Estimate the world point gazed at by task ``name`` (3,) [m].

    An active gaze task drives the image point s(t) of the gazed point exponentially to the image centre
    (eq. 1 with s* = 0): s(t) = s(0) e^{−λt}. The point and λ are fitted to that model by least squares,
    from the two best of several depths on the last optical axis; the better fit wins. For an inactive gaze
    task the estimate is meaningless, and the selection does not rely on it.
    """
    rot_end, pos_end = kin.camera_rotations[name][-1], kin.camera_positions[name][-1]
    axis = rot_end[:, 2]
    times = motion.times_s
    sqrt_w = np.sqrt(motion.weights_s)[:, None]

    def residuals(x: np.ndarray) -> np.ndarray:
        p_c = kin.camera_points(name, x[:3])
        z = np.maximum(p_c[:, 2], MIN_DEPTH)
        s = p_c[:, :2] / z[:, None]
        model = s[0][None, :] * np.exp(-np.exp(np.clip(x[3], -8.0, 8.0)) * times)[:, None]
        return ((s - model) * sqrt_w).ravel()

    best_cost, best_point = np.inf, pos_end + axis
    starts = [np.concatenate([pos_end + depth * axis, [0.0]]) for depth in (0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)]
    start_costs = [float(np.sum(residuals(x0) ** 2)) for x0 in starts]
    for k in np.argsort(start_costs)[:2]:  # Levenberg–Marquardt from the two best depths of the last optical axis
        x0 = starts[k]
        try:
            sol = least_squares(residuals, x0, method="lm", xtol=1e-8, ftol=1e-8, max_nfev=200)  # refined later
        except ValueError:
            continue
        if sol.cost < best_cost and kin.camera_points(name, sol.x[:3])[:, 2].min() > MIN_DEPTH:
            best_cost, best_point = sol.cost, sol.x[:3]
    return np.asarray(best_point)


@dataclass
class Candidate:
    """A pool task as the selection sees it: its Jacobians along the motion and its own-space velocity."""

    name: str
    jacobian: np.ndarray  # (T, k, nv)
    edot: np.ndarray  # (T, k) = J q̇: velocity of the task's error relative to its initial value
    eta: float  # noise level of ∫‖ê̇‖² dt (score regulariser)


def build_candidates(kin: PoolKinematics, motion: Motion, gaze_points: dict[str, np.ndarray]) -> dict[str, Candidate]:
    out = {}
    per_dof = motion.noise_energy_per_dof()
    qdot_sq = np.sum(motion.velocities**2, axis=1)  # (T,)
    for name in kin.tasks:
        jac = kin.gaze_jacobian(name, gaze_points[name]) if name in gaze_points else kin.jacobians[name]
        edot = np.einsum("tkn,tn->tk", jac, motion.velocities)
        jac_sq = np.sum(jac**2, axis=(1, 2))  # (T,)
        capacity = float(np.sum(motion.weights_s * jac_sq * qdot_sq))
        noise = per_dof * float(np.mean(jac_sq))
        out[name] = Candidate(name, jac, edot, noise + NEAR_ZERO_MOTION * capacity + 1e-300)
    return out


def _target(kin: PoolKinematics, name: str, fit: BehaviourFit, gaze_points: dict[str, np.ndarray]) -> list[float]:
    """Fitted target s* = s(0) ⊕ (λ⁻¹ b) as a list (for gaze: the gazed point, image target at the centre)."""
    task = kin.tasks[name]
    if isinstance(task, GazeTask):
        return task.target_to_list(GazeTarget(gaze_points[name], np.zeros(2)))
    return task.target_to_list(task.retract(kin.initial_values[name], fit.displacement))


class _Selection:
    """Shared state of one analysis: motion, candidates, thresholds."""

    def __init__(
        self, motion: Motion, kin: PoolKinematics, gaze_points: dict[str, np.ndarray], epsilon: float | None
    ) -> None:
        self.motion, self.kin, self.gaze_points = motion, kin, dict(gaze_points)
        self._spaces: dict[tuple[str, ...], RowSpace] = {}
        self.candidates = build_candidates(kin, motion, self.gaze_points)
        self.weights = motion.weights_s
        self.motion_norm = motion.motion_norm()
        self.per_dof = motion.noise_energy_per_dof()
        self.floor = NUMERICAL_FLOOR * self.motion_norm
        self._base: RowSpace | None = None
        self.user_epsilon = epsilon

    def complement_noise(self, space: RowSpace) -> float:
        """Expected ∫‖P n‖² dt of the velocity noise n left in the complement of ``space``'s row space:
        Σ_t w_t (tr Σ − Σ_j q_jᵀ Σ q_j), with Σ the estimated velocity-noise covariance."""
        cov = self.motion.velocity_noise_cov
        if not cov.any():
            return 0.0
        inside = np.sum(space.basis * (cov @ space.basis), axis=(1, 2)) if space.basis.shape[2] else 0.0
        return float(np.sum(self.weights * (np.trace(cov) - inside)))

    def epsilon(self, space: RowSpace) -> float:
        """Noise floor of ∫‖P q̇‖² dt for the current row space: the noise expected in its complement."""
        return self.epsilon_of_noise(self.complement_noise(space))

    def epsilon_of_noise(self, complement_noise: float) -> float:
        """ε from the noise expected in the complement of the selected rows (or the user's ε)."""
        if self.user_epsilon is not None:
            return self.user_epsilon
        return NOISE_FLOOR_FACTOR * complement_noise + self.floor

    def significant(self, reduction: float, dim: int) -> bool:
        """Whether a task explains more motion than noise along ``dim`` directions would."""
        return reduction > NOISE_SIGNIFICANCE * dim * self.per_dof + self.floor

    @property
    def base(self) -> RowSpace:
        """Row space of the support constraint alone (computed on first use)."""
        if self._base is None:
            self._base = RowSpace(self.motion.velocities, self.weights).added(self.kin.support)
        return self._base

    def unique_contributions(self, names: list[str]) -> dict[str, float]:
        """For each task of ``names``: R(names without it) − R(names), the motion only it explains.

        With G the Gram matrix of all selected rows (support first), β = G⁻¹ J q̇ the least-squares coefficients
        and H = G⁻¹, removing block c raises the residual by β_cᵀ (H_cc)⁻¹ β_c at each sample — one inverse per
        sample for all tasks, instead of one row space per removal. Falls back to row spaces if G is singular.
        """
        blocks = [self.kin.support] + [self.candidates[n].jacobian for n in names]
        jac = np.concatenate(blocks, axis=1)
        jac = jac / np.maximum(np.linalg.norm(jac, axis=2, keepdims=True), 1e-300)
        gram = jac @ np.swapaxes(jac, 1, 2)
        gram[:, np.arange(gram.shape[1]), np.arange(gram.shape[1])] += CHOLESKY_JITTER
        try:
            np.linalg.cholesky(gram)  # raises if rows are dependent somewhere
            inverse = np.linalg.inv(gram)
        except np.linalg.LinAlgError:
            current = self.space_of(names).residual_norm()
            return {n: self.space_of([m for m in names if m != n]).residual_norm() - current for n in names}
        beta = np.einsum("tij,tj->ti", inverse, np.einsum("tmn,tn->tm", jac, self.motion.velocities))
        out, start = {}, blocks[0].shape[1]
        for name, block in zip(names, blocks[1:]):
            sl = slice(start, start + block.shape[1])
            b = beta[:, sl]
            h = inverse[:, sl, sl]
            out[name] = float(np.sum(self.weights * np.einsum("tk,tk->t", b, np.linalg.solve(h, b[:, :, None])[:, :, 0])))
            start += block.shape[1]
        return out

    def dims(self, names: list[str]) -> int:
        """Total task-space dimension of a set of tasks (the size of the explanation)."""
        return sum(self.candidates[n].jacobian.shape[1] for n in names)

    def space_of(self, names: list[str]) -> RowSpace:
        """Row space of the support and ``names`` (memoised per prefix; cleared when a gaze point changes)."""
        key = tuple(names)
        if key not in self._spaces:
            parent = self.space_of(list(names[:-1])) if names else None
            self._spaces[key] = self.base if parent is None else parent.added(self.candidates[names[-1]].jacobian)
        return self._spaces[key]

    def refine_gaze(self, names: list[str], gaze: str) -> RowSpace:
        """Re-estimate the point gazed at by ``gaze`` so that the set ``names`` explains the most motion.

        The row space of the gaze Jacobian depends on the gazed point; for the true set and the true point
        q̇(t) lies in the stacked row space exactly (noiseless), so the point is refined by minimising the
        residual ∫‖P q̇‖² dt over it (Levenberg–Marquardt from the image-trajectory estimate). The candidate is
        updated when the refinement helps; the row space of ``names`` is returned.
        """
        others = self.space_of([n for n in names if n != gaze])
        sqrt_w = np.sqrt(self.weights)[:, None]
        velocities = self.motion.velocities

        def residuals(point: np.ndarray) -> np.ndarray:
            return (others.added(self.kin.gaze_jacobian(gaze, point)).residual * sqrt_w).ravel()

        start = self.gaze_points[gaze]
        before = others.added(self.candidates[gaze].jacobian)
        sol = least_squares(residuals, start, method="lm", xtol=1e-10, ftol=1e-12, max_nfev=60)
        if self.kin.camera_points(gaze, sol.x)[:, 2].min() > MIN_DEPTH and 2.0 * sol.cost < before.residual_norm():
            self.gaze_points[gaze] = sol.x
            jac = self.kin.gaze_jacobian(gaze, sol.x)
            cand = self.candidates[gaze]
            self.candidates[gaze] = Candidate(gaze, jac, np.einsum("tkn,tn->tk", jac, velocities), cand.eta)
            self._spaces = {key: space for key, space in self._spaces.items() if gaze not in key}
            return others.added(jac)
        return before

    def fit(self, name: str) -> BehaviourFit:
        cand = self.candidates[name]
        return fit_behaviour(cand.edot, self.motion.times_s, self.motion.weights_s, cand.eta)


def _forward(sel: _Selection, chosen: list[str], exclude: frozenset[str] = frozenset()) -> list[str]:
    """Add, while the residual is above the noise floor, the task whose rows explain most of it."""
    chosen = list(chosen)
    space = sel.space_of(chosen)
    while space.residual_norm() > sel.epsilon(space) and len(chosen) + len(exclude) < len(sel.candidates):
        gains = {n: space.reduction(c.jacobian) for n, c in sel.candidates.items() if n not in chosen and n not in exclude}
        top = max(gains.values())
        # largest explained motion; among (nearly) equal ones the smaller task
        best = max(gains, key=lambda n: (round(gains[n] / max(top, 1e-300), 6), -sel.candidates[n].jacobian.shape[1]))
        if not sel.significant(gains[best], sel.candidates[best].jacobian.shape[1]):
            break
        chosen.append(best)
        space = sel.refine_gaze(chosen, best) if best in sel.gaze_points else sel.space_of(chosen)
    return chosen


def _prune_once(sel: _Selection, pool: TaskPool, chosen: list[str]) -> list[str] | None:
    """One backward step, or None if there is none: drop a task when the motion it alone explains is at the
    noise level; replace it by a task it subsumes when that loses no significant motion, or when the smaller
    task completed by forward selection explains the motion to the noise floor with fewer task dimensions.
    Every step lowers the total task dimension, so repeated steps terminate."""
    current = sel.space_of(chosen).residual_norm()
    unique = sel.unique_contributions(chosen)
    for name in reversed(chosen):
        dim = sel.candidates[name].jacobian.shape[1]
        rest = [n for n in chosen if n != name]
        if not sel.significant(unique[name], dim):
            return rest
        for smaller in pool.subsumed_by(name):
            if smaller in chosen or smaller not in sel.candidates:
                continue
            swapped = [smaller if n == name else n for n in chosen]
            space = sel.refine_gaze(swapped, smaller) if smaller in sel.gaze_points else sel.space_of(swapped)
            if not sel.significant(space.residual_norm() - current, dim - sel.candidates[smaller].jacobian.shape[1]):
                return swapped
            # the smaller task may need another one to explain what the bigger one covered (head = gaze + CoM):
            # keep the smaller explanation if it also reaches the noise floor with fewer task dimensions
            completed = _forward(sel, swapped, exclude=frozenset([name]))
            completed_space = sel.refine_gaze(completed, smaller) if smaller in sel.gaze_points else sel.space_of(completed)
            if sel.dims(completed) < sel.dims(chosen) and completed_space.residual_norm() <= sel.epsilon(completed_space):
                return completed
    return None


def _select_robust(sel: _Selection, pool: TaskPool) -> list[str]:
    """Forward selection by explained motion, then backward pruning and substitution, repeated to a fixed point."""
    chosen: list[str] = []
    seen: set[frozenset[str]] = set()
    while True:
        chosen = _forward(sel, chosen)
        changed = False
        while (pruned := _prune_once(sel, pool, chosen)) is not None:
            chosen, changed = pruned, True
        if not changed or frozenset(chosen) in seen:  # a fixed point (or a cycle: stop there)
            return chosen
        seen.add(frozenset(chosen))


def _compensated_fit(
    sel: _Selection, chosen: list[str], fits: dict[str, BehaviourFit], name: str, space: RowSpace
) -> BehaviourFit:
    """Fit of task ``name`` on ê̇ = J_i P^A q̇ + J_i J_A⁺ ê̇_A (eq. 9), ê̇_A the fitted velocities of ``chosen``."""
    motion = sel.motion
    cand = sel.candidates[name]
    motion_part = space.residual  # P^A q̇ (eq. 4)
    if chosen:
        support = sel.kin.support
        jac_a = np.concatenate([support] + [sel.candidates[n].jacobian for n in chosen], axis=1)
        edot_a = np.concatenate([np.zeros((motion.n_samples, support.shape[1]))] + [fits[n].fitted for n in chosen], axis=1)
        motion_part = motion_part + np.einsum("tnm,tm->tn", np.linalg.pinv(jac_a, rcond=1e-10), edot_a)
    edot = np.einsum("tkn,tn->tk", cand.jacobian, motion_part)
    return fit_behaviour(edot, motion.times_s, motion.weights_s, cand.eta)


def _select_paper(sel: _Selection) -> tuple[list[str], dict[str, BehaviourFit]]:
    """Alg. 1: argmin of the normalised residue on the coupling-compensated motion (eq. 9)."""
    chosen: list[str] = []
    fits: dict[str, BehaviourFit] = {}
    space = sel.base
    while space.residual_norm() > sel.epsilon(space) and len(chosen) < len(sel.candidates):
        trial = {n: _compensated_fit(sel, chosen, fits, n, space) for n in sel.candidates if n not in chosen}
        best = min(trial, key=lambda n: trial[n].score)
        chosen.append(best)
        fits[best] = trial[best]
        space = space.added(sel.candidates[best].jacobian)  # eq. (4)
    return chosen, fits


def _paper_fits(sel: _Selection, chosen: list[str]) -> dict[str, BehaviourFit]:
    """The fits Alg. 1 made of each selected task, on the coupling-compensated motion (eq. 9)."""
    fits: dict[str, BehaviourFit] = {}
    for k, name in enumerate(chosen):
        fits[name] = _compensated_fit(sel, chosen[:k], fits, name, sel.space_of(chosen[:k]))
    return fits


def recognize(trajectory: JointTrajectory, pool: TaskPool, options: RecognitionOptions | None = None) -> RecognitionResult:
    """Recognise the active tasks of ``trajectory`` among ``pool`` (see the module docstring)."""
    options = options or RecognitionOptions()
    method = Method(options.method)
    if options.epsilon is not None and not options.epsilon > 0.0:
        msg = f"epsilon must be > 0, got {options.epsilon}"
        raise TrajectoryError(msg)
    robot = pool.robot
    motion = prepare_motion(trajectory, robot, pool.support.frame_id, options.skip_ms)
    kin = pool_kinematics(motion, pool)
    # selection on evenly spaced samples; reporting (fits, residuals) on every sample
    step = max(1, int(np.ceil(motion.n_samples / (SELECTION_SAMPLES if motion.smoothed else SELECTION_SAMPLES_EXACT))))
    coarse_motion, coarse_kin = motion.every(step), kin.every(step)
    gaze_points = {
        name: estimate_gaze_point(coarse_kin, name, coarse_motion) for name, t in kin.tasks.items() if isinstance(t, GazeTask)
    }
    coarse = _Selection(coarse_motion, coarse_kin, gaze_points, options.epsilon)
    if method is Method.PAPER:
        chosen, _ = _select_paper(coarse)
    else:
        chosen = _select_robust(coarse, pool)
    sel = _Selection(motion, kin, coarse.gaze_points, options.epsilon)
    candidates, gaze_points = sel.candidates, sel.gaze_points
    first_fits = {name: sel.fit(name) for name in candidates}
    if method is Method.PAPER:
        fits = _paper_fits(sel, chosen)
    else:
        fits = {name: first_fits[name] for name in chosen}

    try:
        norms, noise = prefix_residuals(
            motion.velocities, motion.weights_s, [kin.support] + [candidates[n].jacobian for n in chosen], motion.velocity_noise_cov
        )
    except np.linalg.LinAlgError:  # dependent rows somewhere along the motion: the rank-revealing path
        spaces = [sel.space_of(chosen[:k]) for k in range(len(chosen) + 1)]
        norms, noise = [space.residual_norm() for space in spaces], sel.complement_noise(spaces[-1])
    residual_norms = norms[1:]
    detected = []
    for order, name in enumerate(chosen, start=1):
        fit = fits[name]
        # a detected task whose own task-space motion is below the near-zero level keeps its initial value
        hold = first_fits[name].energy < candidates[name].eta
        target = kin.tasks[name].target_to_list(kin.initial_values[name]) if hold and name not in gaze_points else _target(kin, name, fit, gaze_points)
        subsumes = [n for n in pool.subsumed_by(name) if n not in chosen]
        gazed = [float(x) for x in gaze_points[name]] if name in gaze_points else None
        detected.append(DetectedTask(name, order, fit.score, None if hold else fit.gain, target, hold, subsumes, gazed))

    fits_for_plot = [
        CandidateFit(name, motion.times_s, candidates[name].edot, first_fits[name].fitted, first_fits[name].score, name in chosen)
        for name in candidates
    ]
    return RecognitionResult(
        method=method,
        tasks=detected,
        motion_norm=sel.motion_norm,
        residual_norms=residual_norms,
        final_residual=norms[-1],
        epsilon=sel.epsilon_of_noise(noise),
        samples=motion.n_samples,
        duration_s=motion.duration_s,
        first_iteration_fits=fits_for_plot,
    )
