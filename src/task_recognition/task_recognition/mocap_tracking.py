"""Motion capture to joint trajectories: the per-frame IK (:mod:`task_recognition.mocap_ik`) run along a stream
or a recording, each frame warm-started from the last solved one.

:class:`MocapTracker` holds that warm start (the mocap IK node and :func:`solve_recording` both use it); until a
frame is solved, each frame starts afresh from its own measurement (:meth:`MocapIK.cold_start`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .calibration import MocapCalibration
from .errors import SolverError
from .mocap_ik import IKFrame, MocapIK
from .robot import RobotModel
from .trajectory import JointTrajectory


class MocapTracker:
    """Frame-by-frame IK of one mocap stream (eq. 10–12), warm-started from the last solved frame.

    ``q_start`` (nq,) is the guess of the cold starts (default the robot's reference configuration).
    """

    def __init__(self, ik: MocapIK, calibration: MocapCalibration, q_start: np.ndarray | None = None) -> None:
        self.ik, self.calibration = ik, calibration
        self.q_start = None if q_start is None else np.asarray(q_start, dtype=float)
        self.last_q: np.ndarray | None = None  # the last solved configuration (nq,), None until one is solved

    def track(self, poses: np.ndarray) -> IKFrame:
        """Solve one frame of raw mocap poses (B, 7) [xyzquat in mocap order, NaN rows when occluded]."""
        start = time.perf_counter()
        frame = self.track_targets(self.calibration.apply(self.ik.bodies, poses))
        frame.solve_time_s = time.perf_counter() - start
        return frame

    def track_targets(self, targets: list[pin.SE3 | None]) -> IKFrame:
        """Solve one frame of calibrated body placements ``^W R̂_i`` (None when occluded)."""
        q_warm = self.last_q if self.last_q is not None else self.ik.cold_start(targets, self.q_start)
        frame = self.ik.solve(targets, q_warm)
        if frame.ok:
            self.last_q = frame.q
        return frame


@dataclass
class IKTrajectory:
    """IK of a whole recording.

    Attributes:
        trajectory: the solved frames as a joint trajectory with base poses (failed frames left out).
        configurations: the solved configurations (T_ok, nq).
        frames: per input frame, its :class:`IKFrame` (same order as the input).
    """

    trajectory: JointTrajectory
    configurations: np.ndarray
    frames: list[IKFrame] = field(default_factory=list)

    @property
    def failures(self) -> list[tuple[int, IKFrame]]:
        return [(k, f) for k, f in enumerate(self.frames) if not f.ok]

    @property
    def ok_mask(self) -> np.ndarray:
        return np.array([f.ok for f in self.frames], dtype=bool)


def solve_recording(
    ik: MocapIK,
    calibration: MocapCalibration,
    times_s: np.ndarray,
    poses: np.ndarray,
    q_start: np.ndarray | None = None,
    source: str = "mocap",
) -> IKTrajectory:
    """IK of every frame of a mocap recording ``poses`` (T, B, 7) [xyzquat, NaN when occluded] by one
    :class:`MocapTracker` started from ``q_start``."""
    poses = np.asarray(poses, dtype=float)
    times_s = np.asarray(times_s, dtype=float)
    if poses.ndim != 3 or poses.shape[1:] != (len(ik.bodies), 7) or poses.shape[0] != times_s.size:
        msg = f"{source}: mocap poses have shape {poses.shape}, expected ({times_s.size}, {len(ik.bodies)}, 7)"
        raise SolverError(msg)
    tracker = MocapTracker(ik, calibration, q_start)
    frames = [tracker.track(frame_poses) for frame_poses in poses]
    ok = np.array([f.ok for f in frames])
    if not ok.any():
        msg = f"{source}: no frame of {times_s.size} could be solved (first failure: {frames[0].status.value}: {frames[0].message})"
        raise SolverError(msg)
    configurations = np.array([f.q for f in frames if f.ok])
    trajectory = configurations_to_trajectory(ik.robot, times_s[ok], configurations, source)
    return IKTrajectory(trajectory, configurations, frames)


def configurations_to_trajectory(robot: RobotModel, times_s: np.ndarray, configurations: np.ndarray, source: str) -> JointTrajectory:
    """A :class:`JointTrajectory` (actuated joints + base pose) from configurations (T, nq)."""
    idx = robot.joint_q_indices(robot.actuated_joints)
    base = configurations[:, :7].copy() if robot.free_flyer else None
    return JointTrajectory(times_s, list(robot.actuated_joints), np.ascontiguousarray(configurations[:, idx]), base, source)
