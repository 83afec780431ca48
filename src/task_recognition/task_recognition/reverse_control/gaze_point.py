"""The world point a gaze task looks at: estimated from the image trajectory, refined on the row space.

The gaze Jacobian depends on the gazed point (:mod:`task_recognition.tasks.gaze_task`), which the motion does
not give directly: it is first estimated from the exponential image-plane trajectory an active gaze task
produces (eq. 1) — moved, when that path is not straight, to where the image path keeps to the straight line
to the image centre that any reference profile gives (a minimum-jerk one) — then refined during selection so
that the selected set explains the most motion.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import OptimizeResult, leastsq, minimize_scalar

from ..motion import Motion
from ..tasks.gaze_task import MIN_DEPTH
from .kinematics import PoolKinematics
from .row_space import RANK_TOLERANCE, RowSpace, projected_off, regularised_residuals, regularised_residuals_near

START_DEPTHS_M = (0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)  # starting points on the last optical axis [m]
STRAIGHT_PATH = 1e-6  # an image path this far off its straight line (share of its motion) is straight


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

    def residuals(x: np.ndarray) -> np.ndarray:  # (B, 4) point and log-rate -> (B, 2T)
        p_c = kin.camera_points(name, x[:, :3])
        z = np.maximum(p_c[..., 2], MIN_DEPTH)
        s = p_c[..., :2] / z[..., None]
        model = s[:, :1] * np.exp(-np.exp(np.clip(x[:, 3], -8.0, 8.0))[:, None] * times)[..., None]
        return ((s - model) * sqrt_w).reshape(x.shape[0], -1)

    best_cost, best_point = np.inf, pos_end + axis
    starts = np.array([np.concatenate([pos_end + depth * axis, [0.0]]) for depth in START_DEPTHS_M])
    start_costs = [float(np.sum(r**2)) for r in residuals(starts)]
    for k in np.argsort(start_costs)[:2]:  # Levenberg–Marquardt from the two best depths of the last optical axis
        try:
            sol = least_squares_lm(residuals, starts[k], xtol=1e-8, ftol=1e-8, max_nfev=200)  # refined later
        except ValueError:
            continue
        if sol.cost < best_cost and kin.camera_points(name, sol.x[:3])[:, 2].min() > MIN_DEPTH:
            best_cost, best_point = sol.cost, sol.x[:3]
    return _on_straight_image_path(kin, name, motion, np.asarray(best_point))


def _on_straight_image_path(kin: PoolKinematics, name: str, motion: Motion, point: np.ndarray) -> np.ndarray:
    """``point``, or a point of the last optical axis whose image path is straighter.

    Any gaze task whose reference moves along its error, s*(t) = a(t) s(0) — an exponential (eq. 1), a
    minimum-jerk or any other profile a(t) — keeps the image of its point on the straight line from s(0) to the
    image centre, where it ends (on the last optical axis). The exponential fit of :func:`estimate_gaze_point`
    is kept when its image path is straight already (to :data:`STRAIGHT_PATH` of its image motion), as it is
    for exponential tasks; otherwise the depth on the last optical axis whose image path is straightest is
    searched (a grid of :data:`START_DEPTHS_M`, then a bounded search around its best), and its point is taken
    if its path is straighter, relative to its image motion."""
    sqrt_w = np.sqrt(motion.weights_s)
    rot_end, pos_end = kin.camera_rotations[name][-1], kin.camera_positions[name][-1]
    axis = rot_end[:, 2]

    def crookedness(x: np.ndarray) -> float:
        p_c = kin.camera_points(name, x)
        if p_c[:, 2].min() <= MIN_DEPTH:
            return np.inf
        s = p_c[:, :2] / p_c[:, 2][:, None]
        moved = float(np.sum(np.sum((s - s[0]) ** 2, axis=1) * motion.weights_s))
        norm = float(np.linalg.norm(s[0]))
        if moved == 0.0 or norm == 0.0:
            return np.inf
        u = s[0] / norm
        return float(np.sum(((s[:, 0] * u[1] - s[:, 1] * u[0]) * sqrt_w) ** 2)) / moved

    before = crookedness(point)
    if before <= STRAIGHT_PATH:
        return point
    grid = np.log(START_DEPTHS_M)
    costs = [crookedness(pos_end + np.exp(g) * axis) for g in grid]
    k = int(np.argmin(costs))
    if not np.isfinite(costs[k]):
        return point
    bounds = (grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)])
    sol = minimize_scalar(lambda g: crookedness(pos_end + np.exp(g) * axis), bounds=bounds, method="bounded",
                          options={"xatol": 1e-4})
    depth, cost = (float(np.exp(sol.x)), float(sol.fun)) if sol.fun < costs[k] else (START_DEPTHS_M[k], costs[k])
    return pos_end + depth * axis if cost < before else point


LM_GTOL = 1e-8  # scipy least_squares' default gtol, which least_squares_lm keeps


def least_squares_lm(
    residuals: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, xtol: float = 1e-8, ftol: float = 1e-8,
    max_nfev: int | None = None,
) -> OptimizeResult:
    """``scipy.optimize.least_squares(method="lm")`` of ``residuals`` (points (B, n) -> residuals (B, m), each
    row as if computed alone) from ``x0`` (n,), with the Jacobian by forward differences evaluated in one call
    of ``residuals`` for the n shifted points. Same steps and values as scipy's ``"2-point"`` Jacobian
    (``approx_derivative``: h = √eps · sign(x) · max(1, |x|), the difference divided by (x + h) − x), so the
    same solution, without calling ``residuals`` once per column. No point is evaluated twice: the difference's
    base is the residuals MINPACK evaluated last, at the point it asks the Jacobian of (as ``approx_derivative``'s
    f0), and the values and Jacobian that ``leastsq`` checks at the start are those MINPACK asks for next.

    MINPACK's ``lmder`` is called through ``scipy.optimize.leastsq`` with least_squares' settings (its gtol,
    factor 100, MINPACK's own scaling): the same iterates as ``least_squares``, without its wrappers (they
    evaluate the residuals and the Jacobian once more at the start and the Jacobian at the end, and check every
    call). The result has ``x``, ``cost`` = ½‖f‖², ``fun``, ``nfev``, ``njev`` and ``status`` (MINPACK's
    ``info``); like ``least_squares``, ``ValueError`` if the residuals at ``x0`` are not finite."""
    rel_step = np.finfo(float).eps ** 0.5
    last: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # per kind, the last point asked for and its values

    def kept(kind: str, x: np.ndarray, compute: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        if kind not in last or not np.array_equal(last[kind][0], x):
            last[kind] = (x.copy(), compute(x))  # x may be MINPACK's work array: copied
        return last[kind][1]

    def value(x: np.ndarray) -> np.ndarray:
        return kept("value", x, lambda x: residuals(x[None, :])[0])

    def differences(x: np.ndarray) -> np.ndarray:
        sign = (x >= 0).astype(float) * 2 - 1
        h = rel_step * sign * np.maximum(1.0, np.abs(x))
        shifted = np.repeat(x[None, :], x.size, axis=0)
        shifted[np.arange(x.size), np.arange(x.size)] = x + h
        return ((residuals(shifted) - value(x)) / ((x + h) - x)[:, None]).T

    def jacobian(x: np.ndarray) -> np.ndarray:
        return kept("jacobian", x, differences)

    x0 = np.asarray(x0, dtype=float)
    if not np.all(np.isfinite(value(x0))):
        msg = "Residuals are not finite in the initial point."
        raise ValueError(msg)
    x, _, info, _, status = leastsq(value, x0.copy(), Dfun=jacobian, full_output=True,
                                    ftol=ftol, xtol=xtol, gtol=LM_GTOL, maxfev=100 * x0.size if max_nfev is None else max_nfev,
                                    factor=100.0)
    f = info["fvec"]
    return OptimizeResult(x=x, cost=0.5 * np.dot(f, f), fun=f, nfev=info["nfev"], njev=info["njev"], status=status)


def refine_gaze_point(
    kin: PoolKinematics, name: str, start: np.ndarray, others: RowSpace, current: RowSpace
) -> np.ndarray | None:
    """The point gazed at by ``name`` that lets it and the rows of ``others`` explain the most motion, or None.

    For the true set and the true point q̇(t) lies in the stacked row space exactly (noiseless), so the point
    is refined by minimising the residual ∫‖P q̇‖² dt of ``others`` plus the gaze rows over it
    (Levenberg–Marquardt from ``start``). ``current`` is that row space with the gaze rows at ``start``; the
    refined point is returned only if it stays in front of the camera and at least halves the residual.
    """
    residuals = GazeRows(kin, name, others).residuals
    sol = least_squares_lm(residuals, start, xtol=1e-10, ftol=1e-12, max_nfev=60)
    if kin.camera_points(name, sol.x)[:, 2].min() > MIN_DEPTH and 2.0 * sol.cost < current.residual_norm():
        return sol.x
    return None


def refine_gaze_point_on_axis(kin: PoolKinematics, name: str, start: np.ndarray, others: RowSpace) -> np.ndarray | None:
    """:func:`refine_gaze_point` from the best of ``start`` and the points of the last optical axis at
    :data:`START_DEPTHS_M`, or None if that does not halve the residual at ``start``.

    Where joints at bounds hide most of the motion, the residual is small at points far from the true one, and the
    refinement from the image-path estimate stops in a local minimum (pink+limits, seed 2, motion 037: 5·10⁻⁷ of
    the motion there, 3·10⁻¹⁵ at the true point, which, as every converged gaze task's, lies on the last optical
    axis)."""
    residuals = GazeRows(kin, name, others).residuals
    rot_end, pos_end = kin.camera_rotations[name][-1], kin.camera_positions[name][-1]
    starts = np.array([start] + [pos_end + depth * rot_end[:, 2] for depth in START_DEPTHS_M])
    costs = np.sum(residuals(starts) ** 2, axis=1)
    sol = least_squares_lm(residuals, starts[int(np.argmin(costs))], xtol=1e-10, ftol=1e-12, max_nfev=60)
    if kin.camera_points(name, sol.x)[:, 2].min() > MIN_DEPTH and 4.0 * sol.cost < costs[0]:
        return sol.x
    return None


def diverged(kin: PoolKinematics, name: str, point: np.ndarray) -> bool:
    """Whether ``point``, gazed at by ``name``, is farther than :data:`DIVERGED_DEPTH_M` from the camera at every
    sample: not a fit but where Levenberg–Marquardt ends when the residual keeps falling as the point recedes (its
    gaze rows tend to the camera's rotation rows). Where joints at bounds hide most of the motion the image-path
    estimate ends there (pink+limits, seed 1, motion 049: 7·10⁷ m, the true point 2.9 m away on the last optical
    axis), and a refinement from it stays there."""
    return bool(kin.camera_points(name, point)[:, 2].min() > DIVERGED_DEPTH_M)


# [m] a gazed point this far away at every sample has diverged: 100 times the farthest start depth of the image-path
# fit (START_DEPTHS_M); the robot's gaze targets lie within a few metres (sot_sim's random stacks: 1-3 m ahead)
DIVERGED_DEPTH_M = 100.0 * START_DEPTHS_M[-1]


class GazeRows:
    """The row space ``others`` with the two rows of gaze task ``name`` added, as a function of the gazed point:
    the motion it leaves, P (q̇ − D c) at every sample (eq. 4, with the bounded fit of the regressors D), in
    coordinates that do not depend on the point, for Levenberg–Marquardt (:func:`refine_gaze_point`).

    The gaze rows are A = L(p) C, C the camera's Jacobian (6 × nv) and L(p) the twist part of the gaze Jacobian
    (2 × 6, :func:`~task_recognition.tasks.gaze_task.twist_jacobian`). So the directions they add to ``others``
    (projector P) lie in the span of K = P Cᵀ, whatever the point, and the columns X = P [q̇ D] of ``others`` in
    that of [K X]. One QR factorisation per sample, [K X] = [U Z] [[R, Y], [0, F]], made once per refinement,
    leaves a 6 × 2 problem per point: W = P Aᵀ = U (R Lᵀ), whose orthonormal directions U [q₁ q₂] come from
    Gram–Schmidt (twice) on R Lᵀ, and the columns left, [Y − q₁q₁ᵀY − q₂q₂ᵀY; F] in the basis [U Z] — an
    orthonormal basis, so the norms and the fit of the regressors are those of :meth:`RowSpace.added` (to
    round-off), and the residual has 6 + c entries per sample instead of nv (physics nominal: 3–5× less CPU per
    evaluation than the row space's Gram–Schmidt of the gaze rows against the whole basis).

    Where the rows are not independent of ``others`` at every sample (the test of
    :func:`.row_space.new_directions`: a squared Cholesky pivot at most :data:`.row_space.RANK_TOLERANCE` times
    ‖A‖²), the directions are those of its rank-revealing path, sample by sample (:func:`_directions`)."""

    def __init__(self, kin: PoolKinematics, name: str, others: RowSpace) -> None:
        self.kin, self.name, self.others = kin, name, others
        camera = kin.camera_jacobians[name]  # (T, 6, nv), locked joints' columns zeroed
        k = projected_off(others.basis, np.swapaxes(camera, 1, 2))  # K = P Cᵀ (T, nv, 6), as new_directions does
        self._basis, r = np.linalg.qr(np.concatenate([k, others.columns], axis=2))  # (T, nv, 6+c), (T, 6+c, 6+c)
        self._r, self._y, self._f = r[:, :6, :6], r[:, :6, 6:], r[:, 6:, 6:]
        self._camera_gram = camera @ np.swapaxes(camera, 1, 2)  # C Cᵀ (T, 6, 6): ‖A‖² = tr L C Cᵀ Lᵀ
        self._sqrt_w = np.sqrt(others.weights)[:, None]
        self._near: np.ndarray | None = None  # the last fit's coefficients (:meth:`_fit`)
        self._on_z = np.einsum("t,tki,tkj->ij", others.weights, self._f, self._f)  # Σ_t w_t Fᵀ F

    def residuals(self, points: np.ndarray) -> np.ndarray:
        """Points (B, 3) [m] -> √w_t P (q̇_t − D_t c) in the basis [U Z], flattened (B, T (6 + c))."""
        twist = self.kin.gaze_twist(self.name, points)  # (B, T, 2, 6)
        s = np.einsum("tij,btkj->btki", self._r, twist)  # (B, T, 2, 6): the columns of Uᵀ W = R Lᵀ
        scale = np.einsum("btki,tij,btkj->bt", twist, self._camera_gram, twist)  # ‖A‖²_F
        first, second = _directions(s[:, :, 0], s[:, :, 1], RANK_TOLERANCE * np.maximum(scale, 1e-300))
        y = self._y  # (T, 6, c): the columns on U, then without the new directions
        y = y - first[..., None] * np.einsum("bti,tic->btc", first, y)[..., None, :]
        y = y - second[..., None] * np.einsum("bti,btic->btc", second, y)[..., None, :]  # (B, T, 6, c)
        coefficients = self._fit(y)  # (B, m)
        if coefficients.shape[1]:
            on_u = y[..., 0] - (y[..., 1:] @ coefficients[:, None, :, None])[..., 0]
            on_z = self._f[None, :, :, 0] - np.einsum("tij,bj->bti", self._f[:, :, 1:], coefficients)
        else:
            on_u, on_z = y[..., 0], np.broadcast_to(self._f[None, :, :, 0], y.shape[:2] + (1,))
        return (np.concatenate([on_u, on_z], axis=2) * self._sqrt_w).reshape(points.shape[0], -1)

    def _fit(self, y: np.ndarray) -> np.ndarray:
        """The bounded fit c (B, m) of :meth:`RowSpace.coefficients` for the columns whose coordinates on U are ``y``
        (B, T, 6, 1+m) and on Z the point's own F (:meth:`__init__`)."""
        if y.shape[-1] == 1:
            return np.zeros((y.shape[0], 0))
        flat = y.reshape(y.shape[0], -1, y.shape[-1])  # (B, T 6, 1+m)
        weighted = (y * self.others.weights[:, None, None]).reshape(flat.shape)
        moments = np.swapaxes(weighted, 1, 2) @ flat + self._on_z  # Σ_t w_t Xᵀ X (B, 1+m, 1+m)
        if self._near is None:
            coefficients = regularised_residuals(moments, self.others.upper)[1]
        else:
            coefficients = regularised_residuals_near(moments, self.others.upper, self._near)[1]
        self._near = coefficients[0]  # (the steps of one refinement are near one another)
        return coefficients


def _directions(first: np.ndarray, second: np.ndarray, floor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal directions (..., T, 6) each of the span of ``first`` and ``second`` (..., T, 6) that
    :func:`.row_space.new_directions` keeps, zero for each it drops: both where the Cholesky pivots of their Gram
    matrix are above ``floor`` (..., T) at every sample (Gram–Schmidt twice); otherwise, at each sample, the
    eigenvectors of the Gram matrix whose eigenvalues are above ``floor`` (the rank-revealing path)."""
    a, b, c = np.sum(first * first, axis=-1), np.sum(first * second, axis=-1), np.sum(second * second, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        q1 = first / np.sqrt(a)[..., None]
        rest = second
        for _ in range(2):
            rest = rest - q1 * np.sum(q1 * rest, axis=-1, keepdims=True)
        pivot2 = np.sum(rest**2, axis=-1)
        q2 = rest / np.sqrt(pivot2)[..., None]
    independent = np.all((a > floor) & (pivot2 > floor), axis=-1)  # (...,): the Cholesky path
    if independent.all():
        return q1, q2
    mean, gap = 0.5 * (a + c), np.hypot(0.5 * (a - c), b)
    high, low = mean + gap, np.maximum(mean - gap, 0.0)  # eigenvalues of the Gram matrix
    v1, v2 = np.where(a >= c, high - c, b), np.where(a >= c, b, high - a)  # the eigenvector of ``high``
    with np.errstate(divide="ignore", invalid="ignore"):
        one = (first * v1[..., None] + second * v2[..., None]) / (np.hypot(v1, v2) * np.sqrt(high))[..., None]
    both = (low > floor)[..., None] | independent[..., None, None]
    q1 = np.where(both, q1, np.where((high > floor)[..., None], one, 0.0))
    return q1, np.where(both, q2, 0.0)
