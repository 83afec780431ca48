"""The sot_sim node over real DDS: every sample of a motion reaches a subscriber in another process, and the
latched ground truth reaches a subscriber that joins after the motion."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

DURATION_S = 0.5
RATE_HZ = 200.0
SAMPLES = int(round(DURATION_S * RATE_HZ)) + 1

# Runs in its own process: subscribes to joint_states/base_pose first, and to ground_truth only once the whole
# motion has arrived (a late joiner), then prints a JSON summary on stdout.
LISTENER = r'''
import json, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import String

expected, timeout = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("sot_sim_test_listener")
stream = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE)
latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
stamps, names, bases, truth = [], set(), [], []
def on_joints(msg):
    stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    names.add((tuple(msg.name), len(msg.position), len(msg.velocity)))
node.create_subscription(JointState, "joint_states", on_joints, stream)
node.create_subscription(PoseStamped, "base_pose", lambda m: bases.append(m.header.frame_id), stream)
print("READY", flush=True)
deadline = time.monotonic() + timeout
while time.monotonic() < deadline and (len(stamps) < expected or len(bases) < expected):
    rclpy.spin_once(node, timeout_sec=0.05)
joined_late_after = len(stamps)
node.create_subscription(String, "ground_truth", lambda m: truth.append(m.data), latched)
while time.monotonic() < deadline and not truth:
    rclpy.spin_once(node, timeout_sec=0.05)
end = time.monotonic() + 0.3  # anything extra (duplicates) would show up here
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({"stamps": stamps, "names": [list(n[0]) for n in names], "sizes": [n[1:] for n in names],
                  "bases": len(bases), "frames": sorted(set(bases)), "truth": truth,
                  "joined_late_after": joined_late_after}), flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


@pytest.mark.parametrize("real_time", [False, True])
def test_every_sample_and_the_late_latched_ground_truth_arrive(tmp_path: Path, ros_env: dict, real_time: bool) -> None:
    """A subscriber process gets all samples of the motion (strictly increasing stamps, 32 joints with position
    and velocity, a base pose per sample), and the ground truth although it subscribes after the motion."""
    script = tmp_path / "listener.py"
    script.write_text(LISTENER)
    listener = subprocess.Popen([sys.executable, str(script), str(SAMPLES), "25"], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert listener.stdout.readline().strip() == "READY"
        node = subprocess.run(
            [sys.executable, "-m", "sot_sim.nodes.sot_sim_node", "--ros-args",
             "-p", "scenario:=2a", "-p", f"duration_s:={DURATION_S}", "-p", f"rate_hz:={RATE_HZ}",
             "-p", f"real_time:={'true' if real_time else 'false'}", "-p", "linger_s:=2.0",
             "-p", "subscriber_timeout_s:=20.0", "-p", "lead_in_s:=0.0"],
            env=ros_env, capture_output=True, text=True, timeout=60)
        out, err = listener.communicate(timeout=30)
    finally:
        listener.kill()
    assert node.returncode == 0, node.stderr
    summary = json.loads(out.strip().splitlines()[-1])
    stamps = summary["stamps"]
    assert len(stamps) == SAMPLES, f"{len(stamps)} of {SAMPLES} samples; node log: {node.stderr[-500:]}"
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert abs((stamps[-1] - stamps[0]) * 1e-9 - DURATION_S) < 1e-6  # stamps are simulation times
    assert len(summary["names"]) == 1 and len(summary["names"][0]) == 32
    assert summary["sizes"] == [[32, 32]]
    assert summary["bases"] == SAMPLES and summary["frames"] == ["world"]
    assert summary["joined_late_after"] == SAMPLES and len(summary["truth"]) == 1
    truth = json.loads(summary["truth"][0])
    assert truth["scenario"] == "2a"
    assert [t["name"] for t in truth["tasks"]] == ["right_grab", "com", "two_feet"]


def test_help_prints_parameters_without_ros(ros_env: dict) -> None:
    """`sot_sim --help` lists the parameters and exits 0 (ROS is not started)."""
    done = subprocess.run([sys.executable, "-m", "sot_sim.nodes.sot_sim_node", "--help"], env=ros_env,
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 0
    for name in ("scenario", "rate_hz", "real_time", "min_subscribers", "loop"):
        assert f"  {name} (" in done.stdout


def test_unknown_scenario_is_one_line_error(ros_env: dict) -> None:
    """A scenario id the file lacks is refused with one line naming it (exit code 2, no traceback)."""
    done = subprocess.run([sys.executable, "-m", "sot_sim.nodes.sot_sim_node", "--ros-args", "-p", "scenario:=9z"],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and "no scenario '9z'" in done.stderr
