"""When a residual motion is noise: the termination threshold ε and the significance of a task's contribution.

The paper sets ε by hand; here it is estimated from the data (:meth:`Motion.noise_energy_per_dof`, the
velocity-noise covariance, and the systematic velocity errors of :mod:`.discretisation`: forward differences
of exact data, smoothing bias and encoder quantisation of smoothed data), and ``RecognitionOptions.epsilon``
overrides it.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from ..motion import Motion
from .discretisation import VelocityErrors
from .row_space import RowSpace

# a task must explain this many times the noise energy of its dimensions. 4 while the velocity noise was counted
# with the centre smoothing filter only (~1.3-1.4 times less than it is on mocap motions of 2-5 s: the edges, see
# Motion.noise_scale): 3 keeps the threshold where it stood in noise actually present
NOISE_SIGNIFICANCE = 3.0
NOISE_FLOOR_FACTOR = 2.0  # ε = this many times the noise expected in the complement of the selected rows
NUMERICAL_FLOOR = 1e-6  # relative to ∫‖q̇‖² dt: round-off and integration drift of "noiseless" data
# ... and the round-off that exact data leave, relative to ∫‖q̇‖² dt: the floor of the verdict (NoiseFloor.certifies;
# NUMERICAL_FLOOR is the selection's margin above it). Tuning seed 0, the 13 kinematic families (20 motions each,
# paper 9): no right set leaves more than the systematic errors expected of its data (δ of forward differences,
# quantisation), and where those are below 10⁻⁹ of the motion the right sets leave at most 3·10⁻¹¹ of it; physics
# true sets leave 10⁻⁴–10⁻² (servo lag, start-up transient, rocking). Two decades above that round-off, two below
# the numerical floor
ROUND_OFF_FLOOR = 1e-8
# A motion is explained when what the tasks leave is at most this many times the noise and errors expected in
# their complement (ε's factor is NOISE_FLOOR_FACTOR, a margin for the selection's stopping rule: a residual
# between the two is motion no task of the pool is significant on, not noise). Tuned on the mocap family, seeds
# 0, 1, 2 (0.5 mm / 0.25°, 49 motions each), with the velocity noise of the smoothing's edge rows counted
# (Motion.noise_scale): the sets missing a task below the noise floor leave 1.095 (seed 1, 032), 1.099 (seed 1,
# 016), 1.112, 1.186 (seed 2), 1.22 (seed 0, 008) times the noise expected, the right sets up to 1.08 (seed 0),
# 1.10 (seed 1): the overlap is resolved toward never confidently wrong (right sets above it are flagged). It
# was 1.3 with the edges left out (right sets up to 1.22 on seed 0, two wrong sets of seed 1 and 2 within it).
EXPLAINED_TOLERANCE = 1.09


@dataclass(frozen=True)
class NoiseFloor:
    """Noise levels of one motion (as sampled for the analysis that uses them)."""

    weights: np.ndarray  # (T,) integration weights [s]
    noise_cov: np.ndarray  # (nv, nv) velocity-noise covariance
    per_dof: float  # expected ∫ n² dt along one unit direction
    floor: float  # numerical floor of ∫‖P q̇‖² dt
    user_epsilon: float | None  # the user's ε, if any
    errors: VelocityErrors | None = None  # systematic velocity errors (see .discretisation)
    smoothed: bool = False  # the motion was smoothed (its errors are estimates, counted as its noise is)
    noise_weights: np.ndarray | None = None  # (T,) integration weights of the velocity noise (Motion.noise_weights_s)
    round_off: float = 0.0  # what round-off leaves of ∫‖P q̇‖² dt in exact data (ROUND_OFF_FLOOR): the verdict's floor
    # what :meth:`_once` computed of each row space asked for while it lives, by method (a row space is never changed
    # in place; keyed by identity, weakly: a row space is not kept alive for it)
    _per_space: weakref.WeakKeyDictionary = field(default_factory=weakref.WeakKeyDictionary, init=False, repr=False,
                                                  compare=False)

    @classmethod
    def of(cls, motion: Motion, epsilon: float | None, errors: VelocityErrors | None = None) -> "NoiseFloor":
        """The floor of ``motion``; ``errors`` are the systematic velocity errors of the data as recorded
        (:func:`.discretisation.velocity_errors` of the full-rate motion, taken at ``motion``'s samples)."""
        floor = NUMERICAL_FLOOR * motion.motion_norm()
        return cls(motion.weights_s, motion.velocity_noise_cov, motion.noise_energy_per_dof(), floor, epsilon, errors,
                   motion.smoothed, motion.noise_weights_s, ROUND_OFF_FLOOR * motion.motion_norm())

    def outside(self, space: RowSpace) -> np.ndarray:
        """(K,) Σ_t w_t ‖P e_kt‖² for each systematic velocity-error field: its part outside ``space``'s rows."""
        return np.sum(self.outside_per_sample(space), axis=1)

    def outside_per_sample(self, space: RowSpace) -> np.ndarray:
        """(K, T) w_t ‖P e_kt‖² for each systematic velocity-error field at each sample (:meth:`outside`; computed
        once per row space: the selection asks for it of the same space several times)."""
        if self.errors is None:
            return np.zeros((0, self.weights.size))
        return self._once(space, self._outside_per_sample).copy()

    def _once(self, space: RowSpace, compute):
        """``compute(space)``, computed once per row space while it lives (the selection asks for the same quantity of
        the same space several times: its ε, the verdict and the significance tests)."""
        known = self._per_space.setdefault(space, {})
        name = compute.__name__
        if name not in known:
            known[name] = compute(space)
        return known[name]

    def _outside_per_sample(self, space: RowSpace) -> np.ndarray:
        """:meth:`outside_per_sample`, computed."""
        out = []
        for d in self.errors.fields:
            inside = np.einsum("tnk,tn->tk", space.basis, d) if space.basis.shape[2] else np.zeros((d.shape[0], 0))
            out.append(self.weights * (np.sum(d**2, axis=1) - np.sum(inside**2, axis=1)))
        return np.asarray(out).reshape(-1, self.weights.size)

    def discretisation(self, space: RowSpace) -> float:
        """The systematic velocity errors expected outside ``space``'s rows (:meth:`errors_beyond_noise`)."""
        return self.errors_beyond_noise(self.outside(space), self.complement_noise(space))

    def errors_beyond_noise(self, outside: np.ndarray, complement_noise: float) -> float:
        """Σ_k max(0, O_k − s_k N): the error fields' parts O_k outside the selected rows, each less the velocity
        noise it carries (s_k times the complement noise N)."""
        if self.errors is None or not len(outside):
            return 0.0
        return float(sum(max(0.0, float(o) - float(share) * complement_noise)
                         for o, share in zip(outside, self.errors.noise_share)))

    def complement_noise(self, space: RowSpace | None = None) -> float:
        """Expected ∫‖P n‖² dt of the velocity noise n left in the complement of ``space``'s row space (None:
        no rows, the whole tangent space): Σ_t w_t (tr Σ − Σ_j q_jᵀ Σ q_j), with Σ the estimated velocity-noise
        covariance, w_t the noise's weights (larger within half a smoothing window of either end). Computed once per
        row space."""
        if space is None or not self.noise_cov.any():
            return self._complement_noise(space)
        return self._once(space, self._complement_noise)

    def _complement_noise(self, space: RowSpace | None) -> float:
        """:meth:`complement_noise`, computed."""
        cov = self.noise_cov
        if not cov.any():
            return 0.0
        rows = space is not None and space.basis.shape[2]
        inside = np.sum(space.basis * (cov @ space.basis), axis=(1, 2)) if rows else 0.0
        weights = self.weights if self.noise_weights is None else self.noise_weights
        return float(np.sum(weights * (np.trace(cov) - inside)))

    def epsilon(self, space: RowSpace) -> float:
        """Noise floor of ∫‖P q̇‖² dt for the current row space: the noise and the discretisation error expected
        in its complement."""
        return self.epsilon_of_noise(self.complement_noise(space), self.discretisation(space))

    def epsilon_of_noise(self, complement_noise: float, discretisation: float = 0.0) -> float:
        """ε from the noise and the systematic errors expected in the complement of the selected rows (or the
        user's ε): :data:`NOISE_FLOOR_FACTOR` times the noise, and times the errors of smoothed data (estimates
        from noisy data, like the noise; those of exact data, δ of forward differences, already overestimate)."""
        if self.user_epsilon is not None:
            return self.user_epsilon
        # estimated errors of smoothed data count as noise (:meth:`_error_factor`)
        return NOISE_FLOOR_FACTOR * complement_noise + self._error_factor() * discretisation + self.floor

    def explains(self, residual: float, complement_noise: float, discretisation: float = 0.0) -> bool:
        """Whether a residual ∫‖P q̇‖² dt is the noise and the systematic errors expected in the complement of the
        selected rows (within :data:`EXPLAINED_TOLERANCE`) and below ε (:meth:`epsilon_of_noise`): the selection's
        stopping rule. For exact data (no noise) this is ε itself; for smoothed data it is tighter than ε: a task
        whose share is below ε but above the noise leaves a residual above the noise (mocap, seed 1: four such
        motions were reported explained with a task missing)."""
        return self._within(residual, complement_noise, discretisation, self.floor)

    def certifies(self, residual: float, complement_noise: float, discretisation: float = 0.0) -> bool:
        """The verdict ``explained`` of a result: :meth:`explains`, with the round-off that exact data leave
        (:data:`ROUND_OFF_FLOOR`) in place of the selection's margin :data:`NUMERICAL_FLOOR`. A residual between
        the two is motion that no task of the pool is significant on but that the data's errors do not account
        for: model error that the tasks chosen absorb. Physics nominal seed 1 random 090 (noise-free, servo-tracked)
        was reported explained with ``head`` for ``gaze``, leaving 5.4·10⁻⁷ of its motion, and a smooth 1 mrad bump
        on an arm joint that no task moves made sot_sim's motion 4b {com, head, left_screw, two_feet}, explained."""
        return self._within(residual, complement_noise, discretisation, self.round_off)

    def _within(self, residual: float, complement_noise: float, discretisation: float, floor: float) -> bool:
        """``residual`` ≤ ε and ≤ :data:`EXPLAINED_TOLERANCE` × (the noise and errors expected, plus ``floor``)."""
        epsilon = self.epsilon_of_noise(complement_noise, discretisation)
        if self.user_epsilon is not None:
            return residual <= epsilon
        expected = complement_noise + discretisation + floor  # ε with its margin factors at 1
        return residual <= min(epsilon, EXPLAINED_TOLERANCE * expected)

    def explained(self, space: RowSpace) -> bool:
        """:meth:`explains` for the residual of ``space`` and the noise and errors expected in its complement."""
        complement = self.complement_noise(space)
        return self.explains(space.residual_norm(), complement, self.errors_beyond_noise(self.outside(space), complement))

    def significant(self, reduction: float, dim: int, errors_taken: float = 0.0) -> bool:
        """Whether a task explains more motion than noise along ``dim`` directions would, plus ``errors_taken``:
        the systematic velocity errors its rows take from the residual (:meth:`errors_taken`)."""
        return reduction > NOISE_SIGNIFICANCE * dim * self.per_dof + self.floor + errors_taken

    def significant_rows(self, reduction: float, without: RowSpace, with_rows: RowSpace) -> bool:
        """Whether the rows that ``with_rows`` has beyond ``without`` explain more motion (``reduction``) than
        :data:`NOISE_SIGNIFICANCE` times the velocity noise expected in them, read from the noise covariance along
        those rows (:meth:`complement_noise`) rather than the mean over all coordinates of :meth:`significant`:
        a hand task's rows lie along the arm, whose noise is above the mean (mocap 1 mm seed 1, paper 5b: the right
        arm's σ² 1.29 times the mean; right_screw was kept over right_grab, explained, with NOISE_SIGNIFICANCE up to
        3.5 in the test by the mean, not at 4)."""
        rows_noise = max(0.0, self.complement_noise(without) - self.complement_noise(with_rows))
        return reduction > NOISE_SIGNIFICANCE * rows_noise + self.floor

    def errors_taken(self, without: RowSpace, with_rows: RowSpace, dim: int) -> float:
        """The systematic velocity errors that the ``dim`` rows added from ``without`` to ``with_rows`` explain:
        Σ_k max(0, T_k − s_k · dim · n₁), T_k = O_k(without) − O_k(with_rows) the part of field k the new rows
        take, less the velocity noise it carries along them (s_k times the noise of ``dim`` directions, n₁ per
        direction), counted as ε counts the errors (:meth:`epsilon_of_noise`).

        A residual that is error only (the true tasks selected) loses exactly its part in a spurious task's rows
        when that task is added: the share of the motion such a task explains is then an error of the data,
        however far above the white-noise level it is (quantised encoders, the smoothing bias at a motion's
        start, δ of forward differences)."""
        if self.errors is None:
            return 0.0
        taken = self.outside(without) - self.outside(with_rows)
        return self._error_factor() * self.errors_beyond_noise(taken, dim * self.per_dof)

    def error_bound(self) -> float:
        """An upper bound of :meth:`errors_taken` for any rows: every field's whole energy (no row space needed)."""
        if self.errors is None:
            return 0.0
        return self._error_factor() * float(np.sum(self.weights[None, :, None] * self.errors.fields**2))

    def _error_factor(self) -> float:
        """How many times the systematic errors count (:meth:`epsilon_of_noise`)."""
        return NOISE_FLOOR_FACTOR if self.smoothed else 1.0
