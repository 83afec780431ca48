"""``mocap_ik`` node: joint angles from motion capture (eq. 10–12), so the recognizer runs on them unchanged.

Subscribes ``mocap/bodies`` (``geometry_msgs/PoseArray``, the tracked bodies in the order of ``bodies``, NaN
poses for occluded bodies), applies the calibration of eq. (12) (``calibration``, as written by
``task-recognition calibrate``), solves eq. (10)–(11) per frame warm-started from the previous one
(:class:`task_recognition.mocap_tracking.MocapTracker`, as ``solve_recording`` does offline) and publishes ``joint_states`` (actuated joints, position and
velocity by finite difference, stamped like the mocap frame) and ``base_pose`` (``PoseStamped`` in ``world``).
A frame that cannot be solved is logged (throttled) and not published. Both outputs are transient_local
(:func:`~task_recognition.nodes.qos.relay_qos`, ``history_depth`` frames): discovery can match them to a
subscriber a second after it shows on the graph, and a subscriber that requests transient_local (the mocap
chain's recognizer) still gets the frames solved meanwhile; a volatile one gets the live stream. ``mocap/bodies``
is subscribed with ``input_durability`` (transient_local behind ``mocap_sim`` following a robot; volatile, the
default, for a volatile mocap driver).
"""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..calibration import load_calibration
from ..config import resolve_config_path
from ..errors import ConfigError
from ..messages import stamp_to_ns
from ..mocap_ik import IKOptions, MocapIK, check_bodies, load_tracked_bodies
from ..mocap_tracking import MocapTracker
from ..robot import load_robot
from .conversions import joint_state_msg, pose_array_poses, pose_stamped_msg
from .parameters import ParamSpec, declare_parameters, help_text
from .qos import DURABILITIES, incompatible_qos_warning, relay_qos, stream_qos
from .runner import run_node

NODE_NAME = "mocap_ik"
SUMMARY = ("Motion-capture IK (Hak et al. 2012, eq. 10-12): mocap/bodies (PoseArray) -> joint_states + base_pose, "
           "one bounded Levenberg-Marquardt solve per frame.")

SPECS = [
    ParamSpec("mocap_config", str, "tracked bodies (config/mocap.yaml); empty = the shared one", read_only=True),
    ParamSpec("calibration", str, "eq. (12) constants (config/mocap_calibration.yaml); empty = the shared one",
              read_only=True),
    ParamSpec("robot", str, "robot description (config/robot.yaml); empty = the shared one", read_only=True),
    ParamSpec("bodies", list, "body order of mocap/bodies (link names); empty = the list of mocap_config", read_only=True),
    ParamSpec("position_weight", float, "weight of the translational SE(3) error [1/m]", low=1e-9, high=1e9,
              read_only=True),
    ParamSpec("orientation_weight", float, "weight of the rotational SE(3) error [1/rad]", low=1e-9, high=1e9,
              read_only=True),
    ParamSpec("max_iterations", int, "Jacobian evaluations per frame at most", low=1, high=1000, read_only=True),
    ParamSpec("tolerance", float, "relative cost/step tolerance of the solver", low=1e-16, high=1.0, read_only=True),
    ParamSpec("min_bodies", int, "fewer visible bodies: the frame is reported, not solved", low=1, high=1000,
              read_only=True),
    ParamSpec("max_position_residual_m", float, "a body farther than this after the fit fails the frame [m]",
              low=1e-6, high=10.0, read_only=True),
    ParamSpec("solver", str, "lm: bounded Levenberg-Marquardt; scipy_trf: scipy.optimize.least_squares",
              choices=("lm", "scipy_trf"), read_only=True),
    ParamSpec("failure_log_period_s", float, "throttle of the 'frame not solved' warning [s]", low=0.0, high=3600.0),
    ParamSpec("history_depth", int, "joint_states and base_pose are transient_local: the newest frames DDS keeps "
              "for a subscription that requests transient_local and matches late", low=1, high=1_000_000,
              read_only=True),
    ParamSpec("input_durability", str, "durability requested of mocap/bodies: transient_local behind mocap_sim "
              "following a robot (incompatible with a volatile publisher)", choices=tuple(DURABILITIES),
              read_only=True),
]
OPTION_KEYS = ("position_weight", "orientation_weight", "max_iterations", "tolerance", "min_bodies",
               "max_position_residual_m", "solver")


