"""The behaviour model of a task and its fit (paper eq. 8).

A task driven by the stack of tasks decreases its error exponentially (eq. 1, ė* = −λ e), so its task-space
position follows p_x(t) = x₁ e^{−λt} + x₃ and its velocity ė_x(t) = −λ x₁ e^{−λt}.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

GAIN_BOUNDS = (0.02, 100.0)  # [1/s] search interval of the exponential-decrease gain λ
GAIN_GRID = 48  # log-spaced gains of the coarse search before the bounded scalar refinement


@dataclass
class BehaviourFit:
    """Fit of the exponential model (eq. 8) to a task-space velocity trajectory ê̇(t) (T, k).

    ``amplitude`` is −λ x₁ and ``displacement`` = x₃ − p_x(0) = λ⁻¹ · amplitude the total task-space
    displacement toward the target.
    """

    gain: float  # λ [1/s]
    amplitude: np.ndarray  # (k,)
    fitted: np.ndarray  # (T, k)
    residue: float  # ∫‖ê̇ − ė_x‖² dt
    energy: float  # ∫‖ê̇‖² dt
    score: float  # normalised residue of eq. (8), made sound near zero motion

    @property
    def displacement(self) -> np.ndarray:
        return self.amplitude / self.gain


def fit_behaviour(edot: np.ndarray, times: np.ndarray, weights: np.ndarray, eta: float) -> BehaviourFit:
    """Least-squares fit of ė_x(t) = b e^{−λt} to ``edot`` (T, k): eq. (8) by variable projection.

    For a given λ the optimal b is linear; λ is found on a log grid then refined by a bounded scalar search.
    The score is (∫‖ê̇ − ė_x‖² + η) / (∫‖ê̇‖² + η): the paper's normalised residue for a moving task, and 1
    (no evidence) for a task whose task-space motion is below the noise level η — rather than 0/0.
    """
    energy = float(np.sum(weights * np.sum(edot**2, axis=1)))

    def residue_of(log_gain: float) -> tuple[float, np.ndarray]:
        basis = np.exp(-np.exp(log_gain) * times)  # (T,)
        norm = float(np.sum(weights * basis**2))
        amplitude = (weights * basis) @ edot / norm  # (k,)
        return max(energy - float(amplitude @ amplitude) * norm, 0.0), amplitude

    grid = np.linspace(np.log(GAIN_BOUNDS[0]), np.log(GAIN_BOUNDS[1]), GAIN_GRID)
    bases = np.exp(-np.exp(grid)[:, None] * times[None, :])  # (G, T)
    projections = (bases * weights) @ edot  # (G, k)
    values = energy - np.sum(projections**2, axis=1) / ((bases**2) @ weights)
    best = int(np.argmin(values))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
    refined = minimize_scalar(lambda u: residue_of(u)[0], bounds=(lo, hi), method="bounded", options={"xatol": 1e-7})
    log_gain = float(refined.x) if refined.fun <= values[best] else float(grid[best])
    residue, amplitude = residue_of(log_gain)
    gain = float(np.exp(log_gain))
    fitted = np.exp(-gain * times)[:, None] * amplitude[None, :]
    score = (residue + eta) / (energy + eta)
    return BehaviourFit(gain, amplitude, fitted, residue, energy, float(score))
