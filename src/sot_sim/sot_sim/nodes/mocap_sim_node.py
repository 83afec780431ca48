"""``mocap_sim`` node: simulated motion capture of the robot, published on ``mocap/bodies``.

``source: scenario`` simulates a stack-of-tasks scenario (as ``sot_sim`` does) and streams, at ``rate_hz``, the
placements of the tracked bodies as the mocap reports them (``^{W_C}R̂_{M_i}``, see :mod:`sot_sim.mocap`):
``geometry_msgs/PoseArray`` in the body order of ``bodies``, header frame ``mocap``, NaN poses for occluded
bodies. The robot first stands still for ``lead_in_s``; frame k is stamped ``t_start + times_s[k]`` exactly.
``source: joint_states`` follows a live robot instead: one frame per ``joint_states`` message, configured with
the ``base_pose`` of the same stamp (waited for when it lags; without one, the left sole is kept at its
reference placement), stamped like the message; ``mocap/bodies`` is then transient_local (``history_depth`` frames,
:func:`~task_recognition.nodes.qos.relay_qos`): a relay cannot wait for its subscriber, and a subscriber that
requests transient_local (``mocap_ik`` in the mocap chain) still gets the frames made before discovery matched it.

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
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from sensor_msgs.msg import JointState

from task_recognition.base_poses import StampPairs
from task_recognition.config import resolve_config_path
from task_recognition.errors import TaskRecognitionError
from task_recognition.messages import pose_to_xyzquat, stamp_to_ns
from task_recognition.nodes.conversions import pose_array_msg
from task_recognition.nodes.parameters import ParamSpec, help_text
from task_recognition.nodes.qos import STREAM_QOS, relay_qos, stream_qos
from task_recognition.nodes.runner import SubscriberGate, run_node
from task_recognition.trajectory import JointTrajectory, to_configurations

from sot_sim.mocap import MocapSimulator
from sot_sim.mocap_setup import MOCAP_FRAME, MocapNoise, load_mocap_setup
from sot_sim.nodes.playback import PlaybackNode
from sot_sim.scenarios import simulate_scenario
from sot_sim.standing import hold_first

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
    ParamSpec("lead_in_s", float, "the robot stands still this long before the motion [s] (source: scenario)",
              low=0.0, high=60.0, read_only=True),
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
    ParamSpec("history_depth", int, "source joint_states: mocap/bodies is transient_local, DDS keeps this many newest "
              "frames for a subscription that requests transient_local and matches late", low=1, high=1_000_000,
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


class MocapSimNode(PlaybackNode):
    """Thin adapter around :class:`sot_sim.mocap.MocapSimulator` (see module docstring)."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME, PARAMETERS)
        p = self.params
        scenarios = self.scenarios()
        self.pool = scenarios.load_pool()
        self.robot = self.pool.robot
        setup = load_mocap_setup(resolve_config_path(p["mocap_config"] or "mocap.yaml"), self.robot)
        bodies = p["bodies"] or setup.bodies
        self.simulator = MocapSimulator(self.robot, bodies, setup.true_frames, noise_from_parameters(setup.noise, p),
                                        seed=p["seed"])
        noise = self.simulator.noise
        summary = (f"{len(bodies)} bodies, noise σ_p={noise.position_std_m * 1e3:g} mm "
                   f"σ_o={noise.orientation_std_deg:g}° occlusion={noise.occlusion_probability:g}")
        if p["source"] == "joint_states":
            self.pub = self.create_publisher(PoseArray, "mocap/bodies", relay_qos(p["history_depth"]))
            self.pairs = StampPairs()
            self.t0_ns: int | None = None
            self.support_frame = self.robot.frame_id(SUPPORT_FRAME)
            self.create_subscription(PoseStamped, "base_pose", self._on_base, STREAM_QOS)
            self.create_subscription(JointState, "joint_states", self._on_joint_state, STREAM_QOS)
            self.create_timer(0.05, lambda: self._publish_pairs(self.pairs.poll(time.monotonic())))
            self.get_logger().info(summary + "; following joint_states")
            return
        run = simulate_scenario(scenarios[p["scenario"]], self.pool, scenarios, duration_s=p["duration_s"] or None,
                                rate_hz=p["rate_hz"])
        times, self.configurations = hold_first(run.result.times_s, p["lead_in_s"], run.result.configurations)
        self.t_motion = float(run.result.times_s[0])
        self.pub = self.create_publisher(PoseArray, "mocap/bodies", stream_qos(times.size))
        gate = SubscriberGate(self, [self.pub], p["min_subscribers"], p["subscriber_timeout_s"], p["start_delay_s"])
        self.start_playback(times, gate, 1.0 / p["rate_hz"])
        self.get_logger().info(summary + f"; scenario {p['scenario']}: {times.size} frames "
                               f"({p['lead_in_s']:g} s standing first)")

    # ---------------------------------------------------------------- source: joint_states
    def _on_base(self, msg: PoseStamped) -> None:
        self._publish_pairs(self.pairs.base(stamp_to_ns(msg.header.stamp), pose_to_xyzquat(msg.pose),
                                            time.monotonic()))

    def _on_joint_state(self, msg: JointState) -> None:
        self._publish_pairs(self.pairs.joint(stamp_to_ns(msg.header.stamp), msg, time.monotonic()))

    def _publish_pairs(self, pairs: list) -> None:
        """One frame per joint sample, configured with the base pose of its own stamp (else from the support foot)."""
        for msg, base in pairs:
            t_ns = stamp_to_ns(msg.header.stamp)
            sample = JointTrajectory(np.array([t_ns * 1e-9]), list(msg.name), np.asarray(msg.position)[None, :],
                                     None if base is None else base[None, :], source="joint_states")
            try:
                q = to_configurations(sample, self.robot, self.support_frame)[0]
            except TaskRecognitionError as err:
                self.get_logger().warn(f"joint_states sample at {t_ns * 1e-9:.3f} s ignored: {err}",
                                       throttle_duration_sec=5.0)
                continue
            if self.t0_ns is None:
                self.t0_ns = t_ns
            self.pub.publish(pose_array_msg(msg.header.stamp, self.simulator.frame(q, (t_ns - self.t0_ns) * 1e-9),
                                            MOCAP_FRAME))

    # ---------------------------------------------------------------- source: scenario
    def publish_sample(self, k: int, stamp: Any) -> None:
        times = self.times_s
        frame = self.simulator.frame(self.configurations[k], max(times[k] - self.t_motion, 0.0))
        self.pub.publish(pose_array_msg(stamp, frame, MOCAP_FRAME))

    def on_loop(self) -> None:
        self.start_time = None
        self.gate.reset()
        self.simulator.reset()

    def on_end(self) -> None:
        self.get_logger().info(f"{self.times_s.size} mocap frames published")


def main(argv: list[str] | None = None) -> int:
    return run_node(NODE_NAME, lambda args: MocapSimNode(), argv, help_message=help_text(SUMMARY, NODE_NAME, PARAMETERS))


if __name__ == "__main__":
    sys.exit(main())
