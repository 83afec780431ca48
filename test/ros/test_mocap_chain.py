"""mocap_sim → mocap_ik over real DDS (separate processes): the IK's joint_states match the simulated motion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from ros_testing import listener, nodes, start_node
from sensor_msgs.msg import JointState

from sot_sim.scenarios import load_scenarios, simulate_scenario
from task_recognition.demo import RELAYED
from task_recognition.messages import stamp_to_ns
from task_recognition.nodes.qos import STREAM_QOS, stream_qos
from task_recognition.robot import load_robot

CONFIG = Path(__file__).resolve().parents[2] / "config"
SCENARIO = "2a"
DURATION_S = 0.5
RATE_HZ = 200.0
FRAMES = int(round(DURATION_S * RATE_HZ)) + 1
MOCAP_IK = "task_recognition.nodes.mocap_ik"
MOCAP_SIM = "sot_sim.nodes.mocap_sim_node"
SOT_SIM = "sot_sim.nodes.sot_sim_node"


def test_mocap_sim_to_mocap_ik_joint_states_match_ground_truth_also_for_a_subscriber_that_joins_after(
        tmp_path: Path, ros_env: dict) -> None:
    """Every mocap frame of a scenario, at the default noise and through the shipped calibration, comes back from
    mocap_ik as a joint_states sample (and a base pose in `world`) whose joints are within 1° RMS of the motion —
    to a joint_states subscriber that joins only after the IK solved the frames (a consumer that starts, or is
    matched by discovery, late) and requests transient_local: the IK's output is transient_local, so DDS keeps the
    frames and delivers them on the match (without that, the first frames were lost and a recognizer refused the
    motion, 25 Dec). A volatile subscriber joining at the same time does not get the frames sent before it."""
    ik = start_node(MOCAP_IK, ros_env, tmp_path / "mocap_ik.log")
    with listener(ros_env) as ros, nodes(ik):
        ros.subscribe(PoseStamped, "/base_pose", STREAM_QOS)
        assert ros.spin_until(lambda: ros.node.count_publishers("/joint_states") > 0, 25.0), ik.tail()
        sim = start_node(MOCAP_SIM, ros_env, tmp_path / "mocap_sim.log", ros_args=[
            "-p", f"scenario:={SCENARIO}", "-p", f"duration_s:={DURATION_S}", "-p", f"rate_hz:={RATE_HZ}",
            "-p", "seed:=5", "-p", "linger_s:=0.5", "-p", "subscriber_timeout_s:=15.0", "-p", "lead_in_s:=0.0"])
        with nodes(sim):
            code = ros.spin_until_exit(sim, 40.0)
        assert code == 0, sim.tail()
        late_volatile: list = []  # a consumer of the live stream only
        ros.node.create_subscription(JointState, "/joint_states", late_volatile.append, STREAM_QOS)
        ros.subscribe(JointState, "/joint_states", stream_qos(0, "transient_local"))  # only now: frames were sent
        ros.spin_until(lambda: len(ros.messages["/joint_states"]) >= FRAMES, 25.0)
        ros.spin_for(0.3)
        samples = ros.messages["/joint_states"]
        assert len(samples) == FRAMES, f"{len(samples)} of {FRAMES} frames came back; mocap_ik log:\n{ik.tail(12)}"
        assert len(late_volatile) < FRAMES
    assert len(ros.messages["/base_pose"]) == FRAMES
    assert {m.header.frame_id for m in ros.messages["/base_pose"]} == {"world"}
    stamps = np.array(ros.stamps_ns("/joint_states"))
    np.testing.assert_allclose(np.diff(stamps), 1e9 / RATE_HZ, atol=2.0)  # stamps of the mocap frames, 5 ms apart

    scenarios = load_scenarios(CONFIG / "scenarios.yaml")
    pool = scenarios.load_pool()
    run = simulate_scenario(scenarios[SCENARIO], pool, scenarios, duration_s=DURATION_S, rate_hz=RATE_HZ)
    robot = pool.robot
    truth = run.result.configurations[:, robot.joint_q_indices(robot.actuated_joints)]
    names = list(samples[0].name)
    assert names == robot.actuated_joints
    estimated = np.array([list(m.position) for m in samples])
    locked = [names.index(n) for n in robot.locked_joints]
    err = np.delete(estimated - truth, locked, axis=1)
    rms_deg = float(np.degrees(np.sqrt(np.mean(err**2))))
    assert rms_deg < 1.0, f"joint RMS error {rms_deg:.3f} deg"


def test_mocap_sim_follows_a_live_robot_and_mocap_ik_recovers_it(tmp_path: Path, ros_env: dict) -> None:
    """sot_sim (joint_states remapped to truth/) → mocap_sim (source joint_states) → mocap_ik: every robot sample
    comes back from the IK with the same stamp and its joints within 1° RMS of the robot's. The IK takes
    mocap_sim's transient_local output with input_durability transient_local, as in the demo; this test's own
    joint_states subscriber is volatile (a robot's consumer, ``ros2 topic echo``): it gets the IK's live stream."""
    remap = ["-r", "joint_states:=truth/joint_states", "-r", "base_pose:=truth/base_pose"]
    chain = (start_node(MOCAP_IK, ros_env, tmp_path / "mocap_ik.log", ros_args=list(RELAYED)),
             start_node(MOCAP_SIM, ros_env, tmp_path / "mocap_sim.log",
                        ros_args=["-p", "source:=joint_states", "-p", "seed:=7", *remap]))
    with listener(ros_env) as ros, nodes(*chain):
        ros.subscribe(JointState, "/truth/joint_states", STREAM_QOS)
        ros.subscribe(JointState, "/joint_states", STREAM_QOS)
        node = ros.node
        assert ros.spin_until(lambda: node.count_publishers("/joint_states") and node.count_subscribers("/mocap/bodies")
                              and node.count_publishers("/mocap/bodies"), 25.0), chain[0].tail() + chain[1].tail()
        ros.spin_for(1.0)  # let this volatile listener match mocap_ik (mocap_ik's input is transient_local)
        robot_node = start_node(SOT_SIM, ros_env, tmp_path / "sot_sim.log", ros_args=[
            "-p", f"scenario:={SCENARIO}", "-p", f"duration_s:={DURATION_S}", "-p", f"rate_hz:={RATE_HZ}",
            "-p", "real_time:=true", "-p", "min_subscribers:=2", "-p", "subscriber_timeout_s:=15.0",
            "-p", "linger_s:=0.5", "-p", "lead_in_s:=0.0", *remap])
        with nodes(robot_node):
            ros.spin_until(lambda: len(ros.messages["/joint_states"]) >= FRAMES
                           and len(ros.messages["/truth/joint_states"]) >= FRAMES, 25.0)
            code = ros.spin_until_exit(robot_node, 40.0)
        assert code == 0, robot_node.tail()
    got = {which: {stamp_to_ns(m.header.stamp): dict(zip(m.name, m.position)) for m in ros.messages[topic]}
           for which, topic in (("truth", "/truth/joint_states"), ("ik", "/joint_states"))}
    assert len(got["truth"]) == FRAMES
    assert sorted(got["ik"]) == sorted(got["truth"]), f"{len(got['ik'])} of {FRAMES} robot samples came back from the IK"
    robot = load_robot(CONFIG / "robot.yaml")
    joints = [n for n in robot.actuated_joints if n not in robot.locked_joints]
    err = np.array([[got["ik"][k][n] - got["truth"][k][n] for n in joints] for k in got["truth"]])
    rms_deg = float(np.degrees(np.sqrt(np.mean(err**2))))
    assert rms_deg < 1.0, f"joint RMS error {rms_deg:.3f} deg"
