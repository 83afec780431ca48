"""The pool tasks as the selection sees them: Jacobians along the motion, own-space velocities, noise levels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..motion import Motion
from .kinematics import PoolKinematics

NEAR_ZERO_MOTION = 1e-6  # relative task-space motion below which a fit carries no evidence (score 1)


@dataclass(frozen=True, eq=False)  # compared (and hashed) by identity: a changed candidate is a new object
class Candidate:
    """A pool task along the motion: its Jacobians and its own-space velocity."""

    name: str
    jacobian: np.ndarray  # (T, k, nv)
    edot: np.ndarray  # (T, k) = J q̇: velocity of the task's error relative to its initial value
    eta: float  # noise level of ∫‖ê̇‖² dt (score regulariser)

    @property
    def dim(self) -> int:
        return int(self.jacobian.shape[1])


@dataclass(frozen=True)
class Candidates:
    """Every candidate of one analysis and the points its gaze tasks are taken to look at.

    Never changed in place: :meth:`with_gaze_point` returns a new set, so a caller always knows which points
    the candidates it holds were built with.
    """

    tasks: dict[str, Candidate]
    gaze_points: dict[str, np.ndarray]  # (3,) world [m] per gaze task
    estimates: dict[str, np.ndarray] | None = None  # the points first estimated (:func:`build_candidates`' ones)

    def __getitem__(self, name: str) -> Candidate:
        return self.tasks[name]

    def __iter__(self):
        return iter(self.tasks)

    def __contains__(self, name: object) -> bool:
        return name in self.tasks

    def __len__(self) -> int:
        return len(self.tasks)

    def dims(self, names: list[str]) -> int:
        """Total task-space dimension of a set of tasks (the size of the explanation)."""
        return sum(self.tasks[n].dim for n in names)

    def with_gaze_point(self, name: str, point: np.ndarray, kin: PoolKinematics, motion: Motion) -> "Candidates":
        """The same candidates with gaze task ``name`` looking at ``point`` (its noise level kept)."""
        jac = kin.gaze_jacobian(name, point)
        old = self.tasks[name]
        changed = Candidate(name, jac, np.einsum("tkn,tn->tk", jac, motion.velocities), old.eta)
        return Candidates({**self.tasks, name: changed}, {**self.gaze_points, name: point}, self.estimates)

    def estimate(self, name: str) -> np.ndarray | None:
        """The point first estimated for gaze task ``name`` when it is no longer the one it looks at (else None)."""
        first = (self.estimates or {}).get(name)
        return None if first is None or np.array_equal(first, self.gaze_points[name]) else first


def build_candidates(kin: PoolKinematics, motion: Motion, gaze_points: dict[str, np.ndarray]) -> Candidates:
    """Every pool task as a :class:`Candidate`, gaze tasks looking at ``gaze_points``.

    η (the score regulariser of eq. 8) is the noise energy the task's rows collect plus
    :data:`NEAR_ZERO_MOTION` of the largest motion they could see.
    """
    out = {}
    per_dof = motion.noise_energy_per_dof()
    qdot_sq = np.sum(motion.velocities**2, axis=1)  # (T,)
    for name in kin.tasks:
        jac = kin.gaze_jacobian(name, gaze_points[name]) if name in gaze_points else kin.jacobians[name]
        edot = np.einsum("tkn,tn->tk", jac, motion.velocities)
        jac_sq = np.sum(jac**2, axis=(1, 2))  # (T,)
        capacity = float(np.sum(motion.weights_s * jac_sq * qdot_sq))
        noise = per_dof * float(np.mean(jac_sq))
        out[name] = Candidate(name, jac, edot, noise + NEAR_ZERO_MOTION * capacity + 1e-300)
    return Candidates(out, dict(gaze_points), dict(gaze_points))
