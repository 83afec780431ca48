"""The replay node with real processes over DDS: bags (mcap and sqlite3, written here with rosbags) are played
with their topics, types, bytes and timing; options select, remap, offset, speed up and loop; replay →
recognizer yields the recorded motion's task set."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ros_testing import listener, nodes, start_node

REPLAY = "task_recognition.nodes.replay"
RECOGNIZER = "task_recognition.nodes.recognizer"
REPO_ROOT = Path(__file__).resolve().parents[2]
N_SAMPLES = 60
PERIOD_NS = 10_000_000  # 100 Hz
T0_NS = 1_700_000_000_000_000_000


def _stream_qos():
    from task_recognition.nodes.qos import LATCHED_QOS, STREAM_QOS

    return STREAM_QOS, LATCHED_QOS


def write_small_bag(path: Path, storage: str) -> list[bytes]:
    """60 JointStates at 100 Hz, a ground truth and an extra String topic; the recorded JointState bytes."""
    from task_recognition.bag_format import typestore
    from task_recognition.bag_writer import BagWriter

    ts = typestore()
    positions = np.linspace(0.0, 0.5, N_SAMPLES)[:, None] * np.ones((1, 3))
    with BagWriter(path, storage=storage) as bag:
        bag.write_ground_truth(T0_NS, {"scenario": "test", "tasks": [{"name": "com"}]})
        for k in range(N_SAMPLES):
            t_ns = T0_NS + k * PERIOD_NS
            bag.write_joint_states(t_ns, ["a", "b", "c"], positions[k], np.zeros(3))
            if k % 10 == 0:
                bag.write("/other", "std_msgs/msg/String", t_ns, ts.types["std_msgs/msg/String"](data=f"x{k}"))
    from task_recognition.bag import open_bag

    with open_bag(path) as reader:
        return [raw for topic, _, _, raw in reader.raw_messages(["/joint_states"])]


def play_to_the_end(ros, ros_env: dict, tmp_path: Path, args: list[str]) -> tuple[list, str]:
    """Replay ``args`` (waiting for the test listener's subscription) until it exits 0; the N_SAMPLES JointStates
    the listener received, and the replay log."""
    replay = start_node(REPLAY, ros_env, tmp_path / "replay.log", args=[*args, "--wait-node", "test_listener"])
    with nodes(replay):
        ros.spin_until(lambda: replay.poll() is not None, 25.0)
        ros.spin_for(0.5)
    log = (tmp_path / "replay.log").read_text()
    assert replay.returncode == 0, log
    received = ros.messages["/joint_states"]
    assert len(received) == N_SAMPLES, log
    return received, log


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_replay_publishes_the_recorded_bytes_on_the_selected_remapped_topics_at_the_scaled_pace(
        storage: str, ros_env: dict, tmp_path: Path) -> None:
    """--rate 2 --topics /joint_states /ground_truth --remap /ground_truth:=/truth: every JointState arrives,
    byte-identical to the bag, spread over (N-1)·10 ms / 2; the ground truth arrives on /truth (latched); the
    unselected /other is not published; the process exits 0 by itself."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    recorded = write_small_bag(tmp_path / "bag", storage)
    stream, latched = _stream_qos()
    with listener(ros_env) as ros:
        ros.subscribe(JointState, "/joint_states", stream, raw=True)
        ros.subscribe(String, "/truth", latched)
        ros.subscribe(String, "/other", stream)
        received, log = play_to_the_end(ros, ros_env, tmp_path, [
            str(tmp_path / "bag"), "--rate", "2", "--topics", "/joint_states", "/ground_truth",
            "--remap", "/ground_truth:=/truth"])
        assert [bytes(m) for m in received] == recorded
        arrivals = np.array(ros.arrivals["/joint_states"])
        expected_s = (N_SAMPLES - 1) * PERIOD_NS * 1e-9 / 2.0
        assert expected_s * 0.8 <= arrivals[-1] - arrivals[0] <= expected_s + 0.25
        assert [json.loads(m.data)["scenario"] for m in ros.messages["/truth"]] == ["test"]
        assert ros.messages["/other"] == []


def test_start_offset_skips_the_beginning_and_loop_plays_again(ros_env: dict, tmp_path: Path) -> None:
    """--start-offset 0.3 plays the 30 JointStates from 0.3 s on; --loop plays them again and again until
    stopped (then exit code 0)."""
    from sensor_msgs.msg import JointState

    write_small_bag(tmp_path / "bag", "mcap")
    stream, _ = _stream_qos()
    with listener(ros_env) as ros:
        ros.subscribe(JointState, "/joint_states", stream)
        replay = start_node(REPLAY, ros_env, tmp_path / "replay.log",
                            args=[str(tmp_path / "bag"), "--start-offset", "0.3", "--rate", "4", "--loop",
                                  "--wait-node", "test_listener"])
        with nodes(replay):
            assert ros.spin_until(lambda: len(ros.messages["/joint_states"]) >= 3 * 30, 20.0), \
                (tmp_path / "replay.log").read_text()
            assert replay.poll() is None  # still looping
        assert replay.returncode == 0
        first = [m.position[0] for m in ros.messages["/joint_states"][:30]]
        np.testing.assert_allclose(first, np.linspace(0.0, 0.5, N_SAMPLES)[30:])
        again = [m.position[0] for m in ros.messages["/joint_states"][30:60]]
        np.testing.assert_allclose(again, first)


def test_missing_bag_and_bad_options_are_one_line_errors(ros_env: dict, tmp_path: Path) -> None:
    """A bag that does not exist, a topic the bag lacks and a malformed remap: exit code 2, one line naming
    the problem, no traceback."""
    bag = tmp_path / "bag"
    write_small_bag(bag, "mcap")
    cases = [([str(tmp_path / "nope")], "no such file"), ([str(bag), "--topics", "/missing"], "/missing"),
             ([str(bag), "--remap", "/a=/b"], "FROM:=TO"), ([str(bag), "--rate", "0"], "rate")]
    for args, needle in cases:
        result = subprocess.run([sys.executable, "-m", REPLAY, *args], env=ros_env, capture_output=True, text=True,
                                timeout=30)
        assert result.returncode == 2, (args, result.stderr)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and "Traceback" not in result.stderr, (args, result.stderr)


def test_replay_of_the_paper_bag_2b_into_a_running_recognizer_yields_the_2b_task_set(
        ros_env: dict, tmp_path: Path) -> None:
    """`replay` of motion 2b (at rate 2) with a recognizer running: /recognizer/detected_tasks holds the ground
    truth's task set of the bag. (The paper bag starts moving at its first sample, and the recognizer refuses a
    motion whose start it did not see: the bag is rewritten here with the robot standing 0.5 s first.)"""
    from diagnostic_msgs.msg import DiagnosticArray

    from sot_sim.standing import stand_before
    from task_recognition.bag import read_ground_truth, read_trajectory
    from task_recognition.bag_writer import BagWriter

    paper = REPO_ROOT / "bags" / "paper" / "motion_2b"
    if not (paper / "metadata.yaml").is_file():
        pytest.fail(f"{paper} missing: run `make bags`")
    ground_truth = read_ground_truth(paper)
    truth = sorted(task["name"] for task in ground_truth["tasks"])
    recorded = read_trajectory(paper)
    standing, _ = stand_before(recorded, np.zeros_like(recorded.positions), 0.5)
    bag = tmp_path / "motion_2b"
    with BagWriter(bag) as writer:
        writer.write_ground_truth(T0_NS, ground_truth)
        writer.write_trajectory(standing, T0_NS + 500_000_000)
    _, latched = _stream_qos()
    with listener(ros_env) as ros, nodes(start_node(RECOGNIZER, ros_env, tmp_path / "recognizer.log")):
        ros.subscribe(DiagnosticArray, "/recognizer/detected_tasks", latched)
        replay = start_node(REPLAY, ros_env, tmp_path / "replay.log", args=[str(bag), "--rate", "2"])
        with nodes(replay):
            arrived = ros.spin_until(lambda: bool(ros.messages["/recognizer/detected_tasks"]), 25.0)
        log = (tmp_path / "recognizer.log").read_text()
        assert arrived, log[-1500:] + (tmp_path / "replay.log").read_text()
        assert replay.returncode == 0
        names = sorted(s.name for s in ros.messages["/recognizer/detected_tasks"][-1].status)
        assert names == truth, log[-1500:]


def test_a_ros1_bag_is_replayed_as_ros2_messages(ros_env: dict, tmp_path: Path) -> None:
    """A ROS 1 `.bag` (converted from the small bag): its JointStates arrive as ROS 2 messages with the recorded
    stamps and positions (ROS 1 serialisation converted, Header.seq dropped)."""
    import sys as _sys

    from sensor_msgs.msg import JointState

    _sys.path.insert(0, str(REPO_ROOT / "test" / "core"))
    from test_ros1_bags import to_ros1

    write_small_bag(tmp_path / "bag", "mcap")
    bag = to_ros1(tmp_path / "bag", tmp_path / "small.bag")
    stream, _ = _stream_qos()
    with listener(ros_env) as ros:
        ros.subscribe(JointState, "/joint_states", stream)
        received, _ = play_to_the_end(ros, ros_env, tmp_path, [str(bag), "--rate", "4"])
        np.testing.assert_allclose([m.position[0] for m in received], np.linspace(0.0, 0.5, N_SAMPLES))
        stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in received]
        assert stamps == [T0_NS + k * PERIOD_NS for k in range(N_SAMPLES)]
