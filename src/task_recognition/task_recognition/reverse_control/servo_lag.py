"""Servo lag as bounded global regressors of the row-space criterion, one per servo group (position servos).

The stack of tasks commands q̇_r(t), which lies in the row space of the active tasks (eq. 3); the robot's servos
track it and the measured q̇ lags behind. A position servo on joint j with reflected inertia I_j (link inertia
and rotor armature), stiffness k_j and damping ratio ζ, I_j q̈ = k_j (q_r − q) − d_j q̇, gives to first order

    q̇_r ≈ q̇ + τ_j q̈,   τ_j = d_j / k_j = 2 ζ √(I_j / k_j)

(once the servo tracks; until each joint has caught up from rest, :mod:`.transient`). The servo gains are
unknown; servos of one stiffness and damping ratio have time constants that scale as √I_j. A robot's servos come in
groups of one stiffness (``servo_lag: groups`` of the pool, by joint-name prefix; default one group): on Talos the
legs, which carry the robot, and the upper body, whose servos may be softer (the physics family's ``soft`` servos
divide the upper body's kp by 4, which doubles its time constants and leaves the legs'). So τ_j = τ_g s_j,
s_j = √(I_j / I_max,g) within group g (:func:`~task_recognition.pool.servo_profiles`), with one unknown τ_g per
group — the time constant of its servo of largest reflected inertia — constant along the motion and bounded,
0 ≤ τ_g ≤ τ_max (``servo_lag: max_time_constant_s`` of the pool). So the criterion becomes
∫‖P (q̇ + Σ_g τ_g S_g q̈)‖² dt minimised over the τ_g: the columns −S_g q̈ join the regularisation's global
regressors (:mod:`.regularisation`), with their bounds.

The bound is what keeps it from explaining a missing task: along a task's direction an exponential motion has
q̈ = −λ q̇, so an unbounded τ = 1/λ would absorb a whole missing task; with τ_max λ < 1 (pool gains up to
~3 s⁻¹, τ_max 0.1 s) the lag can remove at most a fraction of such a motion, and a motion with a task outside
the pool stays unexplained. Kinematic data (no servos) fit τ_g ≈ 0. One τ per group of servos, not one per joint:
a free per-joint lag would be nv unknowns, as many as a missing task needs.

The lag helps tell sets apart (forward gains, pruning, separation), but it never makes a motion *explained*: the
noise floor ε is that of exact kinematics, and a motion that reaches it only through a fitted lag is a
servo-tracked one, with model error. So the tests against ε that accept a set — the robust selection's (no
separation) and the report's ``explained`` — use the residual without the lag's columns
(:func:`residual_without_lag`). Without it a set covering the whole pool (every joint direction but a few) plus
the lag reached the numerical floor of a physics motion (nominal servos, seed 1, random 023 and 035) and was
reported explained.
"""

from __future__ import annotations

import numpy as np

from ..motion import Motion
from .row_space import regularised_residual


def lag_columns(motion: Motion, profiles: np.ndarray) -> np.ndarray:
    """The regressors −S_g q̈ (T, nv, groups) of the servo lag along ``motion``, one per servo group (``profiles``
    (groups, nv); q̈ the central difference of its velocities, the one-sided one at its ends)."""
    if motion.n_samples < 2:
        return np.zeros(motion.velocities.shape + (profiles.shape[0],))
    acceleration = np.gradient(motion.velocities, motion.times_s, axis=0)
    return -acceleration[:, :, None] * profiles.T[None]


def residual_without_lag(moments: np.ndarray, upper: np.ndarray, lags: int) -> float:
    """min over the bounded coefficients of ∫‖P (q̇ − D c)‖² dt with the lag's ``lags`` columns (the last of D)
    left out, from the moments (1+m, 1+m) of [P q̇, P D] (``upper`` (m,) the coefficients' bounds)."""
    kept = upper.size - lags
    return regularised_residual(moments[: 1 + kept, : 1 + kept], upper[:kept])[0]