class MocapIKNode(Node):
    """Thin adapter: PoseArray → calibration (12) → :class:`MocapIK` (10–11) → JointState + PoseStamped."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        p = declare_parameters(self, SPECS, config_name=NODE_NAME)
        self.params = p
        self.robot = load_robot(resolve_config_path(p["robot"] or "robot.yaml"))
        if p["bodies"]:
            bodies = check_bodies(p["bodies"], self.robot, f"{NODE_NAME} parameter bodies")
        else:
            bodies = load_tracked_bodies(resolve_config_path(p["mocap_config"] or "mocap.yaml"), self.robot)
        self.calibration = load_calibration(resolve_config_path(p["calibration"] or "mocap_calibration.yaml"))
        missing = [b for b in bodies if b not in self.calibration.body_offsets]
        if missing:
            raise ConfigError(f"{NODE_NAME}: the calibration has no offset for tracked body {missing[0]!r}")
        options = IKOptions(**{key: p[key] for key in OPTION_KEYS})
        options.validate(f"{NODE_NAME} parameters")
        self.ik = MocapIK(self.robot, bodies, options)
        self.tracker = MocapTracker(self.ik, self.calibration)
        self.joint_index = self.robot.joint_q_indices(self.robot.actuated_joints)
        self.t_prev: float | None = None  # stamp of the last solved frame [s]
        self.solved = 0
        self.failed = 0
        self.joint_pub = self.create_publisher(JointState, "joint_states", relay_qos(p["history_depth"]))
        self.base_pub = self.create_publisher(PoseStamped, "base_pose", relay_qos(p["history_depth"]))
        durability = p["input_durability"]
        self.create_subscription(PoseArray, "mocap/bodies", self._on_frame, stream_qos(0, durability),
                                 event_callbacks=incompatible_qos_warning(self, "mocap/bodies", durability))
        self.get_logger().info(f"tracking {len(bodies)} bodies; solver {options.solver}")

    def _on_frame(self, msg) -> None:
        if len(msg.poses) != len(self.ik.bodies):
            self.get_logger().warn(f"mocap frame with {len(msg.poses)} poses for {len(self.ik.bodies)} tracked "
                                   "bodies: ignored", throttle_duration_sec=self.params["failure_log_period_s"])
            return
        q_prev = self.tracker.last_q
        frame = self.tracker.track(pose_array_poses(msg))
        t_s = stamp_to_ns(msg.header.stamp) * 1e-9
        if not frame.ok:
            self.failed += 1
            self.get_logger().warn(f"mocap frame at t={t_s:.3f} s not solved ({frame.status.value}: {frame.message}); "
                                   f"{self.failed} so far", throttle_duration_sec=self.params["failure_log_period_s"])
            return
        velocity = np.zeros(self.robot.nv)
        if q_prev is not None and self.t_prev is not None and t_s > self.t_prev:
            velocity = pin.difference(self.robot.model, q_prev, frame.q) / (t_s - self.t_prev)
        self.t_prev = t_s
        self.solved += 1
        root_nv = self.robot.nv - len(self.robot.actuated_joints)
        self.joint_pub.publish(joint_state_msg(msg.header.stamp, self.robot.actuated_joints, frame.q[self.joint_index],
                                               velocity[root_nv:]))
        if self.robot.free_flyer:
            self.base_pub.publish(pose_stamped_msg(msg.header.stamp, frame.q[:7]))


def main(argv: list[str] | None = None) -> int:
    return run_node(NODE_NAME, lambda args: MocapIKNode(), argv, help_message=help_text(SUMMARY, NODE_NAME, SPECS))


if __name__ == "__main__":
    sys.exit(main())
