"""Discretisation of exact (noiseless) data: publish rate ≠ control rate.

The row-space criterion holds for the velocity a controller applied at the configuration where it computed it.
Two ways a state publisher breaks that, both measured from the data alone:

* publishing faster than the controller (e.g. 1 kHz from a 200 Hz controller, linear between control samples):
  consecutive forward-difference velocities are equal within a control period, and only the first sample of
  each run is where the controller computed it. :func:`control_steps` keeps those samples (weights summed over
  the run, so integrals keep their value): the criterion is exact again.
* publishing slower than the controller (100 Hz from 200 Hz, or a 1 kHz stack published at 200 Hz): a forward
  difference averages several control steps, off by O(Δt q̈). Its size is estimated by the change of the
  velocity over one sample, δ_t = (q̇_t − q̇_{t−1}) / 2 (the first-order error of a forward difference), and its
  part outside the selected rows, Σ_t w_t ‖P δ_t‖², joins the termination threshold (:mod:`.noise_floor`). For
  data sampled at the control rate it overestimates an error that is zero, by orders of magnitude less than
  what any task explains (measured: ≤ 1e-4 of ∫‖q̇‖² dt, against ≥ 1e-3 for the weakest true task).
"""

from __future__ import annotations

import numpy as np

from ..motion import Motion

SAME_VELOCITY = 1e-9  # relative to the RMS speed: consecutive velocities this close are one control step


def control_steps(motion: Motion) -> Motion:
    """``motion`` with each run of equal consecutive velocities reduced to its first sample (exact data only)."""
    if motion.smoothed or motion.n_samples < 3:
        return motion
    v = motion.velocities
    rms = float(np.sqrt(np.mean(np.sum(v**2, axis=1))))
    if rms == 0.0:
        return motion
    change = np.linalg.norm(np.diff(v, axis=0), axis=1) > SAME_VELOCITY * rms
    starts = np.concatenate([[0], np.flatnonzero(change) + 1])
    if starts.size == motion.n_samples:
        return motion
    return Motion(
        motion.times_s[starts],
        np.add.reduceat(motion.weights_s, starts),
        motion.configurations[starts],
        v[starts],
        motion.velocity_noise,
        motion.velocity_noise_cov,
        motion.smoothed,
    )


def step_change(motion: Motion) -> np.ndarray | None:
    """δ_t = (q̇_t − q̇_{t−1}) / 2 (T, nv), zero at the first sample; None for smoothed (noisy) data."""
    if motion.smoothed:
        return None
    out = np.zeros_like(motion.velocities)
    out[1:] = 0.5 * np.diff(motion.velocities, axis=0)
    return out
