"""Row spaces of stacked task Jacobians and the motion left in their null space (paper eq. 4).

The stack of tasks produces q̇(t) = Σᵢ (Jᵢ P^A_{i-1})⁺ (…), so q̇(t) lies in the row space of the stacked
Jacobians of the active tasks at every t (eq. 3). ``P^A q̇`` (P^A the projector onto the null space of the rows
of a set A) is the motion that A does not explain; ∫‖P^A q̇‖² dt is what both selection methods drive down.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numpy as np

RANK_TOLERANCE = 1e-9  # relative eigenvalue below which a direction is already in the row space


def regularised_residual(moments: np.ndarray, upper: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """min over 0 ≤ c ≤ upper of ∫‖r − D c‖² dt, and the minimiser c, from the moments M = ∫ [r D]ᵀ[r D] dt.

    ``moments`` is (1+m, 1+m) for the motion r and m global regressors D (the regularisation's columns, whose
    coefficients are constant along the motion: a gain). m = 0 is the plain ∫‖r‖² dt. See
    :func:`regularised_residuals` (the same for a batch of moments).
    """
    values, coefficients = regularised_residuals(moments[None], upper)
    return float(values[0]), coefficients[0]


def regularised_residuals(moments: np.ndarray, upper: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`regularised_residual` of each of a batch of moments (N, 1+m, 1+m): values (N,), minimisers (N, m).

    A box-constrained least squares in a few unknowns (m ≤ 5 with the pool's: θ, two posture references, two servo
    groups), solved exactly: the optimum is the stationary point of its free unknowns with the others at a bound,
    for one of the 3^m active sets (:func:`_active_sets`). All active sets of all moments are solved at once: for
    active set s, the free unknowns solve their block of the normal equations and the bound ones are identity rows,
    so one batched solve of (N, S, m, m) systems gives every candidate point; the best feasible one wins (the first
    of equal ones, the all-zero c before any other).
    """
    moments = np.asarray(moments, dtype=float)
    total = moments[:, 0, 0]
    n, m = moments.shape[0], moments.shape[1] - 1
    if m == 0:
        return np.maximum(total, 0.0), np.zeros((n, 0))
    b, c = moments[:, 1:, 0], moments[:, 1:, 1:]  # (N, m), (N, m, m)
    sets = _active_sets(m, tuple(np.inf if upper is None else float(x) for x in np.broadcast_to(upper, (m,))))
    diag_ok = ((np.diagonal(c, axis1=1, axis2=2) <= 0.0) @ sets.free.T) == 0  # (N, S): free diagonals > 0
    systems = c[:, None] * sets.outer + sets.bound_eye  # (N, S, m, m)
    if not diag_ok.all():
        systems[~diag_ok] = np.eye(m)  # skipped sets: any regular system
    rhs = sets.on * (b[:, None, :] - np.swapaxes(c @ sets.fixed.T, 1, 2)) + sets.fixed  # (N, S, m)
    try:
        coef = np.linalg.solve(systems, rhs[..., None])[..., 0]  # (N, S, m)
        solved = diag_ok
    except np.linalg.LinAlgError:  # a singular block somewhere: solve the systems one by one, skip the singular ones
        coef, solved = np.zeros(rhs.shape), np.zeros(diag_ok.shape, dtype=bool)
        for i, s in zip(*np.nonzero(diag_ok)):
            try:
                coef[i, s] = np.linalg.solve(systems[i, s], rhs[i, s])
                solved[i, s] = True
            except np.linalg.LinAlgError:
                pass
    outside = ((coef < 0.0) | (coef > sets.upper)) & sets.free  # (N, S, m)
    feasible = solved & ~outside.any(axis=2)
    values = total[:, None] - 2.0 * (coef @ b[:, :, None])[..., 0] + np.sum((coef @ c) * coef, axis=2)
    values = np.concatenate([total[:, None], np.where(feasible, values, np.inf)], axis=1)  # c = 0 first
    best = np.argmin(values, axis=1)  # the first of equal values
    coef = np.concatenate([np.zeros((n, 1, m)), coef], axis=1)
    return np.maximum(values[np.arange(n), best], 0.0), coef[np.arange(n), best]


