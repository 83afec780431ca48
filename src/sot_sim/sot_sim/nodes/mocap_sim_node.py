"""``mocap_sim`` node: simulated motion capture of the robot, published on ``mocap/bodies``.

``source: scenario`` simulates a stack-of-tasks scenario (as ``sot_sim`` does) and streams, at ``rate_hz``, the
placements of the tracked bodies as the mocap reports them (``^{W_C}R̂_{M_i}``, see :mod:`sot_sim.mocap`):
``geometry_msgs/PoseArray`` in the body order of ``bodies``, header frame ``mocap``, NaN poses for occluded
bodies. Frame k is stamped ``t_start + times_s[k]`` exactly. ``source: joint_states`` follows a live robot
instead: one frame per ``joint_states`` message (with the latest ``base_pose``; without one, the left sole is
kept at its reference placement), stamped like the message.

End to end (``sot_sim → mocap_sim → mocap_ik → recognizer``), the robot's own topics are remapped out of the way so
that ``joint_states`` carries the IK output the recognizer listens to::

    ros2 run task_recognition recognizer
    ros2 run task_recognition mocap_ik
    ros2 run sot_sim mocap_sim --ros-args -p source:=joint_states -r joint_states:=truth/joint_states -r base_pose:=truth/base_pose
    ros2 run sot_sim sot_sim --ros-args -p scenario:=2b -r joint_states:=truth/joint_states -r base_pose:=truth/base_pose -r ground_truth:=truth/ground_truth
"""

from __future__ import annotations

import copy
import sys

import numpy as np
import pinocchio as pin

from task_recognition.nodes.common import (STREAM_QOS, ParamSpec, declare_parameters, help_text, joint_state_sample,
                                           pose_array_msg, pose_to_xyzquat, resolve_config_path, run_node)
from task_recognition.trajectory import support_base_placement

from sot_sim.mocap import MOCAP_FRAME, MocapNoise, MocapSimulator, load_mocap_setup
from sot_sim.scenarios import load_scenarios, simulate_scenario

NODE_NAME = "mocap_sim"
SUMMARY = ("Simulated motion capture: publishes the tracked bodies' placements (geometry_msgs/PoseArray) on "
           "mocap/bodies, seen through unknown mocap frames with noise and occlusions.")
SUPPORT_FRAME = "left_sole_link"

PARAMETERS = (
    ParamSpec("source", str, "scenario: simulate `scenario`; joint_states: follow joint_states (+ base_pose)",
              choices=("scenario", "joint_states"), read_only=True),
    ParamSpec("scenario", str, "scenario id of scenarios_file (source: scenario)", read_only=True),
    ParamSpec("scenarios_file", str, "scenario file; empty = the shared config/scenarios.yaml", read_only=True),
    ParamSpec("mocap_config", str, "tracked bodies, simulated unknown frames, noise defaults; empty = config/mocap.yaml",
              read_only=True),
    ParamSpec("bodies", list, "body order of mocap/bodies (link names); empty = the list of mocap_config", read_only=True),
    ParamSpec("duration_s", float, "motion duration [s]; 0 = the scenario's own", low=0.0, high=600.0, read_only=True),
    ParamSpec("rate_hz", float, "mocap frame rate [Hz] (source: scenario)", low=1.0, high=2000.0, read_only=True),
    ParamSpec("position_std_m", float, "position noise σ_p per axis [m]; < 0 = mocap_config's", low=-1.0, high=1.0,
              read_only=True),
    ParamSpec("orientation_std_deg", float, "orientation noise σ_o per axis [deg]; < 0 = mocap_config's", low=-1.0,
              high=90.0, read_only=True),
    ParamSpec("occlusion_probability", float, "probability a body is missing from a frame; < 0 = mocap_config's",
              low=-1.0, high=0.99, read_only=True),
    ParamSpec("flexibility_amplitude_deg", float, "start-up ankle flexibility amplitude [deg]; < 0 = mocap_config's",
              low=-1.0, high=20.0, read_only=True),
    ParamSpec("seed", int, "noise and occlusion random seed", low=0, high=2**31 - 1, read_only=True),
    ParamSpec("loop", bool, "source scenario: start the motion over at its end instead of exiting", read_only=True),
    ParamSpec("min_subscribers", int, "mocap/bodies subscriptions to wait for before the first frame (0: don't wait)",
              low=0, high=1000, read_only=True),
    ParamSpec("subscriber_timeout_s", float, "give up waiting for subscribers after this long [s] (0: forever)",
              low=0.0, high=3600.0, read_only=True),
    ParamSpec("start_delay_s", float, "pause between the subscribers matching and the first frame [s]", low=0.0,
              high=60.0, read_only=True),
    ParamSpec("linger_s", float, "stay up this long after the motion [s] (source: scenario)", low=0.0, high=3600.0,
              read_only=True),
)


def noise_from_parameters(default: MocapNoise, p: dict) -> MocapNoise:
    """The setup's noise with every parameter >= 0 overriding its field."""
    noise = copy.copy(default)
    for key in ("position_std_m", "orientation_std_deg", "occlusion_probability", "flexibility_amplitude_deg"):
        if p[key] >= 0.0:
            setattr(noise, key, float(p[key]))
    noise.validate(f"{NODE_NAME} parameters")
    return noise


