"""Row spaces of stacked task Jacobians and the motion left in their null space (paper eq. 4).

The stack of tasks produces q̇(t) = Σᵢ (Jᵢ P^A_{i-1})⁺ (…), so q̇(t) lies in the row space of the stacked
Jacobians of the active tasks at every t (eq. 3). ``P^A q̇`` (P^A the projector onto the null space of the rows
of a set A) is the motion that A does not explain; ∫‖P^A q̇‖² dt is what both selection methods drive down.
"""

from __future__ import annotations

import itertools

import numpy as np

RANK_TOLERANCE = 1e-9  # relative eigenvalue below which a direction is already in the row space
CHOLESKY_JITTER = 1e-13  # added to the unit-row Gram diagonal of the one-factorisation paths


def regularised_residual(moments: np.ndarray, upper: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """min over 0 ≤ c ≤ upper of ∫‖r − D c‖² dt, and the minimiser c, from the moments M = ∫ [r D]ᵀ[r D] dt.

    ``moments`` is (1+m, 1+m) for the motion r and m global regressors D (the regularisation's columns, whose
    coefficients are constant along the motion: a gain). A box-constrained least squares in m ≤ 3 unknowns,
    solved exactly: the optimum is the stationary point of its free unknowns with the others at a bound, for
    one of the 3^m active sets. m = 0 is the plain ∫‖r‖² dt.
    """
    total = float(moments[0, 0])
    m = moments.shape[0] - 1
    if m == 0:
        return max(total, 0.0), np.zeros(0)
    b, c = moments[1:, 0], moments[1:, 1:]
    ub = np.full(m, np.inf) if upper is None else np.asarray(upper, dtype=float)
    best_value, best = total, np.zeros(m)
    for states in itertools.product((0, 1, 2), repeat=m):  # free, at zero, at the upper bound
        if any(state == 2 and not np.isfinite(ub[i]) for i, state in enumerate(states)):
            continue
        coef = np.array([ub[i] if state == 2 else 0.0 for i, state in enumerate(states)])
        free = [i for i, state in enumerate(states) if state == 0]
        fixed = [i for i, state in enumerate(states) if state != 0]
        if free:
            block = c[np.ix_(free, free)]
            if not np.all(np.diag(block) > 0.0):
                continue
            rhs = b[free] - c[np.ix_(free, fixed)] @ coef[fixed]
            try:
                sol = np.linalg.solve(block, rhs)
            except np.linalg.LinAlgError:
                continue
            if np.any(sol < 0.0) or np.any(sol > ub[free]):
                continue
            coef[free] = sol
        value = total - 2.0 * float(coef @ b) + float(coef @ c @ coef)
        if value < best_value:
            best_value, best = value, coef
    return max(best_value, 0.0), best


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
        self.moments = np.einsum("t,tni,tnj->ij", self.weights, columns, columns)
        self._norm, self._coefficients = regularised_residual(self.moments, self.upper)

    @property
    def residual(self) -> np.ndarray:
        """P (q̇ − D c) (T, nv) with the best bounded c (:meth:`coefficients`)."""
        if self.columns.shape[2] == 1:
            return self.columns[:, :, 0]
        return self.columns[:, :, 0] - self.columns[:, :, 1:] @ self._coefficients

    def coefficients(self) -> np.ndarray:
        """The regularisation's fitted coefficients c (m,)."""
        return self._coefficients

    def residual_norm(self) -> float:
        """∫‖P (q̇ − D c)‖² dt (∫‖P q̇‖² dt without regularisation)."""
        return self._norm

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
        """How much ∫‖P (q̇ − D c)‖² dt would decrease if the rows of ``jacobian`` (T, k, nv) were projected out.

        With W = (I − QQᵀ) Jᵀ and a column x ⊥ Q: Wᵀ x = J x and WᵀW = J Jᵀ − (JQ)(JQ)ᵀ, so the moments the new
        rows explain, (J x)ᵀ (WᵀW)⁺ (J y), need no explicit W. Directions already in the row space have
        (J x)·v = 0, so a Tikhonov term at the rank tolerance replaces the pseudo-inverse.
        """
        a = np.einsum("tkn,tnc->tkc", jacobian, self.columns)  # (T, k, 1+m)
        jjt = jacobian @ np.swapaxes(jacobian, 1, 2)  # (T, k, k)
        gram = jjt
        if self.basis.shape[2]:
            jq = jacobian @ self.basis  # (T, k, r)
            gram = gram - jq @ np.swapaxes(jq, 1, 2)
        scale = np.trace(jjt, axis1=1, axis2=2)
        gram = gram + (RANK_TOLERANCE * np.maximum(scale, 1e-300))[:, None, None] * np.eye(gram.shape[1])
        coords = np.linalg.solve(gram, a)
        explained = np.einsum("t,tki,tkj->ij", self.weights, a, coords)
        return self._norm - regularised_residual(self.moments - explained, self.upper)[0]

    def added(self, jacobian: np.ndarray) -> "RowSpace":
        """A new row space with the rows of ``jacobian`` (T, k, nv) projected out (eq. 4)."""
        directions = self._new_directions(jacobian)
        out = RowSpace.__new__(RowSpace)
        out.weights = self.weights
        out.upper = self.upper
        out.basis = np.concatenate([self.basis, directions], axis=2)
        coords = np.einsum("tnk,tnc->tkc", directions, self.columns)
        out._set_columns(self.columns - np.einsum("tnk,tkc->tnc", directions, coords))
        return out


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


def prefix_residuals(
    velocities: np.ndarray,
    weights: np.ndarray,
    blocks: list[np.ndarray],
    noise_cov: np.ndarray,
    regressors: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> tuple[list[float], float, np.ndarray]:
    """∫‖P (q̇ − D c)‖² dt after projecting out each prefix of ``blocks`` (Jacobians (T, k_i, nv), in order;
    eq. 4), the velocity noise expected in the complement of all of them (as :meth:`NoiseFloor.complement_noise`),
    and the regularisation's coefficients c after all of them (see :class:`RowSpace` for D and c).

    One Cholesky factorisation G = L Lᵀ of the Gram matrix of all rows (rows scaled to unit norm) per sample:
    with Y = L⁻¹ J [q̇ D], the moments explained by the first j rows are Σ_{i≤j} yᵢ yᵢᵀ. Same values as adding
    the blocks one by one to a :class:`RowSpace`, at a fraction of the cost; used for reporting on every sample.
    Raises ``LinAlgError`` if rows are dependent somewhere (the caller falls back to :class:`RowSpace`).
    """
    jac, gram = unit_row_gram(blocks)
    chol = _cholesky(gram)
    columns = _columns(velocities, regressors)
    y = np.linalg.solve(chol, np.einsum("tmn,tnc->tmc", jac, columns))  # (T, m, 1+m')
    explained = np.cumsum(np.einsum("t,tmi,tmj->mij", weights, y, y), axis=0)  # (m, 1+m', 1+m')
    total = np.einsum("t,tni,tnj->ij", weights, columns, columns)
    ends = np.cumsum([b.shape[1] for b in blocks]) - 1
    fits = [regularised_residual(total - explained[e], upper) for e in ends]
    noise = 0.0
    if noise_cov.any():
        proj = np.linalg.solve(gram, jac @ noise_cov @ np.swapaxes(jac, 1, 2))  # G⁻¹ J Σ Jᵀ
        inside = np.trace(proj, axis1=1, axis2=2)
        noise = float(np.sum(weights * (np.trace(noise_cov) - inside)))
    return [f[0] for f in fits], noise, fits[-1][1]


def unique_contributions(
    velocities: np.ndarray,
    weights: np.ndarray,
    blocks: list[np.ndarray],
    regressors: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> list[float]:
    """For each block after the first: how much ∫‖P (q̇ − D c)‖² dt rises when only that block is removed.

    With G the Gram matrix of all rows (unit rows), B = G⁻¹ J [q̇ D] the least-squares coefficients and
    H = G⁻¹, removing block c lowers the explained moments by B_cᵀ (H_cc)⁻¹ B_c at each sample — one inverse
    per sample for all blocks, instead of one row space per removal. Raises ``LinAlgError`` if the rows are
    dependent somewhere.
    """
    jac, gram = unit_row_gram(blocks)
    _cholesky(gram)  # raises if rows are dependent somewhere
    inverse = np.linalg.inv(gram)
    columns = _columns(velocities, regressors)
    projected = np.einsum("tmn,tnc->tmc", jac, columns)  # (T, m, 1+m')
    beta = inverse @ projected
    total = np.einsum("t,tni,tnj->ij", weights, columns, columns)
    left = total - np.einsum("t,tmi,tmj->ij", weights, projected, beta)
    current = regularised_residual(left, upper)[0]
    out, start = [], blocks[0].shape[1]
    for block in blocks[1:]:
        sl = slice(start, start + block.shape[1])
        b = beta[:, sl]
        h = inverse[:, sl, sl]
        lost = np.einsum("t,tki,tkj->ij", weights, b, np.linalg.solve(h, b))
        out.append(regularised_residual(left + lost, upper)[0] - current)
        start += block.shape[1]
    return out
