"""One factorisation per sample of the stacked rows of a set of tasks, shared by every quantity of that set that
the row spaces of :mod:`.row_space` would give by one row space per prefix or per removal (eq. 4): the report's
residuals after each prefix (:func:`stack_fit`), the motion only each task explains (:func:`unique_contributions`,
:func:`sample_contributions`) and the residual and error fields left without each task
(:func:`residuals_from`). Rows are scaled to unit norm; G = L Lᵀ their Gram matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dtrtri

from .row_space import RANK_TOLERANCE, regularised_residuals, weighted_moments

CHOLESKY_JITTER = 1e-13  # added to the unit-row Gram diagonal of the one-factorisation paths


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


def lower_triangular_inverse(lower: np.ndarray) -> np.ndarray:
    """L⁻¹ of lower-triangular matrices L (T, m, m): LAPACK's triangular inverse ``dtrtri`` (≈ m³/3 flops, against
    the ≈ 8m³/3 of an LU inverse; numpy's batched linear algebra has no triangular inverse), sample by sample.
    Each Lᵀ of a copy of ``lower`` is handed over as the upper-triangular matrix it is, in the column-major order
    LAPACK reads, and inverted in place there ((Lᵀ)⁻¹ = (L⁻¹)ᵀ: the copy then holds L⁻¹), so no other copy is
    made on the way in or out; the result is exactly lower-triangular (the Cholesky factor's zeros above the
    diagonal are kept) and equal to the LU inverse to round-off. ``LinAlgError`` for a zero on the diagonal."""
    out = lower.copy()
    for k, upper in enumerate(np.swapaxes(out, 1, 2)):  # Lᵀ (F-ordered views of the C-ordered copy)
        inverse, info = dtrtri(upper, lower=0, overwrite_c=1)
        if info:
            raise np.linalg.LinAlgError(f"triangular factor singular at sample {k}")
        if inverse is not upper:  # the wrapper copied after all (another layout): write the inverse back
            upper[...] = inverse
    return out


def _columns(velocities: np.ndarray, regressors: np.ndarray | None) -> np.ndarray:
    """[q̇, D] (T, nv, 1+m)."""
    extra = np.zeros(velocities.shape + (0,)) if regressors is None else regressors
    return np.concatenate([velocities[:, :, None], extra], axis=2)


def fit_columns(velocities: np.ndarray, regressors: np.ndarray | None, errors: np.ndarray | None) -> np.ndarray:
    """[q̇, D, e₁ … e_K] (T, nv, 1+m+K): the motion, the regressors and the K velocity-error fields (K, T, nv)."""
    columns = _columns(velocities, regressors)
    return columns if errors is None else np.concatenate([columns, np.moveaxis(errors, 0, 2)], axis=2)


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
    noise_weights: np.ndarray | None = None,
) -> StackFit:
    """The :class:`StackFit` of the blocks of ``rows`` (in order), from their one factorisation per sample.

    With G = L Lᵀ the Gram matrix of all rows (rows scaled to unit norm) and Y = L⁻¹ J [q̇ D e₁ … e_K], the
    moments explained by the first j rows are Σ_{i≤j} yᵢ yᵢᵀ. Same values as adding the blocks one by one to a
    :class:`RowSpace`, at a fraction of the cost; used for reporting on every sample. The velocity noise left in
    the rows' complement is integrated with ``noise_weights`` (default ``weights``; :attr:`Motion.noise_weights_s`).
    """
    c = 1 + (0 if regressors is None else regressors.shape[2])
    every = fit_columns(velocities, regressors, errors)
    y = rows.chol_inverse @ (rows.rows @ every)  # (T, m, c + K)
    per_row = np.transpose(y * weights[:, None, None], (1, 2, 0)) @ np.swapaxes(y, 0, 1)  # Σ_t w_t yᵢ yᵢᵀ per row i
    explained = np.cumsum(per_row, axis=0)  # (m, c + K, c + K)
    total = weighted_moments(weights, every, every)
    ends = np.cumsum(rows.sizes) - 1
    left = total - explained[-1]
    values, coefficients = regularised_residuals(total[None, :c, :c] - explained[ends, :c, :c], upper)
    noise = 0.0
    if noise_cov.any():
        jac = rows.rows
        inside = np.trace(rows.inverse @ (jac @ noise_cov @ np.swapaxes(jac, 1, 2)), axis1=1, axis2=2)  # tr G⁻¹ J Σ Jᵀ
        noise = float(np.sum((weights if noise_weights is None else noise_weights) * (np.trace(noise_cov) - inside)))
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
    removed (the moments of :func:`moments_without_each` for the columns [q̇ D]).
    """
    return contributions_from(moments_without_each(rows, _columns(velocities, regressors), weights), upper)


