"""``ros2 run sot_sim sot_sim``: a simulated Talos executing one scenario of the stack of tasks.

The motion is simulated once at start-up by the core (:func:`sot_sim.scenarios.simulate_scenario`), then
published sample by sample:

* ``joint_states`` (``sensor_msgs/JointState``): the 32 actuated joints, position [rad] and velocity [rad/s];
* ``base_pose`` (``geometry_msgs/PoseStamped``, frame ``world``): the free-flyer placement;
* ``ground_truth`` (``std_msgs/String``, reliable + transient_local): JSON of the executed task set.

With ``physics`` set to a servo setting of ``config/physics.yaml`` (``nominal``, ``soft``, ``stiff``), the
motion published is the one Talos makes tracking the stack's joints in MuJoCo (:mod:`sot_sim.physics`): the
measured joint positions and velocities and the measured base pose (a fall is logged; the motion then ends
there).

Stamps are the simulation times on the node clock, starting when the first sample is published. The robot
first stands still for ``lead_in_s`` (its initial configuration held, as a real robot stands before its stack
starts: a live recognizer only trusts a motion whose start it saw). No sample is lost to discovery: the node
waits for ``min_subscribers`` subscriptions to ``joint_states`` and the streams are reliable with a history deep
enough for a whole motion. It exits after the motion unless ``loop``.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from task_recognition.config import resolve_config_path
from task_recognition.errors import ConfigError
from task_recognition.nodes.conversions import joint_state_msg, pose_stamped_msg
from task_recognition.nodes.parameters import ParamSpec, help_text
from task_recognition.nodes.qos import LATCHED_QOS, stream_qos
from task_recognition.nodes.runner import SubscriberGate, run_node
from task_recognition.pool import load_pool

from sot_sim.nodes.playback import PlaybackNode
from sot_sim.physics import track_scenario
from sot_sim.scenarios import simulate_scenario
from sot_sim.standing import stand_before

NODE_NAME = "sot_sim"
SUMMARY = "Simulated Talos: publishes one stack-of-tasks scenario on joint_states, base_pose and ground_truth."

PARAMETERS = (
    ParamSpec("scenario", str, "scenario id of scenarios_file (paper motions: 1, 2a, 2b, 3a, 3b, 4a, 4b, 5a, 5b)",
              read_only=True),
    ParamSpec("scenarios_file", str, "scenario file; empty = the shared config/scenarios.yaml, relative = from the "
              "current directory, else in the config directory", read_only=True),
    ParamSpec("pool_file", str, "task pool file; empty = the scenario file's pool, relative = from the current "
              "directory, else in the config directory", read_only=True),
    ParamSpec("duration_s", float, "motion duration [s]; 0 = the scenario's own", low=0.0, high=600.0, read_only=True),
    ParamSpec("rate_hz", float, "sampling rate of the simulation and of joint_states [Hz]", low=1.0, high=2000.0,
              read_only=True),
    ParamSpec("physics", str, "'' = the kinematic motion; a servo setting of physics_file (nominal, soft, stiff) = "
              "the motion Talos makes tracking it in MuJoCo (measured joints and base pose)", read_only=True),
    ParamSpec("physics_file", str, "physics setup; empty = the shared config/physics.yaml, relative = from the "
              "current directory, else in the config directory", read_only=True),
    ParamSpec("lead_in_s", float, "the robot stands still this long before the motion starts [s]", low=0.0,
              high=60.0, read_only=True),
    ParamSpec("real_time", bool, "publish one sample per 1/rate_hz (false: as fast as possible)", read_only=True),
    ParamSpec("loop", bool, "start the motion over at its end instead of exiting", read_only=True),
    ParamSpec("min_subscribers", int, "joint_states subscriptions to wait for before the first sample (0: don't wait)",
              low=0, high=1000, read_only=True),
    ParamSpec("subscriber_timeout_s", float, "give up waiting for subscribers after this long [s] (0: wait forever)",
              low=0.0, high=3600.0, read_only=True),
    ParamSpec("linger_s", float, "stay up this long after the motion [s], serving the latched ground truth",
              low=0.0, high=3600.0, read_only=True),
)


class SotSimNode(PlaybackNode):
    """Publishes a precomputed stack-of-tasks motion (see module docstring)."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME, PARAMETERS)
        p = self.params
        scenarios = self.scenarios()
        scenario = scenarios[p["scenario"]]
        pool = load_pool(resolve_config_path(p["pool_file"])) if p["pool_file"] else scenarios.load_pool()
        started = time.monotonic()
        run = simulate_scenario(scenario, pool, scenarios, duration_s=p["duration_s"] or None, rate_hz=p["rate_hz"])
        trajectory, velocities = run.trajectory(pool.robot.actuated_joints), run.joint_velocities()
        if p["physics"]:
            motion = track_scenario(run, pool.robot, p["physics"],
                                    resolve_config_path(p["physics_file"] or "physics.yaml", "sot_sim"))
            trajectory, velocities = motion.trajectory, motion.velocities
            self.get_logger().info(f"physics ({p['physics']} servos): joint tracking RMS {motion.tracking_rms_rad:.4f} rad")
            if motion.fell:
                self.get_logger().warn(f"scenario {scenario.id}: the robot fell at t={motion.fall_time_s:.3f} s; the "
                                       "motion ends there")
        self.trajectory, self.velocities = stand_before(trajectory, velocities, p["lead_in_s"])
        if run.result.limit_violations:
            first = run.result.limit_violations[0]
            self.get_logger().warn(f"scenario {scenario.id}: joint {first[1]} leaves its limits at t={first[0]:.3f} s")
        self.get_logger().info(
            f"scenario {scenario.id} ({', '.join(scenario.task_names)}): {self.trajectory.n_samples} samples at "
            f"{p['rate_hz']:g} Hz ({p['lead_in_s']:g} s standing first) simulated in "
            f"{time.monotonic() - started:.2f} s ({resolve_config_path(p['scenarios_file'] or 'scenarios.yaml')})")

        qos = stream_qos(self.trajectory.n_samples)  # a whole motion fits the history
        self.joint_pub = self.create_publisher(JointState, "joint_states", qos)
        self.base_pub = self.create_publisher(PoseStamped, "base_pose", qos)
        self.truth_pub = self.create_publisher(String, "ground_truth", LATCHED_QOS)
        self.truth_pub.publish(String(data=json.dumps(run.ground_truth_dict(), sort_keys=True)))
        gate = SubscriberGate(self, [self.joint_pub], p["min_subscribers"], p["subscriber_timeout_s"])
        self.start_playback(self.trajectory.times_s, gate, 1.0 / p["rate_hz"] if p["real_time"] else 0.01,
                            real_time=p["real_time"], acked=(self.joint_pub, self.base_pub))

    def on_start(self) -> None:
        self.get_logger().info(f"publishing {self.trajectory.n_samples} samples")

    def on_end(self) -> None:
        self.get_logger().info("motion published")

    def publish_sample(self, k: int, stamp: Any) -> None:
        self.joint_pub.publish(joint_state_msg(stamp, self.trajectory.joint_names, self.trajectory.positions[k],
                                               self.velocities[k]))
        if self.trajectory.base_poses is not None:
            self.base_pub.publish(pose_stamped_msg(stamp, self.trajectory.base_poses[k]))


def make_node(args: list[str]) -> SotSimNode:
    if args:
        msg = f"unexpected arguments {args} (parameters go after --ros-args: -p scenario:=2a)"
        raise ConfigError(msg)
    return SotSimNode()


def main(argv: list[str] | None = None) -> int:
    return run_node(NODE_NAME, make_node, argv, help_message=help_text(SUMMARY, NODE_NAME, PARAMETERS))


if __name__ == "__main__":
    sys.exit(main())
