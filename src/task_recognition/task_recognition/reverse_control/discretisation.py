"""Systematic velocity errors of the data as recorded: publish rate ≠ control rate, quantised encoders.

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

Quantised encoders (positions on a grid of one count, 2π / counts) are noisy data, smoothed, but their error is
not white: a joint slower than a count per smoothing window is a staircase, and its smoothed velocity is zero
between steps and a bump at each — an error of the joint's own speed, far above what the white-noise model of
the same σ predicts. The grid is read from the data (:func:`encoder_quanta`); the error is then estimated by
re-quantising the smoothed trajectory onto the same grid and preparing it as the recording was: the difference
of the two velocity estimates is a sample of the quantisation error along the same path (the same joints cross
the same counts at nearly the same times), and its part outside the selected rows joins the threshold as δ does.

Smoothing itself is biased where the motion curves within a window — most at the start of a motion driven by
stiff tasks, where the local cubic of the first half-window (one-sided) cannot follow the exponential. The bias
is measured from the data by the change of the derivative when the window is doubled (:func:`smoothing_errors`):
a bias growing as a power ≥ 3 of the window changes by at least as much as it is, so this overestimates it
where the Taylor model holds and measures it where the motion is too fast for the window. Its part outside the
selected rows joins the threshold too, less the velocity noise that the change carries (the noise of the
difference of the two derivative filters): on noisy data (motion capture) it is mostly that noise.

A smoothed derivative is also the velocity *at* each sample, while a controller publishing at its own rate
held q̇_t over the step after it: the criterion holds half a step later, an offset of Δt q̈ / 2 that is large
where stiff tasks start (the same first-order error as δ for exact data, from the other side). Whether the data
came from such a controller is unknown (motion capture of a robot has no offset), so the offset, estimated from
the second derivative of the same filter, joins the threshold as the other fields do, less its noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.signal import savgol_filter

from ..motion import SMOOTHING_ORDER, FilterTerms, Motion, encoder_quanta, filter_gains
from ..robot import RobotModel
from ..trajectory import JointTrajectory, to_configurations

SAME_VELOCITY = 1e-9  # relative to the RMS speed: consecutive velocities this close are one control step


def _rms_speed(velocities: np.ndarray) -> float:
    """RMS over the samples of ‖q̇_t‖: the scale of "at round-off" (:data:`SAME_VELOCITY`)."""
    return float(np.sqrt(np.mean(np.sum(velocities**2, axis=1))))


def control_steps(motion: Motion) -> Motion:
    """``motion`` with each run of equal consecutive velocities reduced to its first sample (exact data only)."""
    if motion.smoothed or motion.n_samples < 3:
        return motion
    v = motion.velocities
    rms = _rms_speed(v)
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
        motion.smoothing_window,
        motion.at_rest,
    )


def step_change(motion: Motion, bounded: np.ndarray | None = None) -> np.ndarray | None:
    """δ_t (T, nv): half the change of each velocity coordinate over one sample, the smaller in magnitude of the
    backward and forward changes (zero where they differ in sign: minmod); the forward change at the first
    sample and the backward one at the last — unless a bound takes or releases hold over that step (``bounded``
    (T, nv), :func:`.bounds.at_bounds`), a kink: then the minmod of it and the neighbouring change; zero at
    samples at rest; None for smoothed (noisy) data.

    Where the motion is smooth, both changes are Δt q̈ and either is the first-order error of a forward
    difference; where the velocity has a kink — a bound that starts or stops holding a joint, a task entering
    the stack — one of them is the jump, which a forward difference from a controller at the publish rate does
    not err by, and the smaller one is kept. At the ends there is one change only, the error where the motion
    is smooth; where a bound changes hold over the end step it is a kink, and the neighbouring change stands in
    for the missing one: velocity bounds that take hold at the first step made the forward change of the first
    sample a jump of most joints (pink+limits, seed 0: δ_0 was 99.8 % of the whole ε, 7.8e-4 of the motion, and
    a wrong set reached it). (The neighbouring change at every first sample lost the real error of a stiff
    start published at half the control rate: 100hz, a spurious com.) A sample at rest (its velocity at
    round-off, as in :func:`control_steps`) is exact: nothing moved over its step. This matters at the first sample, which has
    no backward change to compare with: a robot at rest until a task enters is one long control step
    (:func:`control_steps`) whose forward change is the task's onset jump, not an error of the data."""
    if motion.smoothed:
        return None
    v = motion.velocities
    change = 0.5 * np.diff(v, axis=0)  # (T-1, nv): change from t to t+1
    if change.shape[0] == 0:
        return np.zeros_like(v)
    first, last = change[:1], change[-1:]
    if bounded is not None and change.shape[0] > 1:  # a bound changing hold over an end step: a kink
        first = change[1:2] if np.any(bounded[0] != bounded[1]) else first
        last = change[-2:-1] if np.any(bounded[-1] != bounded[-2]) else last
    backward = np.vstack([first, change])  # at t: change from t-1 to t (at t = 0: see above)
    forward = np.vstack([change, last])  # at t: change from t to t+1 (at the last sample: see above)
    delta = np.where(backward * forward > 0.0, np.sign(backward) * np.minimum(np.abs(backward), np.abs(forward)), 0.0)
    at_rest = np.linalg.norm(v, axis=1) <= SAME_VELOCITY * _rms_speed(v)
    delta[at_rest] = 0.0
    return delta


