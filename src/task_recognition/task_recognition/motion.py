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

import functools
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.signal import savgol_coeffs, savgol_filter

from .errors import TrajectoryError
from .joint_speed import ONSET_FLOOR_RAD
from .robot import RobotModel
from .trajectory import JointTrajectory, to_configurations

NOISELESS_SIGMA_RAD = 1e-7  # below this estimated position noise (quiet_sigma), data are treated as exact
QUIET_PERCENTILE = 10.0  # the exactness test reads σ from this percentile of |residual| (quietest tenth)
PERCENTILE_OF_ABS_NORMAL = 0.12566  # ... that percentile of |x| for x ~ N(0, 1) (Φ⁻¹(0.55))
GRID_TOLERANCE = 1e-6  # relative to the count: position steps this close to whole counts are on the grid
MIN_GRID_STEPS = 3  # a grid is only read from a joint that changed count at least this often
MIN_QUANTUM_RAD = 1e-9  # a smaller "count" is round-off (an encoder of 2^32 counts/rev has 1.5e-9 rad)
RANK_WINDOW = 40  # samples of the windows in which the exactness test reads the residual's rank (:func:`_low_rank_sigma`)
NOISE_WINDOW = 11  # samples of the local polynomial fit used to estimate the position noise
NOISE_ORDER = 5  # its order: a cubic reads the curvature of short exact motions (33–140 samples) as noise
SMOOTHING_WINDOWS_S = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)  # candidate Savitzky–Golay windows [s]
SMOOTHING_ORDER = 3
NOISE_TO_MOTION = 0.02  # the window is the shortest whose velocity-noise energy is below this share of the motion
REST_NOISE_RATIO = 2.0  # a coordinate at rest spreads (variance about its mean) less than this many times its noise


@dataclass
class Motion:
    """The analysed motion.

    Attributes:
        times_s: stamps relative to the first analysed sample (T,) [s].
        weights_s: integration weights Δt of each sample (T,) [s]: ∫ f dt ≈ Σ f_t w_t.
        configurations: q_t (T, nq).
        velocities: q̇_t (T, nv), locked joints zeroed.
        velocity_noise: estimated standard deviation of each velocity coordinate (nv,) [rad/s, m/s].
        velocity_noise_cov: estimated covariance of the velocity noise (nv, nv).
        smoothed: whether Savitzky–Golay smoothing was used (noisy data).
        smoothing_window: its window [samples] (0 for exact data).
        at_rest: no joint moved beyond its noise floor (:func:`at_rest`): there is no motion to explain.
        noise_scale: (T,) the velocity-noise variance at each sample as a multiple of ``velocity_noise``'s (the
            centre filter's): > 1 within half a window of either end, where the smoothing fits a polynomial to the
            first (last) window and differentiates it off its centre (:func:`derivative_noise_scale`). None: 1.
    """

    times_s: np.ndarray
    weights_s: np.ndarray
    configurations: np.ndarray
    velocities: np.ndarray
    velocity_noise: np.ndarray
    velocity_noise_cov: np.ndarray
    smoothed: bool
    smoothing_window: int = 0
    at_rest: bool = False
    noise_scale: np.ndarray | None = None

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
            self.times_s[::step],
            sums,
            self.configurations[::step],
            self.velocities[::step],
            self.velocity_noise,
            self.velocity_noise_cov,
            self.smoothed,
            self.smoothing_window,
            self.at_rest,
            None if self.noise_scale is None else self.noise_scale[::step],
        )

    def motion_norm(self) -> float:
        """∫‖q̇‖² dt, the quantity of motion of Fig. 6."""
        return float(np.sum(self.weights_s * np.sum(self.velocities**2, axis=1)))

    @property
    def noise_weights_s(self) -> np.ndarray:
        """(T,) the integration weights of the velocity noise: Δt times :attr:`noise_scale` (∫ n² dt ≈ Σ σ² w_t)."""
        return self.weights_s if self.noise_scale is None else self.weights_s * self.noise_scale

    def noise_energy_per_dof(self) -> float:
        """Expected ∫ n² dt of the velocity noise n along one unit direction of the tangent space."""
        return float(np.mean(self.velocity_noise**2) * np.sum(self.noise_weights_s))


@dataclass
class PositionNoise:
    """Position-noise estimate of tangent coordinates: per-coordinate σ (n,) and covariance (n, n)."""

    sigma: np.ndarray
    cov: np.ndarray
    quiet_sigma: np.ndarray | None = None  # (n,) σ read from the quietest tenth of the residuals (exactness test)


