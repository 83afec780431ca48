"""What both selection methods work on: the motion, the pool kinematics, the noise floor, and row spaces of
candidate sets (eq. 4), computed once per set of candidates."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..motion import Motion
from .candidates import Candidate, Candidates
from .discretisation import VelocityErrors
from .kinematics import PoolKinematics
from .noise_floor import NoiseFloor
from .regularisation import RegularisationColumns
from .factorisation import (
    RowFactorisation,
    StackFit,
    contributions_from,
    fit_columns,
    moments_without_each,
    residuals_from,
    sample_contributions,
    stack_fit,
)
from .row_space import RowSpace
from .servo_lag import residual_without_lag


class SelectionProblem:
    """One motion as sampled for an analysis, with its pool kinematics and noise floor.

    The row spaces it hands out are memoised, keyed by the :class:`Candidate` objects themselves (compared by
    identity): a candidate rebuilt with another gazed point is a new key, so a memoised row space is never
    stale and nothing needs invalidating. The memo is a cache of a pure function: results do not depend on it.
    """

    def __init__(
        self,
        motion: Motion,
        kin: PoolKinematics,
        epsilon: float | None,
        regularisation: RegularisationColumns | None = None,
        velocity_errors: VelocityErrors | None = None,
        shares_rows_with: "SelectionProblem | None" = None,
    ) -> None:
        self.motion, self.kin = motion, kin
        self.regularisation = regularisation
        self.weights = motion.weights_s
        self.motion_norm = motion.motion_norm()
        self.noise = NoiseFloor.of(motion, epsilon, velocity_errors)
        self._base: RowSpace | None = None
        # set by forward selection (.robust.forward) when it added a task to a set whose residual was below ε but
        # above the verdict's tolerance (noisy data): the set it ends with was chosen to pass the verdict
        self.went_on_below_epsilon = False
        self._spaces: dict[tuple[Candidate, ...], RowSpace] = {}
        self._without_each: dict[tuple[Candidate, ...], np.ndarray] = {}  # (:meth:`_moments_without_each`)
        self._refined: dict[tuple, np.ndarray | None] = {}  # (:meth:`refined_point`)
        # factorisations of the support and candidate rows (None: dependent rows), shared by the problems of one
        # motion and kinematics (``shares_rows_with``): they do not depend on the columns or the noise floor
        self._rows: dict[tuple[Candidate, ...], RowFactorisation | None] = (
            {} if shares_rows_with is None else shares_rows_with._rows
        )
        if shares_rows_with is not None and shares_rows_with.kin is not kin:
            msg = "problems share row factorisations only with the same kinematics"
            raise ValueError(msg)

    @property
    def base(self) -> RowSpace:
        """Row space of the support constraint alone (computed on first use)."""
        if self._base is None:
            reg = self.regularisation
            regressors, upper = (None, None) if reg is None else (reg.columns, reg.upper)
            self._base = RowSpace(self.motion.velocities, self.weights, regressors, upper).added(self.kin.support)
        return self._base

    def floor_residual(self, residual: float, moments: np.ndarray) -> float:
        """The residual that the noise floor accepts a set on: ``residual`` (of a row space or of the report's
        stack fit, ``moments`` its moments of [P q̇, P D]) without the servo lag's column when the regressors have
        it (:func:`.servo_lag.residual_without_lag`). A motion explained only through a fitted lag is not
        explained."""
        reg = self.regularisation
        if reg is None or not reg.lag:
            return residual
        return residual_without_lag(moments, reg.upper, reg.lags)

    def space_of(self, candidates: Candidates, names: list[str]) -> RowSpace:
        """Row space of the support and the tasks ``names`` of ``candidates`` (in that order; memoised per prefix)."""
        return self._space([candidates[n] for n in names])

    def _space(self, chain: list[Candidate]) -> RowSpace:
        key = tuple(chain)
        if key not in self._spaces:
            self._spaces[key] = self.base if not chain else self._space(chain[:-1]).added(chain[-1].jacobian)
        return self._spaces[key]

    def refined_point(
        self, candidates: Candidates, names: list[str], added: str, refine: Callable[[], np.ndarray | None],
        start: np.ndarray | None = None, kind: str = "choice",
    ) -> np.ndarray | None:
        """The gazed point ``refine()`` gives for gaze task ``added`` in the set ``names`` from ``start`` (default
        its gazed point; None: no better point), computed once per key: ``kind`` (which refinement), ``added``, the
        bytes of ``start`` and of its first estimate, and the :class:`Candidate` objects of the other tasks of
        ``names`` in order (by identity: a candidate rebuilt with another gazed point is a new key). ``refine``
        must depend on nothing else but this problem (the Levenberg–Marquardt fits of :func:`.robust.space_with`
        on the row space of those tasks): the selection asks for the same refinement again in the pruning passes
        and completions that follow and in separation's steps (physics nominal seed 0 random 000: 30 of 60)."""
        start = candidates.gaze_points[added] if start is None else start
        first = (candidates.estimates or {}).get(added)
        key = (kind, added, start.tobytes(), None if first is None else first.tobytes(),
               tuple(candidates[n] for n in names if n != added))
        if key not in self._refined:
            self._refined[key] = refine()
        return self._refined[key]

    def rows_of(self, candidates: Candidates, names: list[str]) -> RowFactorisation | None:
        """The :class:`RowFactorisation` of the support and the tasks ``names`` (in order), None if their rows are
        dependent somewhere (memoised)."""
        key = tuple(candidates[n] for n in names)
        if key not in self._rows:
            try:
                self._rows[key] = RowFactorisation.of([self.kin.support] + [c.jacobian for c in key])
            except np.linalg.LinAlgError:
                self._rows[key] = None
        return self._rows[key]

    def unique_contributions(self, candidates: Candidates, names: list[str]) -> dict[str, float]:
        """For each task of ``names``: R(names without it) − R(names), the motion only it explains
        (:func:`factorisation.contributions_from`; by one row space per removal if the rows are dependent)."""
        moments = self._moments_without_each(candidates, names)
        if moments is None:
            current = self.space_of(candidates, names).residual_norm()
            return {n: self.space_of(candidates, [m for m in names if m != n]).residual_norm() - current for n in names}
        reg = self.regularisation
        return dict(zip(names, contributions_from(moments, None if reg is None else reg.upper)))

    def floors_without_each(self, candidates: Candidates, names: list[str]) -> dict[str, tuple[float, float]] | None:
        """For each task of ``names``: the residual ∫‖P q̇‖² dt of the set without it and that set's noise floor
        ε (:meth:`NoiseFloor.epsilon`), from the one factorisation of ``names``
        (:func:`factorisation.residuals_from`) instead of one row space per removal. None when the rows are
        dependent, or for data with velocity noise (whose floor needs each set's own projector)."""
        if self.motion.velocity_noise_cov.any():
            return None
        moments = self._moments_without_each(candidates, names)
        if moments is None:
            return None
        reg, noise = self.regularisation, self.noise
        residuals, outside = residuals_from(moments, None if reg is None else reg.upper)
        return {n: (float(r), noise.epsilon_of_noise(0.0, noise.errors_beyond_noise(o, 0.0)))
                for n, r, o in zip(names, residuals, outside)}

    def _moments_without_each(self, candidates: Candidates, names: list[str]) -> np.ndarray | None:
        """:func:`factorisation.moments_without_each` of the columns [q̇ D e₁ … e_K] (:func:`fit_columns`: the
        motion, the regressors, the velocity-error fields) for the set ``names``, None if its rows are dependent
        (memoised: the unique contributions read its [q̇ D] block, the floors without each task all of it)."""
        key = tuple(candidates[n] for n in names)
        if key not in self._without_each:
            rows = self.rows_of(candidates, names)
            if rows is None:
                return None
            reg, errors = self.regularisation, self.noise.errors
            columns = fit_columns(self.motion.velocities, None if reg is None else reg.columns,
                                  None if errors is None else errors.fields)
            self._without_each[key] = moments_without_each(rows, columns, self.weights)
        return self._without_each[key]

    def sample_contributions(self, candidates: Candidates, names: list[str]) -> dict[str, np.ndarray]:
        """For each task of ``names``, at every sample: ‖P_{names without it} q̇‖² − ‖P_names q̇‖² (T,), the motion
        only it explains there (:func:`factorisation.sample_contributions`; by one row space per removal if the rows
        are dependent). Per-sample residuals are those of q̇ alone: for a problem without regularisation."""
        rows = self.rows_of(candidates, names)
        if rows is None:
            current = np.sum(self.space_of(candidates, names).residual ** 2, axis=1)
            return {n: np.sum(self.space_of(candidates, [m for m in names if m != n]).residual ** 2, axis=1) - current for n in names}
        return dict(zip(names, sample_contributions(rows, self.motion.velocities)))

    def stack_fit(self, candidates: Candidates, names: list[str]) -> StackFit:
        """The :class:`StackFit` of the support and the tasks ``names`` (in order) on this problem's samples
        (:func:`factorisation.stack_fit`, with the systematic velocity errors of the noise floor as its error fields;
        by one row space per prefix if the rows are dependent)."""
        motion, reg = self.motion, self.regularisation
        regressors, upper = (None, None) if reg is None else (reg.columns, reg.upper)
        errors = self.noise.errors
        rows = self.rows_of(candidates, names)
        if rows is not None:
            return stack_fit(rows, motion.velocities, self.weights, motion.velocity_noise_cov, regressors, upper,
                             None if errors is None else errors.fields, motion.noise_weights_s)
        spaces = [self.space_of(candidates, names[:k]) for k in range(len(names) + 1)]  # the rank-revealing path
        last = spaces[-1]
        unique = self.unique_contributions(candidates, names)
        outside = self.noise.outside(last)
        return StackFit([space.residual_norm() for space in spaces], last.moments, last.coefficients(),
                        self.noise.complement_noise(last), outside, [unique[n] for n in names])

    def sample_residuals(self, candidates: Candidates, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """At every sample, for the support and the tasks ``names``: the residual w_t ‖P q̇_t‖² (T,) and the part
        outside their rows of each systematic velocity-error field, w_t ‖P e_kt‖² (K, T) (as
        :meth:`.NoiseFloor.outside_per_sample`). Per-sample residuals are those of q̇ alone: for a problem without
        regularisation."""
        rows = self.rows_of(candidates, names)
        if rows is None:  # the rank-revealing path
            space = self.space_of(candidates, names)
            return self.weights * np.sum(space.residual**2, axis=1), self.noise.outside_per_sample(space)
        errors = self.noise.errors
        x = self.motion.velocities
        every = x[None] if errors is None else np.concatenate([x[None], errors.fields], axis=0)  # (1+K, T, nv)
        inside = rows.chol_inverse @ (rows.rows @ np.transpose(every, (1, 2, 0)))  # L⁻¹ J x (T, m, 1+K)
        left = self.weights * (np.sum(every**2, axis=2) - np.sum(inside**2, axis=1).T)  # ‖P x‖² = ‖x‖² − ‖L⁻¹ J x‖²
        return left[0], left[1:]