def contributions_from(moments: np.ndarray, upper: np.ndarray | None = None) -> list[float]:
    """:func:`unique_contributions` from the :func:`moments_without_each` (1 + n, c', c') of columns [q̇ D …] whose
    first 1 + m are the motion and the m regressors ``upper`` bounds (any columns after them are left out)."""
    c = 1 + (0 if upper is None else len(upper))
    values = regularised_residuals(np.ascontiguousarray(moments[:, :c, :c]), upper)[0]
    return (values[1:] - values[0]).tolist()


def residuals_from(moments: np.ndarray, upper: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """For each block of the rows after the first, with only that block removed (projector P'): the residual
    ∫‖P' (q̇ − D c)‖² dt (n,) and, for each of the K velocity-error fields e after q̇ and the regressors D in the
    columns (:func:`fit_columns`), Σ_t w_t ‖P' e_t‖² (n, K) — what :meth:`NoiseFloor.outside` gives on the row
    space of the set without that block. From ``moments``, the :func:`moments_without_each` of those columns (the
    one factorisation, as :func:`unique_contributions`: the error fields are columns of the moments too);
    ``upper`` bounds the regressors' coefficients."""
    c = 1 + (0 if upper is None else len(upper))
    without = moments[1:]
    values = regularised_residuals(np.ascontiguousarray(without[:, :c, :c]), upper)[0]
    return values, np.diagonal(without[:, c:, c:], axis1=1, axis2=2)


def moments_without_each(rows: "RowFactorisation", columns: np.ndarray, weights: np.ndarray) -> np.ndarray:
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
        chol_inverse = lower_triangular_inverse(_cholesky(gram))
        return cls(jac, gram, chol_inverse, np.swapaxes(chol_inverse, 1, 2) @ chol_inverse, [b.shape[1] for b in blocks])

    def removals(self, projected: np.ndarray) -> "_Removals":
        """The :class:`_Removals` of the columns whose projections J C (T, m, c) are ``projected``."""
        return _Removals(self.inverse @ projected, self.inverse, self.sizes)


@dataclass
class _Removals:
    """B = G⁻¹ J C (T, m, c) and H = G⁻¹ (T, m, m); iterating gives, for each block after the first,
    (B_c, H_cc⁻¹ B_c): the coefficients its removal loses. The blocks of one size are solved in one batched
    call (the same LAPACK solve of each matrix as one call per block: the same values)."""

    beta: np.ndarray
    inverse: np.ndarray
    sizes: list[int]

    def __iter__(self):
        starts = np.cumsum(self.sizes)[:-1].tolist()  # of the blocks after the first
        by_size: dict[int, list[int]] = {}
        for start, size in zip(starts, self.sizes[1:]):
            by_size.setdefault(size, []).append(start)
        solved = {}
        for size, group in by_size.items():
            blocks = [slice(start, start + size) for start in group]
            h = np.stack([self.inverse[:, sl, sl] for sl in blocks])  # (n, T, k, k)
            b = np.stack([self.beta[:, sl] for sl in blocks])  # (n, T, k, c)
            solved.update(zip(group, zip(b, np.linalg.solve(h, b))))
        for start in starts:
            yield solved[start]