def _make_node_class():
    from geometry_msgs.msg import PoseArray, PoseStamped
    from rclpy.duration import Duration
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    class MocapSimNode(Node):
        """Thin adapter around :class:`sot_sim.mocap.MocapSimulator` (see module docstring)."""

        def __init__(self) -> None:
            super().__init__(NODE_NAME)
            self.done = False
            self.exit_code = 0
            p = declare_parameters(self, PARAMETERS, config_name=NODE_NAME)
            self.params = p
            scenarios = load_scenarios(resolve_config_path(p["scenarios_file"] or "scenarios.yaml"))
            self.pool = scenarios.load_pool()
            robot = self.pool.robot
            setup = load_mocap_setup(resolve_config_path(p["mocap_config"] or "mocap.yaml"), robot)
            bodies = p["bodies"] or setup.bodies
            self.simulator = MocapSimulator(robot, bodies, setup.true_frames, noise_from_parameters(setup.noise, p),
                                            seed=p["seed"])
            self.robot = robot
            qos = copy.copy(STREAM_QOS)
            self.run = None
            if p["source"] == "scenario":
                self.run = simulate_scenario(scenarios[p["scenario"]], self.pool, scenarios,
                                             duration_s=p["duration_s"] or None, rate_hz=p["rate_hz"])
                qos.depth = max(qos.depth, self.run.result.times_s.size)
            self.pub = self.create_publisher(PoseArray, "mocap/bodies", qos)
            self.get_logger().info(
                f"{len(bodies)} bodies, noise σ_p={self.simulator.noise.position_std_m * 1e3:g} mm "
                f"σ_o={self.simulator.noise.orientation_std_deg:g}° occlusion={self.simulator.noise.occlusion_probability:g}"
                + (f"; scenario {p['scenario']}: {self.run.result.times_s.size} frames" if self.run else "; following joint_states"))
            if self.run is None:
                self.base = None
                self.t0 = None
                self.create_subscription(PoseStamped, "base_pose", self._on_base, STREAM_QOS)
                self.create_subscription(JointState, "joint_states", self._on_joint_state, STREAM_QOS)
                return
            self.frame = 0
            self.start_time = None
            self.matched_at = None
            self.end_time = None
            self.wait_started = self.get_clock().now()
            self.timer = self.create_timer(1.0 / p["rate_hz"], self._tick)

        # ---------------------------------------------------------------- source: joint_states
        def _on_base(self, msg) -> None:
            self.base = pose_to_xyzquat(msg.pose)

        def _on_joint_state(self, msg) -> None:
            t_s, names, positions = joint_state_sample(msg)
            q = np.array(self.robot.q_reference)
            index = {n: k for k, n in enumerate(self.robot.actuated_joints)}
            known = [(index[n], x) for n, x in zip(names, positions) if n in index]
            if not known:
                self.get_logger().warn("joint_states message without any of the robot's joints: ignored",
                                       throttle_duration_sec=5.0)
                return
            qi = self.robot.joint_q_indices(self.robot.actuated_joints)
            for k, x in known:
                q[qi[k]] = x
            if self.robot.free_flyer:
                if self.base is not None:
                    q[:7] = self.base
                else:
                    q[:7] = pin.SE3ToXYZQUAT(self._support_base(q))
            if self.t0 is None:
                self.t0 = t_s
            self.pub.publish(pose_array_msg(msg.header.stamp, self.simulator.frame(q, t_s - self.t0), MOCAP_FRAME))

        def _support_base(self, q: np.ndarray) -> pin.SE3:
            fid = self.robot.frame_id(SUPPORT_FRAME)
            if not hasattr(self, "_o_m_support"):
                data = self.robot.model.createData()
                pin.framesForwardKinematics(self.robot.model, data, self.robot.q_reference)
                self._o_m_support = pin.SE3(data.oMf[fid])
            return support_base_placement(self.robot, q, fid, self._o_m_support)

        # ---------------------------------------------------------------- source: scenario
        def _ready(self) -> bool:
            now = self.get_clock().now()
            if self.matched_at is None:
                wanted, have = self.params["min_subscribers"], self.pub.get_subscription_count()
                timeout = self.params["subscriber_timeout_s"]
                waited = (now - self.wait_started).nanoseconds * 1e-9
                if have >= wanted or (timeout > 0.0 and waited >= timeout):
                    if have < wanted:
                        self.get_logger().warn(f"{have} of {wanted} mocap/bodies subscribers after {timeout:g} s: publishing anyway")
                    self.matched_at = now
                else:
                    return False
            return (now - self.matched_at).nanoseconds * 1e-9 >= self.params["start_delay_s"]

        def _tick(self) -> None:
            if self.end_time is not None:
                if (self.get_clock().now() - self.end_time).nanoseconds * 1e-9 >= self.params["linger_s"]:
                    self.done = True
                return
            if self.start_time is None:
                if not self._ready():
                    return
                self.start_time = self.get_clock().now()
            times = self.run.result.times_s
            # catch up to the wall clock: every frame is published, none is dropped
            elapsed = (self.get_clock().now() - self.start_time).nanoseconds * 1e-9
            while self.frame < times.size and times[self.frame] - times[0] <= elapsed + 1e-9:
                k = self.frame
                stamp = (self.start_time + Duration(nanoseconds=int(round((times[k] - times[0]) * 1e9)))).to_msg()
                q = self.run.result.configurations[k]
                self.pub.publish(pose_array_msg(stamp, self.simulator.frame(q, times[k] - times[0]), MOCAP_FRAME))
                self.frame += 1
            if self.frame >= times.size:
                if self.params["loop"]:
                    self.frame, self.start_time = 0, None
                    self.matched_at = self.get_clock().now()
                    self.simulator.reset()
                else:
                    self.get_logger().info(f"{times.size} mocap frames published")
                    self.end_time = self.get_clock().now()

    return MocapSimNode


def main(argv: list[str] | None = None) -> int:
    def make(_args: list[str]):
        return _make_node_class()()

    return run_node(NODE_NAME, make, argv, help_message=help_text(SUMMARY, NODE_NAME, PARAMETERS))


if __name__ == "__main__":
    sys.exit(main())
