"""Motion-capture calibration: the constant displacements of eq. (12).

The mocap system reports the placement ``^{W_C}R̂_{M_i}(t)`` of a virtual body ``M_i`` in its own world frame
``W_C``. The robot model gives the placement ``^W R_{q_i}(q)`` of link ``q_i`` in the model world ``W``.
Eq. (12) relates them through two constant displacements::

    ^W R̂_{q_i}(t) = ^W R_{W_C} · ^{W_C}R̂_{M_i}(t) · ^{M_i}R_{q_i}                (12)

:class:`MocapCalibration` holds ``^W R_{W_C}`` (``world_from_mocap``) and every ``^{M_i}R_{q_i}``
(``body_offsets[name]``) and applies eq. (12) to a frame of measurements; :func:`calibrate` estimates them
from a static recording of the robot at a known configuration ``q_ref`` (half-sitting).

What one static configuration identifies (the gauge): for any rigid displacement ``G``, the pair
``(^W R_{W_C} · G, M_i⁻¹ G⁻¹ M_i · ^{M_i}R_{q_i})`` reproduces the same model placements at ``q_ref`` exactly,
so the data alone cannot fix ``^W R_{W_C}`` — and a wrong ``G`` *does* matter away from ``q_ref`` (it
conjugates every body motion). We resolve it with the assumption the mocap skeleton is built on: **each
virtual body's origin is at its link's origin** (segments are placed at the joint centres; only the axes of
the virtual body are arbitrary). Then the body positions alone determine ``^W R_{W_C}`` as the least-squares
rigid fit of the measured body origins onto the model's link origins (a Kabsch/Wahba fit by
``scipy.spatial.transform.Rotation.align_vectors``, ≥ 3 non-collinear bodies), and each offset is then exact:
``^{M_i}R_{q_i} = (^W R_{W_C} · ^{W_C}R̄_{M_i})⁻¹ · ^W R_{q_i}(q_ref)``. Its rotation is the virtual body's
axis offset; its translation is what the rigid fit could not explain for that body (noise, or a virtual-body
origin that is not at the link origin), reported as the per-body residual. If the origins are in fact
displaced, ``^W R_{W_C}`` is biased by roughly the displacement divided by the spread of the bodies.

The measurement of each body is averaged over the static recording (positions: mean; orientations: the
chordal L2 mean of ``scipy.spatial.transform.Rotation.mean``), skipping occluded frames (NaN).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml
from scipy.spatial.transform import Rotation

from .config import load_yaml, require
from .errors import ConfigError, SolverError
from .robot import RobotModel
from .tasks.se3 import placement_from_list, placement_to_list


@dataclass
class MocapCalibration:
    """The constants of eq. (12).

    Attributes:
        world_from_mocap: ``^W R_{W_C}``, the mocap world frame in the model world.
        body_offsets: ``^{M_i}R_{q_i}`` per tracked body name (the link frame in the virtual body's frame).
    """

    world_from_mocap: pin.SE3
    body_offsets: dict[str, pin.SE3]

    def apply(self, bodies: list[str], measured: np.ndarray) -> list[pin.SE3 | None]:
        """Eq. (12) on one frame: model-world placements of ``bodies`` from mocap poses (B, 7) xyzquat.

        A body whose pose is not finite (occluded) gives None.
        """
        out: list[pin.SE3 | None] = []
        for name, pose in zip(bodies, measured):
            if not np.all(np.isfinite(pose)) or np.linalg.norm(pose[3:]) < 1e-9:
                out.append(None)
                continue
            offset = self.body_offsets.get(name)
            if offset is None:
                msg = f"calibration has no offset for tracked body {name!r} (has: {', '.join(self.body_offsets)})"
                raise ConfigError(msg)
            pose = np.array(pose, dtype=float)
            pose[3:] /= np.linalg.norm(pose[3:])
            out.append(self.world_from_mocap * pin.XYZQUATToSE3(pose) * offset)
        return out

    def to_dict(self) -> dict:
        return {
            "world_from_mocap": placement_to_list(self.world_from_mocap),
            "body_offsets": {name: placement_to_list(m) for name, m in self.body_offsets.items()},
        }

    @staticmethod
    def from_dict(doc: dict, where: str) -> "MocapCalibration":
        def placement(value: object, key: str) -> pin.SE3:
            try:
                arr = np.asarray(value, dtype=float).reshape(-1)
            except (TypeError, ValueError) as err:
                msg = f"{where}: {key} must be 7 numbers [x, y, z, qx, qy, qz, qw], got {value!r}"
                raise ConfigError(msg) from err
            if arr.size != 7 or not np.all(np.isfinite(arr)) or np.linalg.norm(arr[3:]) < 1e-9:
                msg = f"{where}: {key} must be 7 finite numbers [x, y, z, qx, qy, qz, qw] with a non-zero quaternion, got {value!r}"
                raise ConfigError(msg)
            arr[3:] /= np.linalg.norm(arr[3:])
            return placement_from_list(list(arr))

        offsets = require(doc, "body_offsets", where)
        if not isinstance(offsets, dict) or not offsets:
            msg = f"{where}: body_offsets must be a non-empty mapping body name -> [x, y, z, qx, qy, qz, qw]"
            raise ConfigError(msg)
        return MocapCalibration(
            world_from_mocap=placement(require(doc, "world_from_mocap", where), "world_from_mocap"),
            body_offsets={str(name): placement(value, f"body_offsets.{name}") for name, value in offsets.items()},
        )

    @staticmethod
    def identity(bodies: list[str]) -> "MocapCalibration":
        """No displacement at all (a mocap whose frames coincide with the model's)."""
        return MocapCalibration(pin.SE3.Identity(), {name: pin.SE3.Identity() for name in bodies})


def load_calibration(path: str | Path) -> MocapCalibration:
    """Read a calibration file (``config/mocap_calibration.yaml``, as written by :func:`save_calibration`)."""
    path = Path(path)
    return MocapCalibration.from_dict(load_yaml(path), str(path))


@dataclass
class CalibrationResult:
    """Estimated calibration and its quality.

    Attributes:
        calibration: the estimate of eq. (12)'s constants.
        position_residual_m: per body, the distance between its measured origin mapped by ``^W R_{W_C}`` and
            its link origin at ``q_ref`` [m] (the part of the body offset the gauge assumption leaves).
        samples: per body, how many non-occluded frames were averaged.
        orientation_spread_deg: per body, RMS angle of the frames around their mean orientation [deg].
    """

    calibration: MocapCalibration
    position_residual_m: dict[str, float]
    samples: dict[str, int]
    orientation_spread_deg: dict[str, float] = field(default_factory=dict)


def average_placements(bodies: list[str], poses: np.ndarray, where: str) -> tuple[list[pin.SE3], list[int], list[float]]:
    """Mean placement of each body over a static recording ``poses`` (T, B, 7), occluded frames skipped."""
    means, counts, spreads = [], [], []
    for b, name in enumerate(bodies):
        frames = poses[:, b, :]
        ok = np.all(np.isfinite(frames), axis=1) & (np.linalg.norm(np.nan_to_num(frames[:, 3:]), axis=1) > 1e-9)
        if not ok.any():
            msg = f"{where}: body {name!r} is occluded in every frame of the calibration recording"
            raise SolverError(msg)
        rotations = Rotation.from_quat(frames[ok, 3:])  # scalar-last, as geometry_msgs and pinocchio
        mean_rot = rotations.mean()
        spread = (mean_rot.inv() * rotations).magnitude()
        means.append(pin.SE3(mean_rot.as_matrix(), frames[ok, :3].mean(axis=0)))
        counts.append(int(ok.sum()))
        spreads.append(float(np.degrees(np.sqrt(np.mean(spread**2)))))
    return means, counts, spreads


def calibrate(
    robot: RobotModel, q_ref: np.ndarray, bodies: list[str], poses: np.ndarray, where: str = "calibration recording"
) -> CalibrationResult:
    """Estimate eq. (12)'s constants from mocap poses (T, B, 7) of the robot standing still at ``q_ref``.

    See the module docstring for the gauge assumption (virtual-body origins at link origins).
    """
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 3 or poses.shape[1:] != (len(bodies), 7):
        msg = f"{where}: mocap poses have shape {poses.shape}, expected (T, {len(bodies)}, 7)"
        raise SolverError(msg)
    if len(bodies) < 3:
        msg = f"{where}: {len(bodies)} tracked bodies; the world frame needs at least 3 non-collinear ones"
        raise SolverError(msg)
    measured, counts, spreads = average_placements(bodies, poses, where)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q_ref, dtype=float))
    model_placements = [pin.SE3(data.oMf[robot.frame_id(name)]) for name in bodies]
    p_model = np.array([m.translation for m in model_placements])  # (B, 3) in W
    p_mocap = np.array([m.translation for m in measured])  # (B, 3) in W_C
    c_model, c_mocap = p_model.mean(axis=0), p_mocap.mean(axis=0)
    spread = np.linalg.svd(p_mocap - c_mocap, compute_uv=False)
    if spread[1] < 1e-3 * max(spread[0], 1e-12):
        msg = f"{where}: the tracked bodies are collinear at the calibration configuration; the world frame is not identifiable"
        raise SolverError(msg)
    rotation, _ = Rotation.align_vectors(p_model - c_model, p_mocap - c_mocap)  # Wahba/Kabsch fit, W <- W_C
    world_rot = rotation.as_matrix()
    world_from_mocap = pin.SE3(world_rot, c_model - world_rot @ c_mocap)
    offsets: dict[str, pin.SE3] = {}
    residuals: dict[str, float] = {}
    for name, meas, target in zip(bodies, measured, model_placements):
        offsets[name] = (world_from_mocap * meas).actInv(target)  # eq. 12 solved for ^{M_i}R_{q_i}
        residuals[name] = float(np.linalg.norm(world_from_mocap.act(meas.translation) - target.translation))
    return CalibrationResult(
        calibration=MocapCalibration(world_from_mocap, offsets),
        position_residual_m=residuals,
        samples=dict(zip(bodies, counts)),
        orientation_spread_deg=dict(zip(bodies, spreads)),
    )


def save_calibration(result: CalibrationResult, path: str | Path, source: str) -> None:
    """Write ``result`` as YAML (``world_from_mocap``, ``body_offsets``, and the residuals as information)."""
    doc = {
        "source": source,
        "gauge": "virtual-body origins at link origins (see task_recognition/calibration.py)",
        **result.calibration.to_dict(),
        "position_residual_m": {name: round(v, 6) for name, v in result.position_residual_m.items()},
        "samples": result.samples,
    }
    header = "# Mocap calibration of eq. (12) (task_recognition/calibration.py), as `task-recognition calibrate BAG` writes it.\n# Placements: [x, y, z, qx, qy, qz, qw].\n"
    try:
        Path(path).write_text(header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None), encoding="utf-8")
    except OSError as err:
        msg = f"cannot write calibration {path}: {err.strerror or err}"
        raise ConfigError(msg) from err
