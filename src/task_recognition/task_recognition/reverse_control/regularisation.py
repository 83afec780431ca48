"""The regularisation task (posture) as global regressors of the row-space criterion.

A posture task e_p = q_a − q*_a (Jacobian J_p: the controlled actuated joints) with an unknown gain λ ≥ 0, at the
lowest level of a stack of tasks or as a low-weight term of a weighted QP, leaves the optimality condition of
its least squares:

    J_pᵀ (J_p q̇ + λ e_p) ∈ row space of the tasks above (or beside) it, at every t

— for the stack, because q̇ minimises ‖J_p q̇ + λ e_p‖ over the null space N of the tasks above
((J_p N)ᵀ(J_p q̇ + λ e_p) = 0); for a QP min Σ wᵢ‖Jᵢ q̇ − ė*ᵢ‖² + w_p‖J_p q̇ + λ e_p‖² + δ‖q̇‖², from its
stationarity, with λ scaled by w_p / (w_p + δ). Since J_pᵀ J_p q̇ = q̇ − F, F = (I − J_pᵀJ_p) q̇ the motion the
posture does not cover (the free flyer), the condition reads

    q̇ − θ F − λ (−J_pᵀ e_p) ∈ row space,   θ ∈ [0, 1], λ ≥ 0 constant along the motion

(θ = w_p / (w_p + δ): 0 without a posture task, where q̇ itself is in the row space, 1 with one). So the
regularisation adds two *global* unknowns, not rows per sample: it explains the posture's pull without being able
to absorb the motion of a missing task. One column −J_pᵀ e_p per reference posture (the first sample, named SRDF
states) lets the data say which reference is pulled toward.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..configuration import Configuration
from ..motion import Motion
from ..pool import FIRST_SAMPLE, Regularisation, TaskPool
from .servo_lag import lag_columns

SAME_POSTURE_RAD = 1e-9  # a named reference this close to the first sample is the same reference


@dataclass(frozen=True)
class RegularisationColumns:
    """Global regressors D (T, nv, m) along a motion, their bounds and what each one is: the posture's, then
    the servo lag's (:mod:`.servo_lag`).

    With a posture (``name`` not None), column 0 is F (θ ∈ [0, 1]) and columns 1.. are −J_pᵀ e_p for each
    reference (gain λ ≥ 0); the last ``lags`` columns are −S_g q̈, one per servo group (time constant
    τ_g ∈ [0, τ_max])."""

    name: str | None
    columns: np.ndarray  # (T, nv, m)
    upper: np.ndarray  # (m,)
    references: tuple[str, ...]  # one per posture column (columns 1..)
    lag_groups: tuple[str, ...] = ()  # one servo lag column (the last ones) per servo group

    @property
    def lags(self) -> int:
        """How many of the columns are the servo lag's (the last ones)."""
        return len(self.lag_groups)

    @property
    def lag(self) -> bool:
        """Whether the servo lag is among the regressors."""
        return self.lags > 0

    @property
    def posture_columns(self) -> int:
        """How many of the columns are the posture's (F and one per reference; 0 without a posture)."""
        return 0 if self.name is None else 1 + len(self.references)

    def every(self, step: int) -> "RegularisationColumns":
        """Every ``step``-th sample (see :meth:`Motion.every`)."""
        if step <= 1:
            return self
        return replace(self, columns=self.columns[::step])

    def masked(self, mask: np.ndarray) -> "RegularisationColumns":
        """The columns with the coordinates ``mask`` (T, nv) zeroes removed (joints at a bound)."""
        return replace(self, columns=self.columns * mask[:, :, None])


def regularisation_columns(motion: Motion, pool: TaskPool) -> RegularisationColumns | None:
    """The regressors of ``pool``'s regularisation and servo lag (exact data only) along ``motion`` (None if neither)."""
    reg: Regularisation | None = pool.regularisation
    columns, upper, references = [], [], []
    if reg is not None:
        columns, references = _posture_columns(motion, pool, reg)
        upper = [1.0] + [np.inf] * len(references)
    # The lag is fitted on exact data only: on smoothed (noisy) data its q̈ is the second derivative of the
    # measurement noise, and the bounded column is capacity fitted to that noise (mocap 2 mm seed 1, paper motion 1:
    # {+chest} reported explained with it, the true set without it).
    groups: tuple[str, ...] = ()
    if pool.servo_lag is not None and not motion.smoothed:
        groups = pool.servo_lag.groups
        lag = lag_columns(motion, pool.servo_lag.profiles)
        columns += [lag[:, :, g] for g in range(len(groups))]
        upper += [pool.servo_lag.max_time_constant_s] * len(groups)
    if not columns:
        return None
    return RegularisationColumns(None if reg is None else reg.name, np.stack(columns, axis=2), np.array(upper),
                                 tuple(references), lag_groups=groups)


def _posture_columns(motion: Motion, pool: TaskPool, reg: Regularisation) -> tuple[list[np.ndarray], list[str]]:
    """F and −J_pᵀ e_p for each distinct reference posture (T, nv), and the references' names."""
    robot = pool.robot
    conf = Configuration(robot, motion.configurations[0])
    jac = reg.task.compute_jacobian(conf)  # constant: a selection of joint coordinates
    q_a = motion.configurations[:, reg.task.q_indices]  # (T, n_a)
    free = motion.velocities - motion.velocities @ (jac.T @ jac)  # F = (I − J_pᵀ J_p) q̇
    columns, references, seen = [free], [], []
    for ref in reg.references:
        target = q_a[0] if ref == FIRST_SAMPLE else np.asarray(robot.model.referenceConfigurations[ref])[reg.task.q_indices]
        if any(np.max(np.abs(target - other)) < SAME_POSTURE_RAD for other in seen):
            continue
        seen.append(target)
        columns.append(-(q_a - target) @ jac)  # −J_pᵀ e_p (T, nv)
        references.append(ref)
    return columns, references


def describe(columns: RegularisationColumns, coefficients: np.ndarray, contribution: float) -> dict:
    """The JSON ``regularisation`` entry: the posture reference pulled toward most and its gain [1/s], and the
    share of ∫‖q̇‖² dt the regularisation explains (``coefficients``: θ, then the posture gains, then any others)."""
    gains = coefficients[1:columns.posture_columns]
    k = int(np.argmax(gains)) if gains.size else 0
    return {
        "name": columns.name,
        "reference": columns.references[k] if columns.references else None,
        "gain": float(gains[k]) if gains.size else 0.0,
        "share": float(contribution),
    }
