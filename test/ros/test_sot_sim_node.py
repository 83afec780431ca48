"""The sot_sim node over real DDS: every sample of a motion reaches a subscriber in another process, and the
latched ground truth reaches a subscriber that joins after the motion."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from geometry_msgs.msg import PoseStamped
from ros_testing import Listener, listener, nodes, start_node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from task_recognition.nodes.qos import LATCHED_QOS, STREAM_QOS

DURATION_S = 0.5
RATE_HZ = 200.0
SAMPLES = int(round(DURATION_S * RATE_HZ)) + 1

SOT_SIM = "sot_sim.nodes.sot_sim_node"


def listen_to_a_motion(ros_env: dict, log: Path, ros_args: list[str]) -> tuple[int | None, Listener, int]:
    """Run the sot_sim node with ``ros_args`` while a listener in this process takes joint_states and base_pose,
    and subscribes to the latched ground_truth only once the whole motion has arrived (a late joiner); (exit
    code, listener, samples received when it joined). The listener is closed on return (its messages stay)."""
    with listener(ros_env) as ros:
        ros.subscribe(JointState, "/joint_states", STREAM_QOS)
        ros.subscribe(PoseStamped, "/base_pose", STREAM_QOS)
        with nodes(start_node(SOT_SIM, ros_env, log, ros_args=ros_args)) as (node,):
            ros.spin_until(lambda: len(ros.messages["/joint_states"]) >= SAMPLES
                           and len(ros.messages["/base_pose"]) >= SAMPLES, 25.0)
            joined_late_after = len(ros.messages["/joint_states"])
            ros.subscribe(String, "/ground_truth", LATCHED_QOS)
            ros.spin_until(lambda: bool(ros.messages["/ground_truth"]), 25.0)
            ros.spin_for(0.3)  # anything extra (duplicates) would show up here
            code = ros.spin_until_exit(node, 30.0)
    return code, ros, joined_late_after


@pytest.mark.parametrize("real_time", [False, True])
def test_every_sample_and_the_late_latched_ground_truth_arrive(tmp_path: Path, ros_env: dict, real_time: bool) -> None:
    """A subscriber in another process gets all samples of the motion (strictly increasing stamps, 32 joints with
    position and velocity, a base pose per sample), and the ground truth although it subscribes after the motion."""
    log = tmp_path / "sot_sim.log"
    code, ros, joined_late_after = listen_to_a_motion(ros_env, log, [
        "-p", "scenario:=2a", "-p", f"duration_s:={DURATION_S}", "-p", f"rate_hz:={RATE_HZ}",
        "-p", f"real_time:={'true' if real_time else 'false'}", "-p", "linger_s:=2.0",
        "-p", "subscriber_timeout_s:=20.0", "-p", "lead_in_s:=0.0"])
    assert code == 0, log.read_text()[-800:]
    stamps = ros.stamps_ns("/joint_states")
    assert len(stamps) == SAMPLES, f"{len(stamps)} of {SAMPLES} samples; node log: {log.read_text()[-500:]}"
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert abs((stamps[-1] - stamps[0]) * 1e-9 - DURATION_S) < 1e-6  # stamps are simulation times
    layouts = {(tuple(m.name), len(m.position), len(m.velocity)) for m in ros.messages["/joint_states"]}
    assert len(layouts) == 1 and len(next(iter(layouts))[0]) == 32
    assert [layout[1:] for layout in layouts] == [(32, 32)]
    assert len(ros.messages["/base_pose"]) == SAMPLES
    assert {m.header.frame_id for m in ros.messages["/base_pose"]} == {"world"}
    assert joined_late_after == SAMPLES and len(ros.messages["/ground_truth"]) == 1
    truth = json.loads(ros.messages["/ground_truth"][0].data)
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
