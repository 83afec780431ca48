"""mocap_sim → mocap_ik over real DDS (separate processes): the IK's joint_states match the simulated motion."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from sot_sim.scenarios import load_scenarios, simulate_scenario

CONFIG = Path(__file__).resolve().parents[2] / "config"
SCENARIO = "2a"
DURATION_S = 0.5
RATE_HZ = 200.0
FRAMES = int(round(DURATION_S * RATE_HZ)) + 1

# Own process: subscribes to the IK output, says MATCHED once mocap_ik's publisher is discovered, then collects.
LISTENER = r'''
import json, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
from geometry_msgs.msg import PoseStamped

expected, timeout = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("mocap_chain_test_listener")
stream = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE)
samples, bases = [], []
node.create_subscription(JointState, "joint_states", lambda m: samples.append(
    [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, list(m.name), list(m.position)]), stream)
node.create_subscription(PoseStamped, "base_pose", lambda m: bases.append(m.header.frame_id), stream)
deadline = time.monotonic() + timeout
while time.monotonic() < deadline and node.count_publishers("joint_states") == 0:
    rclpy.spin_once(node, timeout_sec=0.05)
print("MATCHED", flush=True)
while time.monotonic() < deadline and len(samples) < expected:
    rclpy.spin_once(node, timeout_sec=0.05)
end = time.monotonic() + 0.3
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({"samples": samples, "bases": len(bases), "frames": sorted(set(bases))}), flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


def test_mocap_sim_to_mocap_ik_joint_states_match_ground_truth(tmp_path: Path, ros_env: dict) -> None:
    """Every mocap frame of a scenario, at the default noise and through the shipped calibration, comes back from
    mocap_ik as a joint_states sample (and a base pose in `world`) whose joints are within 1° RMS of the motion."""
    script = tmp_path / "listener.py"
    script.write_text(LISTENER)
    listener = subprocess.Popen([sys.executable, str(script), str(FRAMES), "25"], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ik = subprocess.Popen([sys.executable, "-m", "task_recognition.nodes.mocap_ik"], env=ros_env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert listener.stdout.readline().strip() == "MATCHED"
        sim = subprocess.run(
            [sys.executable, "-m", "sot_sim.nodes.mocap_sim_node", "--ros-args", "-p", f"scenario:={SCENARIO}",
             "-p", f"duration_s:={DURATION_S}", "-p", f"rate_hz:={RATE_HZ}", "-p", "seed:=5",
             "-p", "linger_s:=0.5", "-p", "subscriber_timeout_s:=15.0", "-p", "lead_in_s:=0.0"],
            env=ros_env, capture_output=True, text=True, timeout=40)
        out, _ = listener.communicate(timeout=30)
    finally:
        listener.kill()
        ik.terminate()
        try:
            ik_log = ik.communicate(timeout=10)[0]
        except subprocess.TimeoutExpired:
            ik.kill()
            ik_log = ""
    assert sim.returncode == 0, sim.stderr[-800:]
    summary = json.loads(out.strip().splitlines()[-1])
    samples = summary["samples"]
    assert len(samples) == FRAMES, f"{len(samples)} of {FRAMES} frames solved; mocap_ik log: {ik_log[-800:]}"
    assert summary["bases"] == FRAMES and summary["frames"] == ["world"]
    stamps = np.array([s[0] for s in samples])
    np.testing.assert_allclose(np.diff(stamps), 1e9 / RATE_HZ, atol=2.0)  # stamps of the mocap frames, 5 ms apart

    scenarios = load_scenarios(CONFIG / "scenarios.yaml")
    pool = scenarios.load_pool()
    run = simulate_scenario(scenarios[SCENARIO], pool, scenarios, duration_s=DURATION_S, rate_hz=RATE_HZ)
    robot = pool.robot
    truth = run.result.configurations[:, robot.joint_q_indices(robot.actuated_joints)]
    names = samples[0][1]
    assert names == robot.actuated_joints
    estimated = np.array([s[2] for s in samples])
    locked = [names.index(n) for n in robot.locked_joints]
    err = np.delete(estimated - truth, locked, axis=1)
    rms_deg = float(np.degrees(np.sqrt(np.mean(err**2))))
    assert rms_deg < 1.0, f"joint RMS error {rms_deg:.3f} deg"


# Own process: collects the robot's joint_states (remapped to truth/) and the IK output, keyed by stamp.
FOLLOW_LISTENER = r'''
import json, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState

expected, timeout = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("mocap_follow_test_listener")
stream = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE)
got = {"truth": {}, "ik": {}}
def keep(which):
    return lambda m: got[which].__setitem__(str(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec),
                                           dict(zip(m.name, m.position)))
node.create_subscription(JointState, "truth/joint_states", keep("truth"), stream)
node.create_subscription(JointState, "joint_states", keep("ik"), stream)
deadline = time.monotonic() + timeout
while time.monotonic() < deadline and not (node.count_publishers("joint_states") and node.count_subscribers("mocap/bodies")
                                           and node.count_publishers("mocap/bodies")):
    rclpy.spin_once(node, timeout_sec=0.05)
end = time.monotonic() + 1.0  # let mocap_sim and mocap_ik match each other too
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print("MATCHED", flush=True)
while time.monotonic() < deadline and (len(got["ik"]) < expected or len(got["truth"]) < expected):
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps(got), flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


def test_mocap_sim_follows_a_live_robot_and_mocap_ik_recovers_it(tmp_path: Path, ros_env: dict) -> None:
    """sot_sim (joint_states remapped to truth/) → mocap_sim (source joint_states) → mocap_ik: every robot sample
    comes back from the IK with the same stamp and its joints within 1° RMS of the robot's."""
    script = tmp_path / "listener.py"
    script.write_text(FOLLOW_LISTENER)
    remap = ["-r", "joint_states:=truth/joint_states", "-r", "base_pose:=truth/base_pose"]
    listener = subprocess.Popen([sys.executable, str(script), str(FRAMES), "25"], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    procs = [
        subprocess.Popen([sys.executable, "-m", "task_recognition.nodes.mocap_ik"], env=ros_env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
        subprocess.Popen([sys.executable, "-m", "sot_sim.nodes.mocap_sim_node", "--ros-args",
                          "-p", "source:=joint_states", "-p", "seed:=7", *remap], env=ros_env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
    ]
    try:
        assert listener.stdout.readline().strip() == "MATCHED"
        robot_node = subprocess.run(
            [sys.executable, "-m", "sot_sim.nodes.sot_sim_node", "--ros-args", "-p", f"scenario:={SCENARIO}",
             "-p", f"duration_s:={DURATION_S}", "-p", f"rate_hz:={RATE_HZ}", "-p", "real_time:=true",
             "-p", "min_subscribers:=2", "-p", "subscriber_timeout_s:=15.0", "-p", "linger_s:=0.5",
             "-p", "lead_in_s:=0.0", *remap],
            env=ros_env, capture_output=True, text=True, timeout=40)
        out, _ = listener.communicate(timeout=30)
    finally:
        listener.kill()
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
    assert robot_node.returncode == 0, robot_node.stderr[-800:]
    got = json.loads(out.strip().splitlines()[-1])
    assert len(got["truth"]) == FRAMES
    assert sorted(got["ik"]) == sorted(got["truth"]), f"{len(got['ik'])} of {FRAMES} robot samples came back from the IK"
    from task_recognition.robot import load_robot

    robot = load_robot(CONFIG / "robot.yaml")
    joints = [n for n in robot.actuated_joints if n not in robot.locked_joints]
    err = np.array([[got["ik"][k][n] - got["truth"][k][n] for n in joints] for k in got["truth"]])
    rms_deg = float(np.degrees(np.sqrt(np.mean(err**2))))
    assert rms_deg < 1.0, f"joint RMS error {rms_deg:.3f} deg"