@dataclass(frozen=True)
class VelocityErrors:
    """Systematic velocity errors of a motion: ``fields`` (K, T, nv), and for each field the velocity noise it
    carries, ``noise_share`` (K,), as a multiple of the motion's own velocity noise (its part of the field's
    energy is not an error of the data and is not counted twice: :meth:`NoiseFloor.discretisation`)."""

    fields: np.ndarray
    noise_share: np.ndarray

    def every(self, step: int) -> "VelocityErrors":
        return VelocityErrors(self.fields[:, ::step], self.noise_share)

    def masked(self, mask: np.ndarray) -> "VelocityErrors":
        return VelocityErrors(self.fields * mask, self.noise_share)


def velocity_errors(trajectory: JointTrajectory, motion: Motion, robot: RobotModel, support_frame_id: int,
                    skip_ms: float = 0.0, bounded: np.ndarray | None = None) -> VelocityErrors | None:
    """The systematic velocity errors expected in ``motion`` (prepared from ``trajectory``), which the
    termination threshold takes into account (:meth:`NoiseFloor.discretisation`; ``bounded`` as
    :func:`step_change` takes it): δ of forward differences for
    exact data; the smoothing bias, the held-velocity offset and, for encoders on a grid, the quantisation error
    for smoothed data."""
    if not motion.smoothed:
        change = step_change(motion, bounded)
        return None if change is None else VelocityErrors(change[None], np.zeros(1))
    bias, offset = smoothing_errors(trajectory, motion, robot, support_frame_id, skip_ms)
    fields = [bias, offset]
    window, samples = motion.smoothing_window, motion.n_samples
    shares = [_noise_share(((1.0, _wider(window, samples), 1), (-1.0, window, 1)), window, samples),  # the bias
              _noise_share(((0.5, window, 2),), window, samples)]  # the held-velocity offset
    quantised = quantisation_error(trajectory, motion, robot, support_frame_id, skip_ms)
    if quantised is not None:  # the rounding error of a smooth path: no noise of its own
        fields.append(quantised)
        shares.append(0.0)
    return VelocityErrors(np.stack(fields), np.asarray(shares))


def _wider(window: int, samples: int) -> int:
    """The doubled window of :func:`smoothing_errors` (odd, at most the samples)."""
    return min(2 * window - 1, samples if samples % 2 else samples - 1)


def _noise_share(terms: FilterTerms, window: int, samples: int) -> float:
    """The white noise that an error field made by the Savitzky–Golay filter of ``terms`` (unit sample period)
    carries, as a multiple of the noise of the velocity itself (the first-derivative filter of ``window``), both
    summed over the ``samples`` with their edge rows (:func:`~task_recognition.motion.filter_gains`: within half a
    window of either end both are several times their centre values, and not by the same factor)."""
    return float(np.sum(filter_gains(terms, samples)) / np.sum(filter_gains(((1.0, window, 1),), samples)))


