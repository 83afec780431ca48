"""From an observed joint trajectory to what reverse control analyses: q(t), q̇(t) and the noise floor.

Velocities are derived from positions and stamps; a recorded velocity field is never needed:

* noiseless data (the estimated position noise is at round-off level): forward differences on the
  configuration manifold, ``q̇_t = difference(q_t, q_{t+1}) / Δt`` — exact for a controller that applies
  q̇_t over the sampling period;
* noisy data (motion capture + IK): Savitzky–Golay smoothing and differentiation (scipy) of the tangent
  coordinates ``ξ_t = difference(q_ref, q_t)``, mapped back with ``dIntegrate``.

The same noise estimate gives the noise floor of ∫‖P q̇‖² dt that replaces the paper's hand-set ε.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.signal import savgol_coeffs, savgol_filter

from .errors import TrajectoryError
from .robot import RobotModel
from .trajectory import JointTrajectory, to_configurations

NOISELESS_SIGMA_RAD = 1e-7  # below this estimated position noise, data are treated as exact
NOISE_WINDOW = 11  # samples of the local cubic fit used to estimate the position noise
SMOOTHING_WINDOW_S = 0.1  # Savitzky–Golay window for noisy data [s]
SMOOTHING_ORDER = 3


@dataclass
class Motion:
    """The analysed motion.

    Attributes:
        times_s: stamps relative to the first analysed sample (T,) [s].
        weights_s: integration weights Δt of each sample (T,) [s]: ∫ f dt ≈ Σ f_t w_t.
        configurations: q_t (T, nq).
        velocities: q̇_t (T, nv), locked joints zeroed.
        velocity_noise: estimated standard deviation of each velocity coordinate (nv,) [rad/s, m/s].
        smoothed: whether Savitzky–Golay smoothing was used (noisy data).
    """

    times_s: np.ndarray
    weights_s: np.ndarray
    configurations: np.ndarray
    velocities: np.ndarray
    velocity_noise: np.ndarray
    smoothed: bool

    @property
    def n_samples(self) -> int:
        return int(self.times_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.weights_s.sum())

    def every(self, step: int) -> "Motion":
        """Every ``step``-th sample, with integration weights summed so integrals keep their value."""
        if step <= 1:
            return self
        sums = np.add.reduceat(self.weights_s, np.arange(0, self.n_samples, step))
        return Motion(
            self.times_s[::step], sums, self.configurations[::step], self.velocities[::step], self.velocity_noise, self.smoothed
        )

    def motion_norm(self) -> float:
        """∫‖q̇‖² dt, the quantity of motion of Fig. 6."""
        return float(np.sum(self.weights_s * np.sum(self.velocities**2, axis=1)))

    def noise_energy_per_dof(self) -> float:
        """Expected ∫ n² dt of the velocity noise n along one unit direction of the tangent space."""
        return float(np.mean(self.velocity_noise**2) * self.duration_s)


def estimate_position_noise(xi: np.ndarray) -> np.ndarray:
    """Per-coordinate position-noise standard deviation (n,) from the residual of a local cubic fit.

    The residual of a Savitzky–Golay smoother with centre coefficient h₀ has variance σ² (1 − h₀) for white
    noise; a median-absolute-deviation estimate makes it robust to the motion's own curvature.
    """
    if xi.shape[0] < NOISE_WINDOW:
        return np.zeros(xi.shape[1])
    smooth = savgol_filter(xi, NOISE_WINDOW, SMOOTHING_ORDER, axis=0, mode="interp")
    residual = (xi - smooth)[NOISE_WINDOW // 2 : -(NOISE_WINDOW // 2)]
    h0 = savgol_coeffs(NOISE_WINDOW, SMOOTHING_ORDER)[NOISE_WINDOW // 2]
    mad = np.median(np.abs(residual - np.median(residual, axis=0)), axis=0)
    return 1.4826 * mad / np.sqrt(1.0 - h0)


def prepare_motion(trajectory: JointTrajectory, robot: RobotModel, support_frame_id: int, skip_ms: float = 0.0) -> Motion:
    """Build the :class:`Motion` of ``trajectory`` (see module docstring), skipping its first ``skip_ms``."""
    q_all = to_configurations(trajectory, robot, support_frame_id)
    times = trajectory.times_s - trajectory.times_s[0]
    keep = times >= skip_ms / 1000.0 - 1e-12
    q_all, times = q_all[keep], times[keep]
    if times.size < 3:
        msg = f"{trajectory.source}: fewer than 3 samples left after skipping {skip_ms:g} ms"
        raise TrajectoryError(msg)
    model = robot.model
    q_ref = q_all[0]
    xi = np.array([pin.difference(model, q_ref, q) for q in q_all])  # (T, nv) tangent coordinates
    sigma_q = estimate_position_noise(xi) * robot.controlled_mask
    dt = np.diff(times)
    if np.max(sigma_q) < NOISELESS_SIGMA_RAD:
        velocities = np.array([pin.difference(model, q_all[k], q_all[k + 1]) for k in range(len(dt))]) / dt[:, None]
        configurations, weights = q_all[:-1], dt
        times = times[:-1]
        velocity_noise = np.zeros(model.nv)
        smoothed = False
    else:
        period = float(np.median(dt))
        window = max(SMOOTHING_ORDER + 2, int(round(SMOOTHING_WINDOW_S / period)) | 1)
        if window > times.size:
            window = times.size if times.size % 2 else times.size - 1
        if window <= SMOOTHING_ORDER:
            msg = f"{trajectory.source}: {times.size} samples are too few to smooth noisy data"
            raise TrajectoryError(msg)
        xi_s = savgol_filter(xi, window, SMOOTHING_ORDER, axis=0, mode="interp")
        xi_dot = savgol_filter(xi, window, SMOOTHING_ORDER, deriv=1, delta=period, axis=0, mode="interp")
        configurations = np.array([pin.integrate(model, q_ref, x) for x in xi_s])
        velocities = np.array(
            [pin.dIntegrate(model, q_ref, x, pin.ArgumentPosition.ARG1) @ xd for x, xd in zip(xi_s, xi_dot)]
        )
        weights = np.full(times.size, period)
        gain = np.linalg.norm(savgol_coeffs(window, SMOOTHING_ORDER, deriv=1, delta=period))
        velocity_noise = sigma_q * gain
        smoothed = True
    velocities = velocities * robot.controlled_mask
    return Motion(times, weights, configurations, velocities, velocity_noise, smoothed)
