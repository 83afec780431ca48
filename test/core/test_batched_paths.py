"""The batched computations behind the analysis's speed give the values of the one-at-a-time ones they replace:
the Levenberg–Marquardt Jacobian with its shifted points in one call (scipy's 2-point scheme, bit for bit, no point
evaluated twice),
the gazed point's residuals in a basis of their own (the norms of the row space with the gaze rows added, to round-off, also where
its rank-revealing path drops rows), reductions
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
from task_recognition.reverse_control.gaze_point import GazeRows, least_squares_lm
from task_recognition.reverse_control.kinematics import PoolKinematics
from task_recognition.reverse_control.row_space import RowSpace, regularised_residuals, regularised_residuals_near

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


def _gaze_kinematics(rng: np.random.Generator, samples: int, nv: int) -> PoolKinematics:
    """Kinematics of one gaze task ``gaze``: random camera placements (rotations by QR) and Jacobians."""
    rotations = np.linalg.qr(rng.normal(size=(samples, 3, 3)))[0]
    return PoolKinematics({}, {}, {}, {"gaze": rotations}, {"gaze": rng.normal(size=(samples, 3))},
                          {"gaze": rng.normal(size=(samples, 6, nv))})


def test_gaze_rows_residuals_have_the_norms_of_the_row_space_with_the_gaze_rows_added() -> None:
    """The Levenberg–Marquardt residual of a gazed point (:class:`GazeRows`, in a basis of its own) has, at every
    sample, the norm of ``others.added(gaze Jacobian).residual`` weighted by √w (to round-off): for rows independent
    of ``others``; for rows dependent on them at some samples, both rows or one (the rank-revealing path there); and
    with bounded regressors (one coefficient held at its bound)."""
    rng = np.random.default_rng(RNG_SEED)
    samples, nv = 30, 9
    for regressors in (0, 2):
        weights = rng.uniform(0.5, 1.5, samples)
        velocities = rng.normal(size=(samples, nv))
        columns = upper = None
        if regressors:
            columns, upper = rng.normal(size=(samples, nv, regressors)), np.array([0.3, np.inf])
            velocities = 0.3 * velocities + columns @ np.array([0.5, 1.0])
        others = RowSpace(velocities, weights, columns, upper).added(rng.normal(size=(samples, 2, nv)))
        kin = _gaze_kinematics(rng, samples, nv)
        camera = kin.camera_jacobians["gaze"]
        in_rows = np.swapaxes(others.basis, 1, 2)  # rows of the basis: already explained
        camera[:3, :3], camera[:3, 3:] = 0.0, rng.normal(size=(3, 3, 2)) @ in_rows[:3]  # samples 0-2: in the basis
        camera[3:5, :5], camera[3:5, 5] = 0.0, rng.normal(size=(2, nv))  # samples 3-4: one new direction (ω_z)
        ahead = np.array([[0.1, -0.2, 1.5], [0.3, 0.1, 2.5]])  # in the first camera frame [m]
        points = kin.camera_positions["gaze"][0] + ahead @ kin.camera_rotations["gaze"][0].T
        left = GazeRows(kin, "gaze", others).residuals(points).reshape(len(points), samples, -1)
        for point, mine in zip(points, left):
            added = others.added(kin.gaze_jacobian("gaze", point))
            expected = weights * np.sum(added.residual**2, axis=1)
            np.testing.assert_allclose(np.sum(mine**2, axis=1), expected, rtol=1e-9, atol=1e-12 * expected.max())
            assert added.basis.shape[2] == others.basis.shape[2] + 2  # (the eigen path's zero directions included)
            # samples 0-2: the gaze rows add nothing, the motion left is that of ``others`` (with the new fit's c)
            unchanged = others.columns[:3, :, 0] - others.columns[:3, :, 1:] @ added.coefficients()
            np.testing.assert_allclose(np.sum(mine[:3] ** 2, axis=1), weights[:3] * np.sum(unchanged**2, axis=1), rtol=1e-9)
        if regressors:
            assert added.coefficients()[0] == 0.3


def test_bounded_fit_from_a_nearby_active_set_is_the_enumerations() -> None:
    """The bounded fit tried first on the active set of a nearby minimiser gives the enumeration's minimiser and value
    (to round-off) whatever that set is: the minimiser's own (certified by its optimality conditions), a wrong one
    (enumerated then), and moments whose regressor block is singular (enumerated: no unique minimiser)."""
    rng = np.random.default_rng(RNG_SEED)
    upper = np.array([0.3, np.inf, 1.0, np.inf])
    d = rng.normal(size=(60, 4))
    moments = []
    for truth in ([0.5, -1.0, 0.4, 2.0], [0.1, 0.2, 2.0, -0.5], [0.0, 0.0, 0.0, 0.0], [0.2, 0.5, 0.5, 1.0]):
        x = np.column_stack([d @ np.array(truth) + 0.1 * rng.normal(size=60), d])
        moments.append(x.T @ x)
    moments = np.array(moments)
    values, coefficients = regularised_residuals(moments, upper)
    assert np.any(coefficients == 0.3) and np.any(coefficients == 0.0) and np.any((coefficients > 0) & (coefficients < 0.3))
    for near in (coefficients[0], coefficients[1], np.zeros(4), np.array([0.3, 1.0, 1.0, 5.0])):
        near_values, near_coefficients = regularised_residuals_near(moments, upper, near)
        np.testing.assert_allclose(near_values, values, rtol=1e-10)
        np.testing.assert_allclose(near_coefficients, coefficients, rtol=1e-9, atol=1e-12)
    singular = moments.copy()
    singular[:, :, 4] = singular[:, 4, :] = 0.0  # a regressor that is zero along the motion
    np.testing.assert_array_equal(regularised_residuals_near(singular, upper, coefficients[0])[1],
                                  regularised_residuals(singular, upper)[1])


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
