"""Servo lag as one bounded global regressor of the row-space criterion (a robot tracked by position servos).

The stack of tasks commands q̇_r(t), which lies in the row space of the active tasks (eq. 3); the robot's servos
track it and the measured q̇ lags behind. A position servo on joint j with reflected inertia I_j (link inertia
and rotor armature), stiffness k_j and damping ratio ζ, I_j q̈ = k_j (q_r − q) − d_j q̇, gives to first order

    q̇_r ≈ q̇ + τ_j q̈,   τ_j = d_j / k_j = 2 ζ √(I_j / k_j)

(the start-up transient — the reference at full speed, the robot at rest — is this lag too). The servo gains are
unknown; servos of one stiffness and damping ratio have time constants that scale as √I_j:
τ_j = τ s_j, s_j = √(I_j / I_max) (:func:`~task_recognition.pool.servo_profile`), with one unknown τ — the time constant of the
servo of largest reflected inertia — constant along the motion and bounded, 0 ≤ τ ≤ τ_max (``servo_lag:
max_time_constant_s`` of the pool). So the criterion becomes ∫‖P (q̇ + τ S q̈)‖² dt minimised over τ: the column
−S q̈ joins the regularisation's global regressors (:mod:`.regularisation`), with its bound.

The bound is what keeps it from explaining a missing task: along a task's direction an exponential motion has
q̈ = −λ q̇, so an unbounded τ = 1/λ would absorb a whole missing task; with τ_max λ < 1 (pool gains up to
~3 s⁻¹, τ_max 0.1 s) the lag can remove at most a fraction of such a motion, and a motion with a task outside
the pool stays unexplained. Kinematic data (no servos) fit τ ≈ 0. One τ, not one per joint: a free per-joint
lag would be nv unknowns, as many as a missing task needs.

The lag helps tell sets apart (forward gains, pruning, separation), but it never makes a motion *explained*: the
noise floor ε is that of exact kinematics, and a motion that reaches it only through a fitted lag is a
servo-tracked one, with model error. So the tests against ε that accept a set — the robust selection's (no
separation) and the report's ``explained`` — use the residual without the lag's column
(:func:`residual_without_lag`). Without it a set covering the whole pool (every joint direction but a few) plus
the lag reached the numerical floor of a physics motion (nominal servos, seed 1, random 023 and 035) and was
reported explained.
"""

from __future__ import annotations

import numpy as np

from ..motion import Motion
from .row_space import regularised_residual


def lag_column(motion: Motion, profile: np.ndarray) -> np.ndarray:
    """The regressor −S q̈ (T, nv) of the servo lag along ``motion`` (q̈ the central difference of its
    velocities, the one-sided one at its ends)."""
    if motion.n_samples < 2:
        return np.zeros_like(motion.velocities)
    return -np.gradient(motion.velocities, motion.times_s, axis=0) * profile


def residual_without_lag(moments: np.ndarray, upper: np.ndarray) -> float:
    """min over the bounded coefficients of ∫‖P (q̇ − D c)‖² dt with the lag's column (the last of D) left out,
    from the moments (1+m, 1+m) of [P q̇, P D] (``upper`` (m,) the coefficients' bounds)."""
    m = upper.size
    return regularised_residual(moments[:m, :m], upper[: m - 1])[0]