def estimate_position_noise(xi: np.ndarray) -> PositionNoise:
    """Position noise of ``xi`` (T, n) from the residual of a local quintic fit (computed once).

    The residual of a Savitzky–Golay smoother with centre coefficient h₀ has variance σ² (1 − h₀) for white
    noise. σ uses a median-absolute-deviation estimate (robust to the motion's own curvature); the covariance
    keeps the correlations (IK spreads a body's measurement error over several joints). ``quiet_sigma`` reads σ
    from the :data:`QUIET_PERCENTILE` th percentile of |residual| instead (0.1257 σ for white noise): it decides
    whether the data are exact, and stays at round-off for exact motions whose velocity has kinks on up to nine
    tenths of the samples, where the median does not: joints held at velocity bounds that start and stop
    binding, and a joint no task determines chattering between its bounds, which changes the QP's active set
    — and kinks every joint's velocity — at every step (pink+limits, seed 1, motion 046, and seed 0, 035: kinks
    on more than three quarters of the samples of some coordinates, read as noise by the first quartile; the
    motions were smoothed, the smoothing put joints past their limits and speeds at twice their bound, and the
    pool did not explain them).
    """
    n = xi.shape[1]
    if xi.shape[0] < 3 * NOISE_WINDOW:
        return PositionNoise(np.zeros(n), np.zeros((n, n)))
    smooth = savgol_filter(xi, NOISE_WINDOW, NOISE_ORDER, axis=0, mode="interp")
    h0 = float(savgol_coeffs(NOISE_WINDOW, NOISE_ORDER)[NOISE_WINDOW // 2])
    residual = (xi - smooth)[NOISE_WINDOW // 2 : -(NOISE_WINDOW // 2)]
    mad = np.median(np.abs(residual - np.median(residual, axis=0)), axis=0)
    sigma = 1.4826 * mad / np.sqrt(1.0 - h0)
    quiet = np.percentile(np.abs(residual), QUIET_PERCENTILE, axis=0) / (PERCENTILE_OF_ABS_NORMAL * np.sqrt(1.0 - h0))
    quiet = np.minimum(quiet, _low_rank_sigma(residual) / np.sqrt(1.0 - h0))
    cov = residual.T @ residual / (residual.shape[0] * (1.0 - h0))
    return PositionNoise(sigma, cov, quiet)


def _low_rank_sigma(residual: np.ndarray) -> np.ndarray:
    """(n,) the RMS of each coordinate of ``residual`` (T, n) outside, window by window (:data:`RANK_WINDOW`
    samples), the residual's top ⌊n/2⌋ singular directions, scaled by n / (n − ⌊n/2⌋).

    White noise spreads over every direction (the mocap bags: the 20th of 36 singular values is ~0.1 of the
    first in every window), so this reads ≈ σ √(1 − h₀) as the percentile does. The residual of exact data with a
    kink at nearly every step is a sum of the fit's response to velocity jumps along few directions — those of
    the joints whose bounds take and release hold, and the QP's response to them — so it is of low rank in a
    short window (pink+limits, seed 0, motion 029: kinks on all but 0.3 % of some coordinates' samples, the
    20th singular value ≤ 3e-6 of the first), and this reads round-off."""
    t, n = residual.shape
    keep = n // 2
    if keep == 0 or t < 2:
        return np.full(n, np.inf)
    energy = np.zeros(n)
    for start in range(0, t, RANK_WINDOW):
        block = residual[start : start + RANK_WINDOW] if t - start >= 2 * RANK_WINDOW else residual[start:]
        u, s, vt = np.linalg.svd(block, full_matrices=False)
        energy += np.sum((block - (u[:, :keep] * s[:keep]) @ vt[:keep]) ** 2, axis=0)
        if block.shape[0] != RANK_WINDOW:
            break
    return np.sqrt(energy / t * n / (n - keep))


def at_rest(xi: np.ndarray, sigma: np.ndarray, mask: np.ndarray) -> bool:
    """Whether tangent coordinates ``xi`` (T, nv) of position noise ``sigma`` (nv,) show no motion: every
    controlled coordinate (``mask``) spreads about its mean by less than its noise, its variance below
    :data:`REST_NOISE_RATIO` σ² + :data:`~task_recognition.joint_speed.ONSET_FLOOR_RAD`² (the floor of
    noise-free data, as for a motion's onset). A ramp of amplitude A has variance A²/12: a joint that moves by
    more than ~5 σ (or ~5e-7 rad on exact data) is moving; the variance of pure noise about its mean stays
    within a few √(2/T) of σ² (T ≥ 33 samples, the least the noise estimate needs)."""
    spread = np.var(xi, axis=0)
    return bool(np.all(spread * mask <= REST_NOISE_RATIO * sigma**2 + ONSET_FLOOR_RAD**2))


def encoder_quanta(trajectory: JointTrajectory) -> np.ndarray:
    """(n,) the count of each column of ``trajectory`` whose positions move on a grid, 0 where none is seen.

    A grid: at least :data:`MIN_GRID_STEPS` changes, every one a whole number of the smallest, which is above
    round-off (:data:`MIN_QUANTUM_RAD`; float values are on a grid of ulps), and not all the same step taken at
    every sample (a joint held at a velocity bound moves by equal steps, an encoder holds between counts or
    moves by several)."""
    out = np.zeros(trajectory.positions.shape[1])
    for j, column in enumerate(trajectory.positions.T):
        all_steps = np.abs(np.diff(column))
        steps = all_steps[all_steps > 0.0]
        if steps.size < MIN_GRID_STEPS:
            continue
        quantum = float(steps.min())
        if quantum < MIN_QUANTUM_RAD:
            continue
        ratio = steps / quantum
        whole = np.round(ratio)
        if not np.all(np.abs(ratio - whole) <= GRID_TOLERANCE * np.maximum(ratio, 1.0)):
            continue
        if steps.size == all_steps.size and np.all(whole == whole[0]):
            continue  # equal steps at every sample: a constant speed, not an encoder
        out[j] = quantum
    return out


def smoothing_window(xi: np.ndarray, sigma_q: np.ndarray, period: float, source: str) -> tuple[int, np.ndarray]:
    """Savitzky–Golay window (samples) and derivative (T, nv) for noisy tangent coordinates ``xi``.

    The window is the shortest of :data:`SMOOTHING_WINDOWS_S` whose velocity-noise energy
    Σⱼ (σⱼ ‖c‖)² · T (c: the derivative filter) is below :data:`NOISE_TO_MOTION` of the motion energy it
    leaves; longer windows lose the start of fast exponentials, shorter ones drown slow tasks in noise.
    """
    n = xi.shape[0]
    largest = n if n % 2 else n - 1
    if largest <= SMOOTHING_ORDER + 1:
        msg = f"{source}: {n} samples are too few to smooth noisy data"
        raise TrajectoryError(msg)
    duration = n * period
    for window_s in SMOOTHING_WINDOWS_S:
        window = min(max(SMOOTHING_ORDER + 2, int(round(window_s / period)) | 1), largest)
        derivative = savgol_filter(xi, window, SMOOTHING_ORDER, deriv=1, delta=period, axis=0, mode="interp")
        gain = np.linalg.norm(savgol_coeffs(window, SMOOTHING_ORDER, deriv=1, delta=period))
        noise = float(np.sum((sigma_q * gain) ** 2)) * duration
        motion = float(np.sum(derivative**2)) * period - noise
        if noise <= NOISE_TO_MOTION * motion or window == largest:
            break
    return window, derivative


def savgol_row(window: int, deriv: int, delta: float, t: int) -> tuple[int, np.ndarray]:
    """The coefficients of output sample ``t`` of ``savgol_filter(x, window, SMOOTHING_ORDER, deriv, delta,
    mode="interp")`` on a signal of at least ``window`` samples, counted from its start (within half a window of
    it: the polynomial fitted to the first ``window`` samples, differentiated at ``t``; further in: the centre
    filter): (the index of the first sample they weigh, the coefficients). Rows within half a window of the end
    are those of the start mirrored (time reversed, with the sign of an odd derivative)."""
    half = window // 2
    pos = min(t, half)
    coefficients = savgol_coeffs(window, SMOOTHING_ORDER, deriv=deriv, delta=delta, pos=pos, use="dot")
    return t - pos, coefficients


FilterTerms = tuple[tuple[float, int, int], ...]  # (factor, window, derivative order) of Savitzky–Golay filters


def filter_gains(terms: FilterTerms, n: int) -> np.ndarray:
    """(n,) Σ_s F_ts², the white-noise variance gain at each of ``n`` samples of the linear filter F = Σ factor ·
    savgol(window, derivative, unit period, mode "interp") of ``terms``: the centre value in the interior, the
    squared norm of each edge row (:func:`savgol_row`) within half the widest window of either end (mirrored at
    the end, n ≥ the widest window)."""
    reach = max(window for _, window, _ in terms) // 2
    k = min(reach, n // 2)
    edge = _edge_gains(terms, k)
    gains = np.full(n, centre_gain(terms))
    gains[:k], gains[n - k:] = edge, edge[::-1]
    return gains


def centre_gain(terms: FilterTerms) -> float:
    """Σ_s F_cs² of the centre row of the filter of ``terms`` (:func:`filter_gains`)."""
    reach = max(window for _, window, _ in terms) // 2
    return float(_edge_gains(terms, reach + 1)[reach])


@functools.cache
def _edge_gains(terms: FilterTerms, k: int) -> np.ndarray:
    """(k,) Σ_s F_ts² of the first ``k`` rows of the filter of ``terms`` (:func:`filter_gains`)."""
    reach = max(window for _, window, _ in terms) // 2
    out = np.empty(k)
    for t in range(k):
        dense = np.zeros(t + 2 * reach + 1)
        for factor, window, deriv in terms:
            first, coefficients = savgol_row(window, deriv, 1.0, t)
            dense[first:first + window] += factor * coefficients
        out[t] = dense @ dense
    return out


def derivative_noise_scale(window: int, n: int) -> np.ndarray:
    """(n,) the white-noise variance of the Savitzky–Golay first derivative (``window``, :data:`SMOOTHING_ORDER`,
    mode "interp") at each of ``n`` samples, as a multiple of the centre filter's (:func:`filter_gains`). Within
    half a window of either end it is up to ~15 times the centre's (the end samples, where the polynomial fitted
    to the first window is differentiated at its edge): on mocap motions of 2–5 s the velocity noise is ~1.3–1.4
    times what the centre filter alone predicts (seed 2, random 033, 81-sample window on 467 samples: the true IK
    noise's derivative 5.1e-3, the centre filter's prediction 3.6e-3, this scale's mean 1.38)."""
    terms = ((1.0, window, 1),)
    return filter_gains(terms, n) / centre_gain(terms)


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
    noise = estimate_position_noise(xi)
    sigma_q = noise.sigma * robot.controlled_mask
    dt = np.diff(times)
    exact = np.max(sigma_q) < NOISELESS_SIGMA_RAD
    if not exact and noise.quiet_sigma is not None and np.max(noise.quiet_sigma * robot.controlled_mask) < NOISELESS_SIGMA_RAD:
        exact = not encoder_quanta(trajectory).any()  # kinks, not noise (encoders on a grid are never exact)
    if exact:
        velocities = np.array([pin.difference(model, q_all[k], q_all[k + 1]) for k in range(len(dt))]) / dt[:, None]
        configurations, weights = q_all[:-1], dt
        times = times[:-1]
        velocity_noise = np.zeros(model.nv)
        velocity_noise_cov = np.zeros((model.nv, model.nv))
        smoothed, window, scale = False, 0, None
    else:
        period = float(np.median(dt))
        window, xi_dot = smoothing_window(xi, sigma_q, period, trajectory.source)
        xi_s = savgol_filter(xi, window, SMOOTHING_ORDER, axis=0, mode="interp")
        configurations = np.array([pin.integrate(model, q_ref, x) for x in xi_s])
        velocities = np.array(
            [pin.dIntegrate(model, q_ref, x, pin.ArgumentPosition.ARG1) @ xd for x, xd in zip(xi_s, xi_dot)]
        )
        weights = np.full(times.size, period)
        gain = np.linalg.norm(savgol_coeffs(window, SMOOTHING_ORDER, deriv=1, delta=period))
        velocity_noise = sigma_q * gain
        mask = robot.controlled_mask
        velocity_noise_cov = noise.cov * np.outer(mask, mask) * gain**2
        smoothed = True
        scale = derivative_noise_scale(window, times.size)
    velocities = velocities * robot.controlled_mask
    rest = at_rest(xi, sigma_q, robot.controlled_mask)
    return Motion(times, weights, configurations, velocities, velocity_noise, velocity_noise_cov, smoothed, window, rest,
                  scale)