def smoothing_errors(trajectory: JointTrajectory, motion: Motion, robot: RobotModel, support_frame_id: int,
                     skip_ms: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Two (T, nv) systematic errors of the Savitzky–Golay velocity of ``motion`` (smoothed data prepared from
    ``trajectory``):

    * its smoothing bias: the change of the velocity when the window is doubled (see module docstring);
    * the held-velocity offset Δt q̈ / 2: a smoothed derivative is the velocity *at* the sample, while a
      controller that publishes at its own rate held q̇_t over the step that follows it — the velocity the
      row-space criterion holds for is half a step later (q̈ from the second derivative of the same filter).
      Measured on quantised pink motions (seed 0, motion 41): the smoothed velocity's error was this offset to
      98 % (2.2e-4 of the motion, nearly all in the stiff first eighth), 16 times the smoothing-bias estimate.
    """
    model = robot.model
    configurations = to_configurations(_kept(trajectory, skip_ms), robot, support_frame_id)
    reference = configurations[0]
    xi = np.array([pin.difference(model, reference, q) for q in configurations])
    window = motion.smoothing_window
    period = float(np.median(motion.weights_s))
    wider = _wider(window, xi.shape[0])
    change = (savgol_filter(xi, wider, SMOOTHING_ORDER, deriv=1, delta=period, axis=0, mode="interp")
              - savgol_filter(xi, window, SMOOTHING_ORDER, deriv=1, delta=period, axis=0, mode="interp"))
    offset = 0.5 * period * savgol_filter(xi, window, SMOOTHING_ORDER, deriv=2, delta=period, axis=0, mode="interp")
    smoothed = savgol_filter(xi, window, SMOOTHING_ORDER, axis=0, mode="interp")
    maps = [pin.dIntegrate(model, reference, x, pin.ArgumentPosition.ARG1) for x in smoothed]
    bias = np.array([m @ c for m, c in zip(maps, change)])
    held = np.array([m @ c for m, c in zip(maps, offset)])
    return bias * robot.controlled_mask, held * robot.controlled_mask


def _kept(trajectory: JointTrajectory, skip_ms: float) -> JointTrajectory:
    """``trajectory`` without the samples that ``skip_ms`` drops (as :func:`prepare_motion` drops them)."""
    keep = trajectory.times_s - trajectory.times_s[0] >= skip_ms / 1000.0 - 1e-12
    return trajectory.slice(int(np.argmax(keep)))


def quantisation_error(trajectory: JointTrajectory, motion: Motion, robot: RobotModel, support_frame_id: int,
                       skip_ms: float = 0.0) -> np.ndarray | None:
    """(T, nv) a sample of the velocity error that quantised encoders put in ``motion`` (smoothed data prepared
    from ``trajectory``), or None when no joint is on a grid: the Savitzky–Golay derivative (the window
    ``motion`` was smoothed with) of the rounding error Q(x) − x along the smoothed path x (see module docstring)."""
    if not motion.smoothed:
        return None
    quanta = encoder_quanta(_kept(trajectory, skip_ms))
    if not quanta.any():
        return None
    model = robot.model
    smooth = motion.configurations
    rounded = smooth.copy()
    for j, name in enumerate(trajectory.joint_names):
        if quanta[j] > 0.0 and model.existJointName(name):
            iq = model.joints[model.getJointId(name)].idx_q
            rounded[:, iq] = np.round(smooth[:, iq] / quanta[j]) * quanta[j]
    if robot.free_flyer and trajectory.base_poses is None:  # the base follows the joints (support held)
        smooth, rounded = (_with_support_base(q, robot, support_frame_id) for q in (smooth, rounded))
    error = np.array([pin.difference(model, a, b) for a, b in zip(smooth, rounded)])  # (T, nv) Q(x) − x
    period = float(np.median(motion.weights_s))
    velocity = savgol_filter(error, motion.smoothing_window, SMOOTHING_ORDER, deriv=1, delta=period, axis=0, mode="interp")
    return velocity * robot.controlled_mask


def _with_support_base(q: np.ndarray, robot: RobotModel, support_frame_id: int) -> np.ndarray:
    """``q`` (T, nq) with each base placed so that the support frame stays where it is in the reference."""
    trajectory = JointTrajectory(np.arange(q.shape[0], dtype=float), list(robot.actuated_joints),
                                 q[:, robot.joint_q_indices(list(robot.actuated_joints))])
    return to_configurations(trajectory, robot, support_frame_id)
