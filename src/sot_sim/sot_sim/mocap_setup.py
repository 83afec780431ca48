"""The simulated motion capture's setup: tracked bodies, measurement noise, rate and the unknown frames
(``config/mocap.yaml``), as :mod:`sot_sim.mocap` simulates them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from task_recognition.calibration import MocapCalibration
from task_recognition.config import load_yaml, require, typed_fields
from task_recognition.errors import ConfigError
from task_recognition.mocap_ik import check_bodies
from task_recognition.robot import RobotModel

MOCAP_FRAME = "mocap"  # frame id of the mocap's reports (its own world, ^{W_C})


@dataclass
class MocapNoise:
    """Measurement model of the simulated mocap.

    Attributes:
        position_std_m: σ_p per axis of each body position [m].
        orientation_std_deg: σ_o per axis of each body orientation [deg].
        occlusion_probability: probability that a body is missing from a frame.
        flexibility_amplitude_deg: amplitude of the start-up flexibility rocking (0: off) [deg].
        flexibility_frequency_hz: its frequency [Hz].
        flexibility_decay_s: its decay time τ [s].
        flexibility_pivot: frame the robot rocks about (the ankle flexibility: the support sole).
    """

    position_std_m: float = 0.0005  # the defaults of config/mocap.yaml
    orientation_std_deg: float = 0.25
    occlusion_probability: float = 0.01
    flexibility_amplitude_deg: float = 0.0
    flexibility_frequency_hz: float = 8.0
    flexibility_decay_s: float = 0.04
    flexibility_pivot: str = "left_sole_link"

    def validate(self, where: str) -> None:
        for key in ("position_std_m", "orientation_std_deg", "flexibility_amplitude_deg"):
            if not getattr(self, key) >= 0.0:
                msg = f"{where}: {key} must be >= 0, got {getattr(self, key)}"
                raise ConfigError(msg)
        if not 0.0 <= self.occlusion_probability < 1.0:
            msg = f"{where}: occlusion_probability must be in [0, 1), got {self.occlusion_probability}"
            raise ConfigError(msg)
        if not (self.flexibility_frequency_hz > 0.0 and self.flexibility_decay_s > 0.0):
            msg = f"{where}: flexibility_frequency_hz and flexibility_decay_s must be > 0"
            raise ConfigError(msg)

    @staticmethod
    def noiseless() -> "MocapNoise":
        return MocapNoise(0.0, 0.0, 0.0)

    @staticmethod
    def from_dict(doc: dict[str, Any], where: str) -> "MocapNoise":
        values = typed_fields(MocapNoise, doc, where)
        noise = MocapNoise(**values)
        noise.validate(where)
        return noise


@dataclass
class MocapSetup:
    """Contents of ``config/mocap.yaml``: tracked bodies, default noise, rate and the simulated unknown frames."""

    bodies: list[str]
    noise: MocapNoise
    rate_hz: float
    true_frames: MocapCalibration  # the simulated ^W R_{W_C} and ^{M_i}R_{q_i} that calibration must recover
    source: str = "mocap.yaml"


def load_mocap_setup(path: str | Path, robot: RobotModel | None = None) -> MocapSetup:
    """Load and validate ``config/mocap.yaml``."""
    path = Path(path)
    doc = load_yaml(path)
    where = str(path)
    bodies = check_bodies(require(doc, "bodies", where), robot, f"{where} bodies")
    noise_doc = doc.get("noise", {}) or {}
    if not isinstance(noise_doc, dict):
        msg = f"{where}: noise must be a mapping"
        raise ConfigError(msg)
    noise = MocapNoise.from_dict(noise_doc, f"{where} noise")
    try:
        rate_hz = float(doc.get("rate_hz", 200.0))
    except (TypeError, ValueError) as err:
        msg = f"{where}: rate_hz must be a number"
        raise ConfigError(msg) from err
    if not rate_hz > 0.0:
        msg = f"{where}: rate_hz must be > 0"
        raise ConfigError(msg)
    frames = MocapCalibration.from_dict(require(doc, "simulated_frames", where), f"{where} simulated_frames")
    missing = [b for b in bodies if b not in frames.body_offsets]
    if missing:
        msg = f"{where}: simulated_frames.body_offsets has no entry for body {missing[0]!r}"
        raise ConfigError(msg)
    return MocapSetup(bodies, noise, rate_hz, frames, where)


def random_unknown_frames(bodies: list[str], seed: int) -> MocapCalibration:
    """Unknown frames for a simulated mocap: the mocap world a few metres away and turned about the vertical
    (slightly tilted), each virtual body's axes turned arbitrarily about an origin at its link origin (the
    calibration's gauge assumption). Used once to write ``config/mocap.yaml``."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-np.pi, np.pi)
    tilt = rng.normal(0.0, np.radians(1.0), 2)
    world = pin.SE3(pin.rpy.rpyToMatrix(tilt[0], tilt[1], yaw), rng.uniform(-3.0, 3.0, 3) * np.array([1.0, 1.0, 0.1]))
    offsets = {name: pin.SE3(pin.exp3(rng.normal(0.0, 1.0, 3)), np.zeros(3)) for name in bodies}
    return MocapCalibration(world, offsets)
