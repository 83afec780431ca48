"""The least-squares problem of one motion-capture frame (eq. 10–11) and its two solvers.

The unknown is a tangent displacement ``x`` (n,) of the warm start ``q₀`` over the observed columns:
``q = integrate(q₀, x)``; the residuals are the weighted :class:`~task_recognition.tasks.PlacementTask` errors of
the visible bodies, their Jacobian ``J(q) · dIntegrate/dv`` (:mod:`task_recognition.mocap_ik`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from .configuration import Configuration
from .errors import SolverError
from .tasks import PlacementTask

if TYPE_CHECKING:  # the solver's types only (mocap_ik imports this module)
    from .mocap_ik import IKOptions, MocapIK

LM_INITIAL_DAMPING = 1e-6  # Marquardt damping μ (relative to diag(JᵀJ)) at the start of a frame
LM_MIN_DAMPING = 1e-12
LM_MAX_DAMPING = 1e8  # beyond this no descent step exists at double precision
LM_DAMPING_DECREASE = 0.1
LM_DAMPING_INCREASE = 10.0
LM_ABSOLUTE_DAMPING = 1e-12  # keeps the normal equations definite for weakly observed joints
LM_ZERO_COST = 1e-28  # a cost this small is exact to double precision


class FrameProblem:
    """The stacked, weighted residuals of one frame as a function of the tangent displacement ``x`` (n,) of ``q0``."""

    def __init__(self, ik: MocapIK, q0: np.ndarray, active: list[PlacementTask], cols: np.ndarray) -> None:
        self.ik, self.q0, self.active, self.cols = ik, q0, active, cols
        self.weights = np.tile(ik.body_weights, len(active))  # (6m,)
        self._key: bytes | None = None
        self._conf: Configuration | None = None
        self._v = np.zeros(ik.model.nv)

    def _update(self, x: np.ndarray) -> Configuration:
        key = x.tobytes()
        if key != self._key:
            self._v[self.cols] = x
            self._conf = Configuration(self.ik.robot, pin.integrate(self.ik.model, self.q0, self._v), self.ik.data)
            self._key = key
        return self._conf

    def configuration(self, x: np.ndarray) -> np.ndarray:
        return self._update(x).q.copy()

    def residual(self, x: np.ndarray) -> np.ndarray:
        """Weighted PlacementTask errors of the visible bodies (6m,): eq. (10)'s terms."""
        conf = self._update(x)
        return np.concatenate([task.compute_error(conf) for task in self.active]) * self.weights

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """∂residual/∂x (6m, n): PlacementTask Jacobians (Jlog6 · J_frame) times dIntegrate/dv."""
        conf = self._update(x)
        jac = np.vstack([task.compute_jacobian(conf) for task in self.active])  # (6m, nv)
        self._v[self.cols] = x
        d_integrate = pin.dIntegrate(self.ik.model, self.q0, self._v, pin.ArgumentPosition.ARG1)
        return (jac * self.weights[:, None]) @ d_integrate[:, self.cols]

    def solve_lm(self, lb: np.ndarray, ub: np.ndarray, options: IKOptions) -> tuple[np.ndarray, int]:
        """Bounded Levenberg–Marquardt: Marquardt-scaled damped Gauss–Newton steps, projected on the box
        ``lb ≤ x ≤ ub`` (eq. 11), with the variables held at a bound by the gradient removed from the step."""
        x = np.zeros(self.cols.size)
        r = self.residual(x)
        cost = float(r @ r)
        damping = LM_INITIAL_DAMPING
        iterations = 0
        while iterations < options.max_iterations and cost > LM_ZERO_COST:
            jac = self.jacobian(x)
            iterations += 1
            grad = jac.T @ r
            blocked = ((x <= lb) & (grad > 0.0)) | ((x >= ub) & (grad < 0.0))
            free = ~blocked
            jf = jac[:, free]
            hess = jf.T @ jf
            improved = False
            while damping <= LM_MAX_DAMPING:
                lhs = hess + np.diag(damping * np.diag(hess) + LM_ABSOLUTE_DAMPING)
                step = np.zeros_like(x)
                step[free] = -np.linalg.solve(lhs, grad[free])
                x_new = np.clip(x + step, lb, ub)
                r_new = self.residual(x_new)
                cost_new = float(r_new @ r_new)
                if cost_new < cost:
                    improved = True
                    damping = max(damping * LM_DAMPING_DECREASE, LM_MIN_DAMPING)
                    break
                damping *= LM_DAMPING_INCREASE
            if not improved:
                break  # no descent left at this precision: x is a (bounded) minimum
            moved = float(np.linalg.norm(x_new - x))
            decrease = cost - cost_new
            x, r, cost = x_new, r_new, cost_new
            if moved <= options.tolerance * (options.tolerance + float(np.linalg.norm(x))) or decrease <= options.tolerance * cost:
                break
        return x, iterations

    def solve_scipy(self, lb: np.ndarray, ub: np.ndarray, options: IKOptions) -> tuple[np.ndarray, int]:
        """``scipy.optimize.least_squares`` (trust-region reflective with bounds, analytic Jacobian)."""
        result = least_squares(
            self.residual, np.zeros(self.cols.size), jac=self.jacobian, bounds=(lb, ub), method="trf",
            ftol=options.tolerance, xtol=options.tolerance, gtol=options.tolerance, max_nfev=options.max_iterations,
        )
        if result.status < 0:
            raise SolverError(result.message)
        return result.x, int(result.njev or result.nfev)
