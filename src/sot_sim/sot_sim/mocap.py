"""Simulated motion capture: what a 10-camera system reports while the robot moves.

For every frame and tracked body i the simulator outputs ``^{W_C}R̂_{M_i}`` — the inverse of eq. (12)
(:mod:`task_recognition.calibration`) applied to the model placement, plus measurement noise::

    ^{W_C}R̂_{M_i}(t) = (^W R_{W_C})⁻¹ · ^W R_{q_i}(q(t)) · (^{M_i}R_{q_i})⁻¹ · N_i(t)

with the unknown frames ``^W R_{W_C}`` and ``^{M_i}R_{q_i}`` of ``config/mocap.yaml`` (``simulated_frames``),
``N_i = (exp3(δθ), δp)``: δp ~ N(0, σ_p² I) [m] in the mocap frame, δθ ~ N(0, σ_o² I) [rad] in the body frame.
A body is occluded in a frame with probability ``occlusion_probability`` (its pose is NaN). Optionally the
start-up ankle flexibility the paper skips (Sec. VI-A, first 100 ms) is added: the whole robot rocks about the
pivot frame's y axis by ``A · e^{−t/τ} · sin(2π f t)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from task_recognition.calibration import MocapCalibration
from task_recognition.errors import ConfigError
from task_recognition.mocap_ik import check_bodies
from task_recognition.robot import RobotModel

from .mocap_setup import MocapNoise, MocapSetup


@dataclass
class MocapRecording:
    """Simulated mocap frames.

    Attributes:
        times_s: frame stamps (T,) [s].
        bodies: tracked body names (order of ``poses``' second axis).
        poses: ``^{W_C}R̂_{M_i}`` (T, B, 7) ``[x, y, z, qx, qy, qz, qw]``; NaN rows for occluded bodies.
    """

    times_s: np.ndarray
    bodies: list[str]
    poses: np.ndarray
    occluded: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))  # (T, B)


class MocapSimulator:
    """Turns robot configurations into mocap frames (see module docstring)."""

    def __init__(
        self, robot: RobotModel, bodies: list[str], true_frames: MocapCalibration, noise: MocapNoise, seed: int = 0
    ) -> None:
        self.robot = robot
        self.bodies = check_bodies(bodies, robot, "mocap bodies")
        noise.validate("mocap noise")
        self.noise = noise
        self.frame_ids = [robot.frame_id(name) for name in self.bodies]
        missing = [b for b in self.bodies if b not in true_frames.body_offsets]
        if missing:
            msg = f"simulated mocap frames have no offset for body {missing[0]!r}"
            raise ConfigError(msg)
        self.mocap_from_world = true_frames.world_from_mocap.inverse()
        self.inverse_offsets = [true_frames.body_offsets[b].inverse() for b in self.bodies]
        self.pivot_id = robot.frame_id(noise.flexibility_pivot)
        self.rng = np.random.default_rng(seed)
        self.data = robot.model.createData()
        self._pivot: pin.SE3 | None = None

    def reset(self) -> None:
        """Start a new motion: the flexibility pivot is taken again from the next frame."""
        self._pivot = None

    def flexibility(self, t_s: float) -> pin.SE3:
        """World-frame rocking displacement at time ``t_s`` after the start (identity when off)."""
        amp = np.radians(self.noise.flexibility_amplitude_deg)
        if amp == 0.0 or self._pivot is None:
            return pin.SE3.Identity()
        angle = amp * np.exp(-t_s / self.noise.flexibility_decay_s) * np.sin(2.0 * np.pi * self.noise.flexibility_frequency_hz * t_s)
        rock = pin.SE3(pin.exp3(angle * self._pivot.rotation[:, 1]), np.zeros(3))
        return pin.SE3(np.eye(3), self._pivot.translation) * rock * pin.SE3(np.eye(3), -self._pivot.translation)

    def frame(self, q: np.ndarray, t_s: float = 0.0) -> np.ndarray:
        """One mocap frame (B, 7) of configuration ``q`` at ``t_s`` seconds after the start of the motion."""
        pin.framesForwardKinematics(self.robot.model, self.data, np.asarray(q, dtype=float))
        if self._pivot is None:
            self._pivot = pin.SE3(self.data.oMf[self.pivot_id])
        rock = self.flexibility(t_s)
        out = np.empty((len(self.bodies), 7))
        sigma_p, sigma_o = self.noise.position_std_m, np.radians(self.noise.orientation_std_deg)
        for b, fid in enumerate(self.frame_ids):
            pose = self.mocap_from_world * rock * self.data.oMf[fid] * self.inverse_offsets[b]
            if sigma_o > 0.0:
                pose = pose * pin.SE3(pin.exp3(self.rng.normal(0.0, sigma_o, 3)), np.zeros(3))
            xyzquat = pin.SE3ToXYZQUAT(pose)
            if sigma_p > 0.0:
                xyzquat[:3] += self.rng.normal(0.0, sigma_p, 3)
            out[b] = xyzquat
        if self.noise.occlusion_probability > 0.0:
            out[self.rng.random(len(self.bodies)) < self.noise.occlusion_probability] = np.nan
        return out

    def record(self, times_s: np.ndarray, configurations: np.ndarray) -> MocapRecording:
        """Mocap frames of a sampled motion (T,), (T, nq)."""
        times_s = np.asarray(times_s, dtype=float)
        self.reset()
        t0 = float(times_s[0]) if times_s.size else 0.0
        poses = np.array([self.frame(q, float(t) - t0) for t, q in zip(times_s, configurations)])
        return MocapRecording(times_s, list(self.bodies), poses, ~np.all(np.isfinite(poses), axis=2))


def simulator_from_setup(robot: RobotModel, setup: MocapSetup, noise: MocapNoise | None = None, seed: int = 0) -> MocapSimulator:
    """A simulator of ``setup``'s bodies and unknown frames with ``noise`` (default: the setup's)."""
    return MocapSimulator(robot, setup.bodies, setup.true_frames, noise if noise is not None else replace(setup.noise), seed)


def calibration_recording(simulator: MocapSimulator, q_ref: np.ndarray, duration_s: float, rate_hz: float) -> MocapRecording:
    """Mocap frames of the robot standing still at ``q_ref`` (the input of :func:`task_recognition.calibration.calibrate`)."""
    steps = max(1, int(round(duration_s * rate_hz)))
    q = np.tile(np.asarray(q_ref, dtype=float), (steps, 1))
    return simulator.record(np.arange(steps) / rate_hz, q)
