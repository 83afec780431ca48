"""Observed joint trajectories: the recognizer's input, independent of where they came from.

A :class:`JointTrajectory` holds stamps, joint positions by name (any order, any superset of the model's
joints is fine) and optionally the base placement. :func:`to_configurations` maps it onto the model; when the
base is absent it is reconstructed by keeping the support frame (the left sole) at its reference placement.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .errors import TrajectoryError
from .robot import RobotModel


@dataclass
class JointTrajectory:
    """A sampled joint trajectory.

    Attributes:
        times_s: sample stamps (T,) [s], strictly increasing.
        joint_names: names of the columns of ``positions``.
        positions: joint positions (T, n) [rad].
        base_poses: base placements (T, 7) ``[x, y, z, qx, qy, qz, qw]`` in the world, or None.
        source: where the data came from (for error messages).
        warnings: what was repaired or dropped while reading it, one line each (the result's ``warnings``).
        unknown_names: joint names of the source that were not read (not joints of the robot).
    """

    times_s: np.ndarray
    joint_names: list[str]
    positions: np.ndarray
    base_poses: np.ndarray | None = None
    source: str = "trajectory"
    warnings: list[str] = field(default_factory=list)
    unknown_names: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.times_s = np.asarray(self.times_s, dtype=float).reshape(-1)
        self.positions = np.asarray(self.positions, dtype=float)
        n_samples = self.times_s.size
        if self.positions.shape != (n_samples, len(self.joint_names)):
            msg = f"{self.source}: positions have shape {self.positions.shape}, expected ({n_samples}, {len(self.joint_names)})"
            raise TrajectoryError(msg)
        if self.base_poses is not None:
            self.base_poses = np.asarray(self.base_poses, dtype=float)
            if self.base_poses.shape != (n_samples, 7):
                msg = f"{self.source}: base poses have shape {self.base_poses.shape}, expected ({n_samples}, 7)"
                raise TrajectoryError(msg)

    @property
    def n_samples(self) -> int:
        return int(self.times_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1] - self.times_s[0]) if self.n_samples else 0.0

    def validate(self, min_samples: int = 3) -> None:
        """Raise a :class:`TrajectoryError` if the trajectory cannot be analysed."""
        if self.n_samples < min_samples:
            msg = f"{self.source}: {self.n_samples} samples, at least {min_samples} needed"
            raise TrajectoryError(msg)
        steps = np.diff(self.times_s)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0))
            msg = f"{self.source}: stamps are not strictly increasing at sample {k + 1} (t={self.times_s[k + 1]:.6f} s)"
            raise TrajectoryError(msg)
        bad = ~np.isfinite(self.positions)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            msg = f"{self.source}: non-finite position of {self.joint_names[j]!r} at sample {k}"
            raise TrajectoryError(msg)

    def slice(self, start: int, stop: int | None = None) -> "JointTrajectory":
        """Samples ``start:stop`` as a new trajectory."""
        base = None if self.base_poses is None else self.base_poses[start:stop]
        return JointTrajectory(self.times_s[start:stop], list(self.joint_names), self.positions[start:stop], base,
                               self.source, list(self.warnings), list(self.unknown_names))


def same_trajectory(a: JointTrajectory, b: JointTrajectory) -> bool:
    """Whether ``a`` and ``b`` hold the same data, bit for bit: stamps, names, positions, base poses, source, notes."""
    arrays = [(a.times_s, b.times_s), (a.positions, b.positions)]
    if (a.base_poses is None) != (b.base_poses is None):
        return False
    if a.base_poses is not None:
        arrays.append((a.base_poses, b.base_poses))
    return (a.joint_names == b.joint_names and a.source == b.source and a.warnings == b.warnings
            and a.unknown_names == b.unknown_names and all(np.array_equal(x, y) for x, y in arrays))


def support_base_placement(robot: RobotModel, q: np.ndarray, support_frame_id: int, oMsupport: pin.SE3,
                           data: pin.Data | None = None) -> pin.SE3:
    """Base placement that puts the support frame at ``oMsupport`` given the joint angles of ``q`` (``data``: a
    ``robot.model.createData()`` to reuse, which forward kinematics overwrites)."""
    data = robot.model.createData() if data is None else data
    q_local = q.copy()
    q_local[:7] = pin.SE3ToXYZQUAT(pin.SE3.Identity())
    pin.framesForwardKinematics(robot.model, data, q_local)
    baseMsupport = data.oMf[support_frame_id]
    return oMsupport * baseMsupport.inverse()


def require_joints(trajectory: JointTrajectory, robot: RobotModel) -> dict[str, int]:
    """Column of each joint of ``trajectory``; a :class:`TrajectoryError` if it carries none of the robot's joints
    or lacks one the robot controls (naming them, and the names it has that the robot does not)."""
    index = {name: k for k, name in enumerate(trajectory.joint_names)}
    present = [name for name in robot.actuated_joints if name in index]
    if not present:
        msg = f"{trajectory.source}: none of the robot's joints are in the trajectory (first names: {trajectory.joint_names[:3]})"
        raise TrajectoryError(msg)
    missing = [name for name in robot.controlled_joints if name not in index]
    if missing:
        unknown = [name for name in trajectory.joint_names if name not in set(robot.actuated_joints)]
        unknown += [name for name in trajectory.unknown_names if name not in unknown]
        shown = ", ".join(missing[:4]) + (f" and {len(missing) - 4} more" if len(missing) > 4 else "")
        extra = f"; names the robot does not have: {', '.join(unknown[:4])}" if unknown else ""
        msg = f"{trajectory.source}: no positions of {len(missing)} joint(s) the robot controls: {shown}{extra}"
        raise TrajectoryError(msg)
    return index


def to_configurations(trajectory: JointTrajectory, robot: RobotModel, support_frame_id: int | None = None) -> np.ndarray:
    """Configurations (T, nq) of ``trajectory`` on ``robot``.

    Locked joints (``locked_joints`` of the robot description) the trajectory lacks keep their reference value;
    a trajectory that lacks any joint the robot controls is refused (holding it at its reference value would
    explain the motion of another robot), naming the missing joints. Without base poses on a free-flyer model, the base is placed so
    that ``support_frame_id`` stays where it is in the reference configuration.
    """
    trajectory.validate(min_samples=1)  # one sample has a configuration too (a live follower)
    index = require_joints(trajectory, robot)
    present = [name for name in robot.actuated_joints if name in index]
    q = np.tile(robot.q_reference, (trajectory.n_samples, 1))
    q[:, robot.joint_q_indices(present)] = trajectory.positions[:, [index[name] for name in present]]
    if robot.free_flyer:
        if trajectory.base_poses is not None:
            quat = trajectory.base_poses[:, 3:]
            norms = np.linalg.norm(quat, axis=1)
            if np.any(~np.isfinite(norms)) or np.any(norms < 1e-6):
                msg = f"{trajectory.source}: base orientation is not a valid quaternion"
                raise TrajectoryError(msg)
            q[:, :7] = trajectory.base_poses
            q[:, 3:7] /= norms[:, None]
        else:
            if support_frame_id is None:
                msg = f"{trajectory.source}: no base placement and no support frame to reconstruct it"
                raise TrajectoryError(msg)
            data = robot.model.createData()
            pin.framesForwardKinematics(robot.model, data, robot.q_reference)
            oMsupport = pin.SE3(data.oMf[support_frame_id])
            for k in range(trajectory.n_samples):  # one Data for all (making one costs ~1 ms on Talos, FK 5 µs)
                q[k, :7] = pin.SE3ToXYZQUAT(support_base_placement(robot, q[k], support_frame_id, oMsupport, data))
    return q


def decimated(trajectory: JointTrajectory, max_rate_hz: float) -> tuple[JointTrajectory, int]:
    """Every k-th sample of ``trajectory`` so that its rate is at most ``max_rate_hz`` (0: no limit); (trajectory, k).

    A 1 kHz stream carries five times the samples of the paper's 200 Hz for the same motion; the analysis needs
    the motion, not the rate (exact samples stay exact), and its cost grows with the samples."""
    if max_rate_hz <= 0.0 or trajectory.n_samples < 3:
        return trajectory, 1
    rate_hz = 1.0 / float(np.median(np.diff(trajectory.times_s)))
    step = int(np.ceil(rate_hz / max_rate_hz - 1e-9))
    if step <= 1:
        return trajectory, 1
    keep = slice(0, None, step)
    base = None if trajectory.base_poses is None else trajectory.base_poses[keep]
    return JointTrajectory(trajectory.times_s[keep], list(trajectory.joint_names), trajectory.positions[keep], base,
                           trajectory.source), step
