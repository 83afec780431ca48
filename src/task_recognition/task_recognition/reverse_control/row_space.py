"""Row spaces of stacked task Jacobians and the motion left in their null space (paper eq. 4).

The stack of tasks produces q̇(t) = Σᵢ (Jᵢ P^A_{i-1})⁺ (…), so q̇(t) lies in the row space of the stacked
Jacobians of the active tasks at every t (eq. 3). ``P^A q̇`` (P^A the projector onto the null space of the rows
of a set A) is the motion that A does not explain; ∫‖P^A q̇‖² dt is what both selection methods drive down.
"""

from __future__ import annotations

import numpy as np

RANK_TOLERANCE = 1e-9  # relative eigenvalue below which a direction is already in the row space
CHOLESKY_JITTER = 1e-13  # added to the unit-row Gram diagonal of the one-factorisation paths


class RowSpace:
    """Orthonormal bases Q(t) (T, nv, r) of the row spaces of the selected Jacobians, and P q̇ (eq. 4).

    ``residual`` is P^A(t) q̇(t) (T, nv) with P^A the projector onto the null space of the selected rows;
    :meth:`added` returns a new row space (a row space is never changed in place): Gram–Schmidt of the new
    rows against Q, rank-revealing by an eigen-decomposition of the small k × k Gram matrix.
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


def unit_row_gram(blocks: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The stacked rows of ``blocks`` (Jacobians (T, k_i, nv)) scaled to unit norm (T, m, nv), and their Gram
    matrix (T, m, m) with :data:`CHOLESKY_JITTER` on the diagonal."""
    jac = np.concatenate(blocks, axis=1)  # (T, m, nv)
    jac = jac / np.maximum(np.linalg.norm(jac, axis=2, keepdims=True), 1e-300)
    gram = jac @ np.swapaxes(jac, 1, 2)  # (T, m, m)
    gram[:, np.arange(gram.shape[1]), np.arange(gram.shape[1])] += CHOLESKY_JITTER
    return jac, gram


def prefix_residuals(
    velocities: np.ndarray, weights: np.ndarray, blocks: list[np.ndarray], noise_cov: np.ndarray
) -> tuple[list[float], float]:
    """∫‖P q̇‖² dt after projecting out each prefix of ``blocks`` (Jacobians (T, k_i, nv), in order; eq. 4), and
    the velocity noise expected in the complement of all of them (as :meth:`NoiseFloor.complement_noise`).

    One Cholesky factorisation G = L Lᵀ of the Gram matrix of all rows (rows scaled to unit norm) per sample:
    with y = L⁻¹ J q̇, the motion explained by the first j rows is Σ_{i≤j} yᵢ². Same values as adding the
    blocks one by one to a :class:`RowSpace`, at a fraction of the cost; used for reporting on every sample.
    Raises ``LinAlgError`` if rows are dependent somewhere (the caller falls back to :class:`RowSpace`).
    """
    jac, gram = unit_row_gram(blocks)
    chol = np.linalg.cholesky(gram)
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


def unique_contributions(velocities: np.ndarray, weights: np.ndarray, blocks: list[np.ndarray]) -> list[float]:
    """For each block after the first: how much ∫‖P q̇‖² dt rises when only that block is removed.

    With G the Gram matrix of all rows (unit rows), β = G⁻¹ J q̇ the least-squares coefficients and H = G⁻¹,
    removing block c raises the residual by β_cᵀ (H_cc)⁻¹ β_c at each sample — one inverse per sample for all
    blocks, instead of one row space per removal. Raises ``LinAlgError`` if the rows are dependent somewhere.
    """
    jac, gram = unit_row_gram(blocks)
    np.linalg.cholesky(gram)  # raises if rows are dependent somewhere
    inverse = np.linalg.inv(gram)
    beta = np.einsum("tij,tj->ti", inverse, np.einsum("tmn,tn->tm", jac, velocities))
    out, start = [], blocks[0].shape[1]
    for block in blocks[1:]:
        sl = slice(start, start + block.shape[1])
        b = beta[:, sl]
        h = inverse[:, sl, sl]
        out.append(float(np.sum(weights * np.einsum("tk,tk->t", b, np.linalg.solve(h, b[:, :, None])[:, :, 0]))))
        start += block.shape[1]
    return out