def regularised_residuals_near(moments: np.ndarray, upper: np.ndarray | None, near: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`regularised_residuals`, each minimiser first sought on the active set of ``near`` (m,), a minimiser
    of similar moments: its unknowns at 0 or at their upper bound held there, the others solved for. Where the
    regressors' block of the moments is positive definite (its Cholesky factor exists), the problem is strictly
    convex, so a point that satisfies the Karush–Kuhn–Tucker conditions there (free unknowns within their bounds,
    the gradient pointing out of the box at the bound ones) is the minimiser the enumeration finds, to round-off;
    the moments where it does not are enumerated. For a sequence of fits whose active set rarely changes (the
    Levenberg–Marquardt steps of a gazed point, :class:`.gaze_point.GazeRows`): one solve instead of 3^m."""
    moments = np.asarray(moments, dtype=float)
    m = moments.shape[1] - 1
    b, c = moments[:, 1:, 0], moments[:, 1:, 1:]
    top = np.broadcast_to(np.inf if upper is None else np.asarray(upper, dtype=float), (m,))
    at_zero, at_top = near == 0.0, np.isfinite(top) & (near == top) & (top != 0.0)
    free = ~(at_zero | at_top)
    coefficients = np.broadcast_to(np.where(at_top, top, 0.0), b.shape).copy()
    try:
        np.linalg.cholesky(c)  # strictly convex (or LinAlgError)
        if free.any():
            rhs = b[:, free] - c[:, free][:, :, ~free] @ coefficients[0, ~free]
            coefficients[:, free] = np.linalg.solve(c[:, free][:, :, free], rhs[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return regularised_residuals(moments, upper)
    gradient = (c @ coefficients[..., None])[..., 0] - b  # ½ ∂/∂c of the residual
    inside = free & (coefficients >= 0.0) & (coefficients <= top)
    optimal = np.all(inside | (at_zero & (gradient >= 0.0)) | (at_top & (gradient <= 0.0)), axis=1)
    values = moments[:, 0, 0] - 2.0 * np.sum(coefficients * b, axis=1) + np.sum((coefficients[:, None, :] @ c)[:, 0] * coefficients, axis=1)
    if not optimal.all():
        values[~optimal], coefficients[~optimal] = regularised_residuals(moments[~optimal], upper)
    return np.maximum(values, 0.0), coefficients


@dataclass(frozen=True)
class _ActiveSets:
    """The active sets of :func:`regularised_residuals`, in a fixed order (S sets of m unknowns)."""

    free: np.ndarray  # (S, m) bool: the free unknowns
    on: np.ndarray  # (S, m) 1.0 for the free unknowns
    fixed: np.ndarray  # (S, m) the bound unknowns' values (0 or the upper bound), 0 for the free ones
    outer: np.ndarray  # (S, m, m) 1.0 in the free × free block
    bound_eye: np.ndarray  # (S, m, m) identity rows of the bound unknowns
    upper: np.ndarray  # (m,)


@functools.cache
def _active_sets(m: int, upper: tuple[float, ...]) -> _ActiveSets:
    """Every unknown free, at zero, or at its upper bound if finite — except all at zero (c = 0, the start)."""
    states = [s for s in itertools.product((0, 1, 2), repeat=m) if all(x != 2 or np.isfinite(upper[i]) for i, x in enumerate(s))]
    arr = np.array([s for s in states if any(x != 1 for x in s)], dtype=int)
    free = arr == 0
    on = free.astype(float)
    fixed = np.where(arr == 2, np.where(np.isfinite(upper), upper, 0.0), 0.0)
    bound_eye = (1.0 - on)[:, :, None] * np.eye(m)
    return _ActiveSets(free, on, fixed, on[:, :, None] * on[:, None, :], bound_eye, np.array(upper))


class RowSpace:
    """Orthonormal bases Q(t) (T, nv, r) of the row spaces of the selected Jacobians, and P q̇ (eq. 4).

    ``columns`` is [P q̇, P D] (T, nv, 1+m): the motion and the m global regressors D of a regularisation task
    (see :mod:`.regularisation`), whose coefficients c are constant along the motion and bounded
    (0 ≤ c ≤ ``upper``). ``residual`` is P (q̇ − D c) for the best such c — with m = 0, P^A(t) q̇(t), P^A the
    projector onto the null space of the selected rows. :meth:`added` returns a new row space (a row space is
    never changed in place): Gram–Schmidt of the new rows against Q, rank-revealing by an eigen-decomposition of
    the small k × k Gram matrix.
    """

    def __init__(
        self, velocities: np.ndarray, weights: np.ndarray, regressors: np.ndarray | None = None, upper: np.ndarray | None = None
    ) -> None:
        self.weights = weights
        self.upper = upper
        self.basis = np.zeros((velocities.shape[0], velocities.shape[1], 0))
        # what :meth:`reductions` computed per Jacobian, and the step from the row space this one extends
        self._parent: RowSpace | None = None
        self._directions = self._coords = None
        self._kept: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        extra = np.zeros(velocities.shape + (0,)) if regressors is None else regressors
        self._set_columns(np.concatenate([velocities[:, :, None], extra], axis=2))

    def _set_columns(self, columns: np.ndarray) -> None:
        self.columns = columns
        self._moments: np.ndarray | None = None  # the moments and the fit are computed on first use

    def _fit(self) -> None:
        """The moments of the columns and the regularised residual (on first use: not every row space of a
        chain is asked for its residual)."""
        if self._moments is None:
            self._moments = weighted_moments(self.weights, self.columns, self.columns)
            self._norm, self._coefficients = regularised_residual(self._moments, self.upper)

    @property
    def moments(self) -> np.ndarray:
        """∫ [P q̇, P D]ᵀ [P q̇, P D] dt (1+m, 1+m)."""
        self._fit()
        return self._moments

    @property
    def residual(self) -> np.ndarray:
        """P (q̇ − D c) (T, nv) with the best bounded c (:meth:`coefficients`)."""
        if self.columns.shape[2] == 1:
            return self.columns[:, :, 0]
        return self.columns[:, :, 0] - self.columns[:, :, 1:] @ self.coefficients()

    def coefficients(self) -> np.ndarray:
        """The regularisation's fitted coefficients c (m,)."""
        self._fit()
        return self._coefficients

    def residual_norm(self) -> float:
        """∫‖P (q̇ − D c)‖² dt (∫‖P q̇‖² dt without regularisation)."""
        self._fit()
        return self._norm

    def reductions(self, jacobians: list[np.ndarray]) -> np.ndarray:
        """How much ∫‖P (q̇ − D c)‖² dt would decrease if the rows of each of ``jacobians`` (T, k, nv) were
        projected out (one value per Jacobian).

        With W = (I − QQᵀ) Jᵀ and a column x ⊥ Q: Wᵀ x = J x and WᵀW = J Jᵀ − (JQ)(JQ)ᵀ, so the moments the new
        rows explain, (J x)ᵀ (WᵀW)⁺ (J y), need no explicit W. Directions already in the row space have
        (J x)·v = 0, so a Tikhonov term at the rank tolerance replaces the pseudo-inverse. J P Jᵀ and J P [q̇ D]
        are kept for the next row space of the chain (:meth:`_projections`).
        """
        moments = np.empty((len(jacobians),) + self.moments.shape)
        by_size: dict[int, list[int]] = {}
        for i, jacobian in enumerate(jacobians):  # Jacobians of one task dimension are handled together
            by_size.setdefault(jacobian.shape[1], []).append(i)
        for k, indices in by_size.items():
            gram, a, scale = self._projections([jacobians[i] for i in indices])
            gram = gram + (RANK_TOLERANCE * np.maximum(scale, 1e-300))[:, :, None, None] * np.eye(k)
            coords = np.linalg.solve(gram, a)
            c = a.shape[3]
            weighted = (a * self.weights[None, :, None, None]).reshape(len(indices), -1, c)
            moments[indices] = self.moments - np.swapaxes(weighted, 1, 2) @ coords.reshape(len(indices), -1, c)
        return self.residual_norm() - regularised_residuals(moments, self.upper)[0]

    def _projections(self, jacobians: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For n Jacobians J (T, k, nv) of one size: J P Jᵀ (n, T, k, k), J P [q̇ D] = J ``columns`` (n, T, k, 1+m)
        and tr J Jᵀ (n, T), kept per Jacobian (identity). A Jacobian the row space this one was extended from
        kept is downdated by the directions D it added: J P' Jᵀ = J P Jᵀ − (J D)(J D)ᵀ and J P' x = J P x −
        (J D)(Dᵀ x) (P' = P − D Dᵀ; the same values to round-off, at a cost in the k new directions instead of
        the r of the whole basis); the others are computed from the basis."""
        parent = self._parent
        known = parent is not None and all(id(j) in parent._kept for j in jacobians)
        jac = np.stack(jacobians)  # (n, T, k, nv)
        if known:
            kept = [parent._kept[id(j)] for j in jacobians]
            jd = jac @ self._directions  # (n, T, k, kd)
            gram = np.stack([g for _, g, _, _ in kept]) - jd @ np.swapaxes(jd, 2, 3)
            a = np.stack([x for _, _, x, _ in kept]) - jd @ self._coords
            scale = np.stack([t for _, _, _, t in kept])
        else:
            a = jac @ self.columns  # (n, T, k, 1+m)
            jjt = jac @ np.swapaxes(jac, 2, 3)  # (n, T, k, k)
            gram = jjt
            if self.basis.shape[2]:
                jq = jac @ self.basis  # (n, T, k, r)
                gram = gram - jq @ np.swapaxes(jq, 2, 3)
            scale = np.trace(jjt, axis1=2, axis2=3)  # (n, T)
        for i, j in enumerate(jacobians):  # the Jacobian itself is kept too: its id is not reused while it lives
            self._kept[id(j)] = (j, gram[i], a[i], scale[i])
        return gram, a, scale

    def added(self, jacobian: np.ndarray) -> "RowSpace":
        """A new row space with the rows of ``jacobian`` (T, k, nv) projected out (eq. 4)."""
        return self._extended(new_directions(self.basis, jacobian))

    def added_if_independent(self, jacobian: np.ndarray) -> "RowSpace | None":
        """:meth:`added`, or None when the rows of ``jacobian`` are not independent of the basis at every sample."""
        directions = new_directions(self.basis, jacobian, independent_only=True)
        return None if directions is None else self._extended(directions)

    def _extended(self, directions: np.ndarray) -> "RowSpace":
        """A new row space with the orthonormal ``directions`` (T, nv, k), orthogonal to the basis, added."""
        out = RowSpace.__new__(RowSpace)
        out.weights = self.weights
        out.upper = self.upper
        out.basis = np.concatenate([self.basis, directions], axis=2)
        coords, columns = _projected_out(self.columns, directions)
        out._set_columns(columns)
        out._parent, out._directions, out._coords, out._kept = self, directions, coords, {}
        return out


def _projected_out(columns: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The coordinates Dᵀ x (T, k, 1+m) of ``columns`` (T, nv, 1+m) on the orthonormal ``directions`` D (T, nv, k),
    and the columns with them projected out (T, nv, 1+m)."""
    coords = np.swapaxes(directions, -2, -1) @ columns
    return coords, columns - directions @ coords


def projected_off(basis: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The columns ``w`` (..., T, nv, k) with the orthonormal ``basis`` (T, nv, r) projected out, (I − Q Qᵀ) w at
    each sample, by Gram–Schmidt twice (twice is enough: Kahan–Parlett)."""
    if basis.shape[2]:
        basis_t = np.swapaxes(basis, 1, 2)
        for _ in range(2):
            w = w - basis @ (basis_t @ w)
    return w


def new_directions(basis: np.ndarray, jacobian: np.ndarray, independent_only: bool = False) -> np.ndarray | None:
    """Orthonormal directions (..., T, nv, k) that the rows of ``jacobian`` (..., T, k, nv) add to ``basis``
    (T, nv, r), each sample on its own (for each leading index of ``jacobian``: the same values as one at a time);
    with ``independent_only``, None unless the rows are independent of the basis at every sample (the Cholesky
    path: no rank-revealing eigen-decomposition)."""
    w = np.swapaxes(jacobian, -2, -1)  # (..., T, nv, k)
    scale = np.sum(w**2, axis=(-2, -1))  # (..., T)
    w = projected_off(basis, w)
    gram = np.swapaxes(w, -2, -1) @ w  # (..., T, k, k)
    floor = RANK_TOLERANCE * np.maximum(scale, 1e-300)  # (..., T)
    try:  # independent rows (the usual case): W L⁻ᵀ with G = L Lᵀ is orthonormal
        chol = np.linalg.cholesky(gram)
        if np.all(np.diagonal(chol, axis1=-2, axis2=-1) ** 2 > floor[..., None]):
            return w @ np.swapaxes(np.linalg.inv(chol), -2, -1)  # k × k inverses: cheaper than k × nv solves
    except np.linalg.LinAlgError:
        pass
    if independent_only:
        return None
    eigval, eigvec = np.linalg.eigh(gram)  # rank-revealing path: drop directions already in the basis
    keep = eigval > floor[..., None]
    inv_sqrt = np.where(keep, 1.0 / np.sqrt(np.where(keep, eigval, 1.0)), 0.0)
    return w @ (eigvec * inv_sqrt[..., None, :])


def weighted_moments(weights: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Σ_t w_t a_tᵀ b_t (i, j) for ``a`` (T, r, i) and ``b`` (T, r, j): one matrix product."""
    return (a * weights[:, None, None]).reshape(-1, a.shape[2]).T @ b.reshape(-1, b.shape[2])
