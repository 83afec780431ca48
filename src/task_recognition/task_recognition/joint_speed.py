"""The joint speed of a stream and the onset of a motion (see :mod:`~task_recognition.segmentation`).

:func:`window_speeds` is the largest least-squares slope of the joint positions over a window, for a whole
batch of samples at once from prefix sums; :func:`onset_index` finds the last sample still at rest before a
trigger.
"""

from __future__ import annotations

import numpy as np

NOISE_FLOOR_SIGMAS = 5.0  # a joint's speed counts only this many standard deviations above its noise
DIRECT_SPEED_CELLS = 20_000  # batches whose (new samples × window) is at most this get direct fits (no prefix sums)
ONSET_NOISE_SIGMAS = 4.0  # a sample has left the rest once a joint is farther than this many σ of the rest noise
ONSET_FLOOR_RAD = 1e-7  # ... and farther than this (noise-free data) [rad]


def window_speeds(times: np.ndarray, positions: np.ndarray, first_new: int, window_s: float,
                  noise: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares joint speed (module docstring) at every sample from ``first_new`` on [rad/s], and whether
    its window was covered (the speed of an uncovered window is 0 but says nothing about rest).

    ``times`` (M,) increasing, ``positions`` (M, n); samples before ``first_new`` are history (at least one
    window of it, when there is that much). Prefix sums give every window's slope in O(M·n). With ``noise``
    (σ_j (n,) of each joint's position noise [rad]), a joint's slope counts only above its noise floor
    ``NOISE_FLOOR_SIGMAS · σ_j / sqrt(Σ (t_k - t̄)²)`` (the slope's own standard deviation times that).
    """
    starts = np.searchsorted(times, times[first_new:] - window_s - 1e-9, side="left")
    if (times.size - first_new) * (times.size - starts[0]) <= DIRECT_SPEED_CELLS:  # a live stream's batches
        return _direct_speeds(times, positions, first_new, starts, window_s, noise)
    t = times - times[-1]
    q = positions - positions[0]
    zeros = np.zeros(1)
    c_t = np.concatenate([zeros, np.cumsum(t)])
    c_tt = np.concatenate([zeros, np.cumsum(t * t)])
    c_q = np.vstack([np.zeros((1, q.shape[1])), np.cumsum(q, axis=0)])
    c_tq = np.vstack([np.zeros((1, q.shape[1])), np.cumsum(t[:, None] * q, axis=0)])
    ends = np.arange(first_new, times.size) + 1  # exclusive prefix index of each window's end
    n = (ends - starts).astype(float)
    s_t = c_t[ends] - c_t[starts]
    s_tt = c_tt[ends] - c_tt[starts]
    s_q = c_q[ends] - c_q[starts]
    s_tq = c_tq[ends] - c_tq[starts]
    denom = s_tt - s_t * s_t / n
    covered = (n >= 3) & (times[first_new:] - times[starts] >= 0.9 * window_s) & (denom > 0.0)
    denom = np.where(covered, denom, 1.0)
    slopes = np.abs(s_tq - s_t[:, None] * s_q / n[:, None]) / denom[:, None]
    if noise is not None:
        slopes = np.where(slopes > NOISE_FLOOR_SIGMAS * noise / np.sqrt(denom)[:, None], slopes, 0.0)
    return np.where(covered, np.max(slopes, axis=1), 0.0), covered


def _direct_speeds(times: np.ndarray, positions: np.ndarray, first_new: int, starts: np.ndarray,
                   window_s: float, noise: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`window_speeds` by one centred least-squares fit per new sample, all at once: a (new, window) matrix
    of the centred stamps of each sample's window (no prefix sums: a few array operations in all)."""
    low = int(starts[0])
    ends = np.arange(first_new + 1, times.size + 1)  # exclusive end of each new sample's window
    t = times[low:] - times[-1]
    inside = (np.arange(low, times.size) >= starts[:, None]) & (np.arange(low, times.size) < ends[:, None])
    n = (ends - starts).astype(float)
    centred = np.where(inside, t - (inside @ t / n)[:, None], 0.0)  # (new, M - low)
    denom = np.einsum("ij,ij->i", centred, centred)
    covered = (n >= 3) & (times[first_new:] - times[starts] >= 0.9 * window_s) & (denom > 0.0)
    denom = np.where(covered, denom, 1.0)
    slopes = np.abs(centred @ positions[low:]) / denom[:, None]
    if noise is not None:
        slopes = np.where(slopes > NOISE_FLOOR_SIGMAS * noise / np.sqrt(denom)[:, None], slopes, 0.0)
    return np.where(covered, slopes.max(axis=1), 0.0), covered


def onset_index(positions: np.ndarray) -> int:
    """Index of the last rest sample in ``positions`` (M, n): rest at the start, moving at the end.

    The rest is the median of the first third of the samples; its noise σ per joint the scaled MAD of them.
    The onset is the first sample from which the positions stay farther than ``ONSET_NOISE_SIGMAS`` σ (and
    ``ONSET_FLOOR_RAD``) from the rest up to the last sample (the trigger); the sample before it is returned.
    A noise spike during the rest comes back to it, so it is never taken for the onset.
    """
    m = positions.shape[0]
    if m < 2:
        return 0
    head = positions[: max(1, m // 3)]
    rest = np.median(head, axis=0)
    sigma = 1.4826 * np.median(np.abs(head - rest), axis=0) if head.shape[0] >= 3 else np.zeros_like(rest)
    departed = np.any(np.abs(positions - rest) > ONSET_NOISE_SIGMAS * sigma + ONSET_FLOOR_RAD, axis=1)
    run = 0
    for k in range(m - 1, -1, -1):  # from the trigger back: the sustained departure that reaches the trigger
        if not departed[k]:
            break
        run += 1
    first_moving = m - run
    if run == 0 or first_moving == 0:
        return 0
    return first_moving - 1
