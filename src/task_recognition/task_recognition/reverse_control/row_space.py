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
CHOLESKY_JITTER = 1e-13  # added to the unit-row Gram diagonal of the one-factorisation paths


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

    A box-constrained least squares in m ≤ 3 unknowns, solved exactly: the optimum is the stationary point of its
    free unknowns with the others at a bound, for one of the 3^m active sets (:func:`_active_sets`). All active
    sets of all moments are solved at once: for active set s, the free unknowns solve their block of the normal
    equations and the bound ones are identity rows, so one batched solve of (N, S, m, m) systems gives every
    candidate point; the best feasible one wins (the first of equal ones, the all-zero c before any other).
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
        (J x)·v = 0, so a Tikhonov term at the rank tolerance replaces the pseudo-inverse.
        """
        moments = np.empty((len(jacobians),) + self.moments.shape)
        by_size: dict[int, list[int]] = {}
        for i, jacobian in enumerate(jacobians):  # Jacobians of one task dimension are handled together
            by_size.setdefault(jacobian.shape[1], []).append(i)
        for k, indices in by_size.items():
            jac = np.stack([jacobians[i] for i in indices])  # (n, T, k, nv)
            a = jac @ self.columns  # (n, T, k, 1+m)
            jjt = jac @ np.swapaxes(jac, 2, 3)  # (n, T, k, k)
            gram = jjt
            if self.basis.shape[2]:
                jq = jac @ self.basis  # (n, T, k, r)
                gram = gram - jq @ np.swapaxes(jq, 2, 3)
            scale = np.trace(jjt, axis1=2, axis2=3)  # (n, T)
            gram = gram + (RANK_TOLERANCE * np.maximum(scale, 1e-300))[:, :, None, None] * np.eye(k)
            coords = np.linalg.solve(gram, a)
            c = a.shape[3]
            weighted = (a * self.weights[None, :, None, None]).reshape(len(indices), -1, c)
            moments[indices] = self.moments - np.swapaxes(weighted, 1, 2) @ coords.reshape(len(indices), -1, c)
        return self.residual_norm() - regularised_residuals(moments, self.upper)[0]

    def added(self, jacobian: np.ndarray) -> "RowSpace":
        """A new row space with the rows of ``jacobian`` (T, k, nv) projected out (eq. 4)."""
        return self._extended(new_directions(self.basis, jacobian))

    def added_each(self, jacobians: list[np.ndarray]) -> list["RowSpace"]:
        """``[self.added(j) for j in jacobians]``, with the same values: the Gram–Schmidt steps of all of them run
        as one batch (the basis repeated along the samples) when every one takes the independent-rows path, else
        one by one (the rank-revealing path of one must not change the others')."""
        count = len(jacobians)
        directions = new_directions(np.concatenate([self.basis] * count), np.concatenate(jacobians), independent_only=True)
        if directions is None:
            return [self.added(j) for j in jacobians]
        return [self._extended(d) for d in np.split(directions, count)]

    def _extended(self, directions: np.ndarray) -> "RowSpace":
        """A new row space with the orthonormal ``directions`` (T, nv, k), orthogonal to the basis, added."""
        out = RowSpace.__new__(RowSpace)
        out.weights = self.weights
        out.upper = self.upper
        out.basis = np.concatenate([self.basis, directions], axis=2)
        coords = np.swapaxes(directions, 1, 2) @ self.columns  # (T, k, 1+m)
        out._set_columns(self.columns - directions @ coords)
        return out


def new_directions(basis: np.ndarray, jacobian: np.ndarray, independent_only: bool = False) -> np.ndarray | None:
    """Orthonormal directions (T, nv, k) that the rows of ``jacobian`` (T, k, nv) add to ``basis`` (T, nv, r), each
    sample on its own; with ``independent_only``, None unless the rows are independent of the basis at every
    sample (the Cholesky path: no rank-revealing eigen-decomposition)."""
    w = np.swapaxes(jacobian, 1, 2)  # (T, nv, k)
    scale = np.sum(w**2, axis=(1, 2))  # (T,)
    if basis.shape[2]:
        basis_t = np.swapaxes(basis, 1, 2)
        for _ in range(2):  # twice is enough (Kahan–Parlett)
            w = w - basis @ (basis_t @ w)
    gram = np.swapaxes(w, 1, 2) @ w  # (T, k, k)
    floor = RANK_TOLERANCE * np.maximum(scale, 1e-300)  # (T,)
    try:  # independent rows (the usual case): W L⁻ᵀ with G = L Lᵀ is orthonormal
        chol = np.linalg.cholesky(gram)
        if np.all(np.diagonal(chol, axis1=1, axis2=2) ** 2 > floor[:, None]):
            return w @ np.swapaxes(np.linalg.inv(chol), 1, 2)  # k × k inverses: cheaper than k × nv solves
    except np.linalg.LinAlgError:
        pass
    if independent_only:
        return None
    eigval, eigvec = np.linalg.eigh(gram)  # rank-revealing path: drop directions already in the basis
    keep = eigval > floor[:, None]
    inv_sqrt = np.where(keep, 1.0 / np.sqrt(np.where(keep, eigval, 1.0)), 0.0)
    return w @ (eigvec * inv_sqrt[:, None, :])


def weighted_moments(weights: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Σ_t w_t a_tᵀ b_t (i, j) for ``a`` (T, r, i) and ``b`` (T, r, j): one matrix product."""
    return (a * weights[:, None, None]).reshape(-1, a.shape[2]).T @ b.reshape(-1, b.shape[2])


def unit_row_gram(blocks: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The stacked rows of ``blocks`` (Jacobians (T, k_i, nv)) scaled to unit norm (T, m, nv), and their Gram
    matrix (T, m, m) with :data:`CHOLESKY_JITTER` on the diagonal."""
    jac = np.concatenate(blocks, axis=1)  # (T, m, nv)
    jac = jac / np.maximum(np.linalg.norm(jac, axis=2, keepdims=True), 1e-300)
    gram = jac @ np.swapaxes(jac, 1, 2)  # (T, m, m)
    gram[:, np.arange(gram.shape[1]), np.arange(gram.shape[1])] += CHOLESKY_JITTER
    return jac, gram


def _cholesky(gram: np.ndarray) -> np.ndarray:
    """Cholesky factors of the unit-row Gram matrices (T, m, m); ``LinAlgError`` if the rows are dependent (to
    :data:`RANK_TOLERANCE`) at some sample — zero rows of joints at a bound, a conflict — where the one-inverse
    paths would lose their precision."""
    chol = np.linalg.cholesky(gram)
    if not np.all(np.diagonal(chol, axis1=1, axis2=2) ** 2 > RANK_TOLERANCE):
        raise np.linalg.LinAlgError("dependent rows")
    return chol


def _columns(velocities: np.ndarray, regressors: np.ndarray | None) -> np.ndarray:
    """[q̇, D] (T, nv, 1+m)."""
    extra = np.zeros(velocities.shape + (0,)) if regressors is None else regressors
    return np.concatenate([velocities[:, :, None], extra], axis=2)


@dataclass
class StackFit:
    """What the report of a set of tasks needs from its row spaces (eq. 4), on every sample.

    ``residual_norms`` are ∫‖P (q̇ − D c)‖² dt after each prefix of the blocks; ``moments`` (1+m, 1+m) those of
    [P q̇, P D] after all of them (as :attr:`RowSpace.moments`) and ``coefficients`` c there;
    ``complement_noise`` the velocity noise expected in their complement (as :meth:`NoiseFloor.complement_noise`);
    ``outside`` (K,) Σ_t w_t ‖P e_t‖² for each of K velocity-error fields e (e.g. δ of
    :meth:`NoiseFloor.discretisation`); ``unique`` the rise of the residual when only one block after the first is
    removed (:func:`unique_contributions`).
    """

    residual_norms: list[float]
    moments: np.ndarray
    coefficients: np.ndarray
    complement_noise: float
    outside: np.ndarray
    unique: list[float]


def stack_fit(
    rows: "RowFactorisation",
    velocities: np.ndarray,
    weights: np.ndarray,
    noise_cov: np.ndarray,
    regressors: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    errors: np.ndarray | None = None,
) -> StackFit:
    """The :class:`StackFit` of the blocks of ``rows`` (in order), from their one factorisation per sample.

    With G = L Lᵀ the Gram matrix of all rows (rows scaled to unit norm) and Y = L⁻¹ J [q̇ D e₁ … e_K], the
    moments explained by the first j rows are Σ_{i≤j} yᵢ yᵢᵀ. Same values as adding the blocks one by one to a
    :class:`RowSpace`, at a fraction of the cost; used for reporting on every sample.
    """
    columns = _columns(velocities, regressors)
    c = columns.shape[2]
    every = columns if errors is None else np.concatenate([columns, np.moveaxis(errors, 0, 2)], axis=2)
    y = rows.chol_inverse @ (rows.rows @ every)  # (T, m, c + K)
    explained = np.cumsum(np.einsum("t,tmi,tmj->mij", weights, y, y), axis=0)  # (m, c + K, c + K)
    total = weighted_moments(weights, every, every)
    ends = np.cumsum(rows.sizes) - 1
    left = total - explained[-1]
    values, coefficients = regularised_residuals(total[None, :c, :c] - explained[ends, :c, :c], upper)
    noise = 0.0
    if noise_cov.any():
        jac = rows.rows
        inside = np.trace(rows.inverse @ (jac @ noise_cov @ np.swapaxes(jac, 1, 2)), axis1=1, axis2=2)  # tr G⁻¹ J Σ Jᵀ
        noise = float(np.sum(weights * (np.trace(noise_cov) - inside)))
    unique = unique_contributions(rows, velocities, weights, regressors, upper)
    return StackFit(values.tolist(), left[:c, :c], coefficients[-1], noise, np.diagonal(left)[c:].copy(), unique)


def unique_contributions(
    rows: "RowFactorisation",
    velocities: np.ndarray,
    weights: np.ndarray,
    regressors: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> list[float]:
    """For each block of ``rows`` after the first: how much ∫‖P (q̇ − D c)‖² dt rises when only that block is
    removed (the moments of :func:`_moments_without_each` for the columns [q̇ D]).
    """
    values = regularised_residuals(_moments_without_each(rows, _columns(velocities, regressors), weights), upper)[0]
    return (values[1:] - values[0]).tolist()


def residuals_without_each(
    rows: "RowFactorisation",
    velocities: np.ndarray,
    weights: np.ndarray,
    errors: np.ndarray,
    regressors: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """For each block of ``rows`` after the first, with only that block removed (projector P'): the residual
    ∫‖P' (q̇ − D c)‖² dt (n,) and, for each of K velocity-error fields e (``errors`` (K, T, nv)), Σ_t w_t ‖P' e_t‖²
    (n, K) — what :meth:`NoiseFloor.outside` gives on the row space of the set without that block. From the one
    factorisation, as :func:`unique_contributions` (the error fields are columns of the moments too)."""
    columns = _columns(velocities, regressors)
    c = columns.shape[2]
    every = np.concatenate([columns, np.moveaxis(errors, 0, 2)], axis=2)  # [q̇ D e₁ … e_K] (T, nv, c + K)
    moments = _moments_without_each(rows, every, weights)[1:]
    values = regularised_residuals(np.ascontiguousarray(moments[:, :c, :c]), upper)[0]
    return values, np.diagonal(moments[:, c:, c:], axis1=1, axis2=2)


def _moments_without_each(rows: "RowFactorisation", columns: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Σ_t w_t (P C)ᵀ (P C) for the columns C (T, nv, c): with P the projector of all the blocks of ``rows``,
    then of all but each block after the first (1 + n, c, c).

    With G the Gram matrix of all rows (unit rows), B = G⁻¹ J C the least-squares coefficients and H = G⁻¹,
    removing block c lowers the explained moments by B_cᵀ (H_cc)⁻¹ B_c at each sample — one inverse per sample
    for all blocks, instead of one row space per removal."""
    projected = rows.rows @ columns  # (T, m, c)
    removals = rows.removals(projected)
    total = weighted_moments(weights, columns, columns)
    left = total - weighted_moments(weights, projected, removals.beta)
    return np.array([left] + [left + weighted_moments(weights, b, h_b) for b, h_b in removals])


def sample_contributions(rows: "RowFactorisation", velocities: np.ndarray) -> list[np.ndarray]:
    """For each block of ``rows`` after the first, at every sample: ‖P' q̇(t)‖² − ‖P q̇(t)‖² (T,), P the
    projector of all the blocks and P' that of all but this one — the motion only this block explains at each
    sample (eq. 4 for both sets; as :func:`unique_contributions`, without regressors and before integration)."""
    removals = rows.removals(rows.rows @ velocities[:, :, None])
    return [np.sum(b * h_b, axis=(1, 2)) for b, h_b in removals]


@dataclass(frozen=True)
class RowFactorisation:
    """The stacked rows of some blocks (Jacobians (T, k_i, nv)) scaled to unit norm (T, m, nv), with their Gram
    matrix G (T, m, m), L⁻¹ for G = L Lᵀ, and G⁻¹ = L⁻ᵀ L⁻¹: one factorisation per sample, shared by
    :func:`stack_fit`, :func:`unique_contributions` and :func:`sample_contributions`."""

    rows: np.ndarray
    gram: np.ndarray
    chol_inverse: np.ndarray
    inverse: np.ndarray
    sizes: list[int]

    @classmethod
    def of(cls, blocks: list[np.ndarray]) -> "RowFactorisation":
        """Factorise ``blocks``; ``LinAlgError`` if their rows are dependent somewhere (:func:`_cholesky`)."""
        jac, gram = unit_row_gram(blocks)
        chol_inverse = np.linalg.inv(_cholesky(gram))
        return cls(jac, gram, chol_inverse, np.swapaxes(chol_inverse, 1, 2) @ chol_inverse, [b.shape[1] for b in blocks])

    def removals(self, projected: np.ndarray) -> "_Removals":
        """The :class:`_Removals` of the columns whose projections J C (T, m, c) are ``projected``."""
        return _Removals(self.inverse @ projected, self.inverse, self.sizes)


@dataclass
class _Removals:
    """B = G⁻¹ J C (T, m, c) and H = G⁻¹ (T, m, m); iterating gives, for each block after the first,
    (B_c, H_cc⁻¹ B_c): the coefficients its removal loses."""

    beta: np.ndarray
    inverse: np.ndarray
    sizes: list[int]

    def __iter__(self):
        start = self.sizes[0]
        for size in self.sizes[1:]:
            sl = slice(start, start + size)
            b = self.beta[:, sl]
            yield b, np.linalg.solve(self.inverse[:, sl, sl], b)
            start += size
