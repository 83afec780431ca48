"""What a robot's state publisher does to a controller's motion: publish rate, encoder quantisation, stamp jitter.

Applies to any generator's :class:`~task_recognition.trajectory.JointTrajectory` sampled at the control rate
(the stack of tasks, pink). A controller applies a constant velocity over each control period, so between two
control samples the motion is the geodesic between them: joints linearly, the base along the SE(3) geodesic
(``interpolation="linear"``, exact for these controllers); ``"hold"`` republishes the last control sample
(a publisher faster than its controller that does not interpolate). Publishing at 100 Hz from 200 Hz keeps every
other sample. Encoders quantise joint angles to ``2π / counts`` [rad] (the base placement, an estimate, is not
quantised). Stamps carry uniform jitter of ±``jitter_s`` around the nominal publish time while the positions are
those at the nominal time (the stamp is taken late or early, the sample is not); the jitter must stay below half
a publish period so that stamps stay ordered.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from task_recognition.errors import ConfigError
from task_recognition.trajectory import JointTrajectory


class Interpolation(enum.Enum):
    """How a publisher faster than the controller fills the samples between control samples."""

    LINEAR = "linear"
    HOLD = "hold"


@dataclass(frozen=True)
class Sampling:
    """A state publisher: rate [Hz] (None: the control rate), encoder counts per revolution (None: exact),
    stamp jitter amplitude [s], interpolation between control samples."""

    rate_hz: float | None = None
    encoder_counts: int | None = None
    jitter_s: float = 0.0
    interpolation: Interpolation = Interpolation.LINEAR

    @property
    def identity(self) -> bool:
        return self.rate_hz is None and self.encoder_counts is None and self.jitter_s == 0.0

    @property
    def quantum_rad(self) -> float | None:
        """One encoder count [rad]."""
        return None if self.encoder_counts is None else 2.0 * np.pi / self.encoder_counts


def _interpolate_base(base: np.ndarray, left: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Base placements (N, 7) on the SE(3) geodesic from sample ``left`` to ``left + 1`` at fractions ``u``."""
    out = np.empty((left.size, 7))
    for k, (i, frac) in enumerate(zip(left, u)):
        a = pin.XYZQUATToSE3(base[i])
        if frac == 0.0:
            out[k] = base[i]
            continue
        b = pin.XYZQUATToSE3(base[i + 1])
        out[k] = pin.SE3ToXYZQUAT(a * pin.exp6(frac * pin.log6(a.actInv(b)).vector))
    return out


def resample(trajectory: JointTrajectory, sampling: Sampling, seed: int = 0) -> JointTrajectory:
    """``trajectory`` (control samples, uniform stamps) as the publisher ``sampling`` would publish it.

    Publish times are ``t0 + k / rate_hz`` up to the last control sample. Raises :class:`ConfigError` for a
    non-positive rate, fewer than 2 encoder counts or jitter not below half a publish period.
    """
    if sampling.identity:
        return trajectory
    times = trajectory.times_s
    control_dt = float(np.median(np.diff(times)))
    rate = sampling.rate_hz if sampling.rate_hz is not None else 1.0 / control_dt
    where = f"{trajectory.source}: sampling"
    if not rate > 0.0:
        raise ConfigError(f"{where}: rate_hz must be > 0, got {rate}")
    if sampling.encoder_counts is not None and sampling.encoder_counts < 2:
        raise ConfigError(f"{where}: encoder_counts must be ≥ 2, got {sampling.encoder_counts}")
    period = 1.0 / rate
    if not 0.0 <= sampling.jitter_s < period / 2.0:
        raise ConfigError(f"{where}: jitter_s must be in [0, {period / 2.0:g}) s at {rate:g} Hz, got {sampling.jitter_s}")
    count = int(np.floor((times[-1] - times[0]) * rate + 1e-9)) + 1
    nominal = times[0] + np.arange(count) * period
    position = np.clip((nominal - times[0]) / control_dt, 0.0, times.size - 1)  # in control samples
    left = np.minimum(np.floor(position + 1e-9).astype(int), times.size - 1)
    u = np.where(left < times.size - 1, position - left, 0.0)
    u[np.abs(u) < 1e-9] = 0.0
    if sampling.interpolation is Interpolation.HOLD:
        u[:] = 0.0
    right = np.minimum(left + 1, times.size - 1)
    positions = (1.0 - u)[:, None] * trajectory.positions[left] + u[:, None] * trajectory.positions[right]
    base = None if trajectory.base_poses is None else _interpolate_base(trajectory.base_poses, left, u)
    quantum = sampling.quantum_rad
    if quantum is not None:
        positions = np.round(positions / quantum) * quantum
    stamps = nominal
    if sampling.jitter_s > 0.0:
        stamps = nominal + np.random.default_rng(seed).uniform(-sampling.jitter_s, sampling.jitter_s, size=count)
    return JointTrajectory(stamps, list(trajectory.joint_names), positions, base, source=trajectory.source)
