"""The batched computations behind the analysis's speed give the values of the one-at-a-time ones they replace:
the Levenberg–Marquardt Jacobian with its shifted points in one call (scipy's 2-point scheme, bit for bit, no point
evaluated twice),
the residuals of row spaces added as one batch (bit for bit, also when one of them needs the rank-revealing path), reductions
downdated along a chain of row spaces (to round-off), and each
"set without one block" read from the set's one factorisation (to round-off), whose triangular inverse is
LAPACK's (to round-off)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from task_recognition.reverse_control.factorisation import (
    RowFactorisation,
    fit_columns,
    lower_triangular_inverse,
    moments_without_each,
    residuals_from,
)
from task_recognition.reverse_control.gaze_point import least_squares_lm
from task_recognition.reverse_control.row_space import RowSpace

RNG_SEED = 3


def test_lm_with_batched_forward_differences_is_scipys_two_point_lm_bit_for_bit() -> None:
    """Same steps, same Jacobians, so the same iterates: the solution and its cost are equal, not close."""
    times = np.linspace(0.0, 2.0, 40)
    target = 0.7 * np.exp(-1.9 * times) + 0.05 * np.sin(7.0 * times)  # not exactly of the model: a residual is left

    def residuals(x: np.ndarray) -> np.ndarray:  # (B, 3) -> (B, 40)
        return x[:, :1] * np.exp(-x[:, 1:2] * times) + x[:, 2:3] - target

    x0 = np.array([1.0, 0.5, -0.1])
    reference = least_squares(lambda x: residuals(x[None, :])[0], x0, jac="2-point", method="lm", xtol=1e-10)
    evaluated: list[tuple[float, ...]] = []
    batched = least_squares_lm(lambda x: evaluated.extend(map(tuple, x)) or residuals(x), x0, xtol=1e-10)
    assert reference.nfev > 5  # a real iteration, not a start at the optimum
    assert np.array_equal(batched.x, reference.x) and batched.cost == reference.cost
    # no point evaluated twice: the difference's base is the last value, leastsq's start checks are kept
    assert len(evaluated) == len(set(evaluated)) == batched.nfev + x0.size * batched.njev


def _space(rng: np.random.Generator, samples: int, nv: int, regressors: int = 0) -> RowSpace:
    """A row space of one 2-row Jacobian; with ``regressors`` (0 or 2), a motion that is partly theirs, 0.5 and 1.0
    times the first and the second (bounds 0.3 and none)."""
    weights = rng.uniform(0.5, 1.5, samples)
    velocities = rng.normal(size=(samples, nv))
    columns = upper = None
    if regressors:
        columns, upper = rng.normal(size=(samples, nv, regressors)), np.array([0.3, np.inf])
        velocities = 0.3 * velocities + columns @ np.array([0.5, 1.0])
    return RowSpace(velocities, weights, columns, upper).added(rng.normal(size=(samples, 2, nv)))


def test_residuals_of_row_spaces_added_as_one_batch_equal_those_added_one_by_one() -> None:
    """Bit for bit: with independent rows (one batch), when one Jacobian repeats rows already in the basis (the
    rank-revealing path of that one must not change the others'), and with bounded regressors (one batch of fits,
    a coefficient at its bound)."""
    rng = np.random.default_rng(RNG_SEED)
    for regressors in (0, 2):
        base = _space(rng, 30, 7, regressors)
        independent = [rng.normal(size=(30, 2, 7)) for _ in range(3)]
        dependent = np.swapaxes(base.basis, 1, 2)[:, :1] @ np.eye(7)  # a row of the basis itself, at every sample
        for jacobians in (independent, independent + [np.concatenate([dependent, rng.normal(size=(30, 1, 7))], axis=1)]):
            batched = base.residuals_added_each(np.stack(jacobians))
            singles = [base.added(j) for j in jacobians]
            assert np.array_equal(batched, np.array([single.residual for single in singles]))
        if regressors:  # the fits differ between the Jacobians, the first coefficient held at its bound
            coefficients = np.array([single.coefficients() for single in singles])
            assert np.all(coefficients[:, 0] == 0.3) and np.ptp(coefficients[:, 1]) > 0.0


def test_reductions_downdated_along_a_chain_equal_those_computed_from_the_basis() -> None:
    """A row space extended from one whose reductions were computed takes them over and downdates them by the
    directions it adds: the values equal those computed from its whole basis (to round-off), with regressors
    (bounded coefficients), candidates of two sizes, and the chain continued twice."""
    rng = np.random.default_rng(RNG_SEED)
    samples, nv = 30, 9
    weights = rng.uniform(0.5, 1.5, samples)
    regressors = rng.normal(size=(samples, nv, 2))
    jacobians = [rng.normal(size=(samples, k, nv)) for k in (2, 3, 2, 1, 3)]
    space = RowSpace(rng.normal(size=(samples, nv)), weights, regressors, np.array([1.0, np.inf]))
    space.reductions(jacobians)
    for added in (rng.normal(size=(samples, 2, nv)), rng.normal(size=(samples, 1, nv))):
        space = space.added(added)
        downdated = space.reductions(jacobians)
        assert space._parent is not None and all(id(j) in space._parent._kept for j in jacobians)  # the chain's path
        fresh = RowSpace.__new__(RowSpace)  # the same row space, its reductions from its own basis
        fresh.__dict__.update(space.__dict__, _parent=None, _kept={})
        np.testing.assert_allclose(downdated, fresh.reductions(jacobians), rtol=1e-9)


def test_residual_and_error_fields_without_each_block_equal_those_of_row_spaces_without_it() -> None:
    """For each block after the first (the support), removed alone: ∫‖P' q̇‖² dt and Σ w ‖P' e‖² of two error
    fields from the one factorisation equal those of the row space built from the other blocks."""
    rng = np.random.default_rng(RNG_SEED)
    samples, nv = 25, 10
    blocks = [rng.normal(size=(samples, k, nv)) for k in (3, 2, 3, 1)]
    velocities, weights = rng.normal(size=(samples, nv)), rng.uniform(0.5, 1.5, samples)
    errors = rng.normal(size=(2, samples, nv))
    moments = moments_without_each(RowFactorisation.of(blocks), fit_columns(velocities, None, errors), weights)
    values, outside = residuals_from(moments)
    for i in range(1, len(blocks)):
        space = RowSpace(velocities, weights)
        for block in blocks[:i] + blocks[i + 1:]:
            space = space.added(block)
        inside = np.einsum("tnk,etn->etk", space.basis, errors)
        expected = np.sum(weights * (np.sum(errors**2, axis=2) - np.sum(inside**2, axis=2)), axis=1)
        np.testing.assert_allclose(values[i - 1], space.residual_norm(), rtol=1e-9)
        np.testing.assert_allclose(outside[i - 1], expected, rtol=1e-9)


def test_triangular_inverse_in_place_is_lapacks_of_each_factor_bit_for_bit() -> None:
    """lower_triangular_inverse inverts a copy in place (speed): every matrix equals LAPACK's dtrtri of that factor
    alone, as a fresh copy, bit for bit, and the factors handed over are left as they were."""
    from scipy.linalg.lapack import dtrtri

    rng = np.random.default_rng(RNG_SEED)
    for m in (1, 6, 13, 27):
        rows = rng.normal(size=(9, m, m + 8))
        rows /= np.linalg.norm(rows, axis=2, keepdims=True)
        lower = np.linalg.cholesky(rows @ np.swapaxes(rows, 1, 2))
        before = lower.copy()
        inverse = lower_triangular_inverse(lower)
        one_by_one = np.array([dtrtri(np.array(l.T, order="F"), lower=0)[0].T for l in lower])
        assert np.array_equal(inverse.view(np.int64), one_by_one.view(np.int64))
        assert np.array_equal(lower, before)


def test_triangular_inverse_is_the_inverse_and_lower_triangular() -> None:
    """For small and large sizes, even and odd: L⁻¹ L = I to round-off,
    exact zeros above the diagonal, and the LU inverse's values to round-off (Cholesky factors of unit-row Gram
    matrices, as the factorisation makes them)."""
    rng = np.random.default_rng(RNG_SEED)
    for m in (1, 5, 12, 13, 33, 61):
        rows = rng.normal(size=(7, m, m + 8))
        rows /= np.linalg.norm(rows, axis=2, keepdims=True)
        lower = np.linalg.cholesky(rows @ np.swapaxes(rows, 1, 2))
        inverse = lower_triangular_inverse(lower)
        assert np.all(np.triu(inverse, 1) == 0.0)
        np.testing.assert_allclose(inverse @ lower, np.broadcast_to(np.eye(m), lower.shape), atol=1e-12)
        np.testing.assert_allclose(inverse, np.linalg.inv(lower), rtol=0, atol=1e-12 * np.abs(inverse).max())
