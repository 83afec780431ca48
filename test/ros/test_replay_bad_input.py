"""replay on bad input (issue 10): damaged and empty bags, an offset past the end, type names from the data,
and the wait for the recognizer's own subscription (any other subscriber must not start the replay)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ros_testing import listener, nodes, start_node

REPLAY = "task_recognition.nodes.replay"
REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / "test" / "core"))
from test_bad_input import damage_at, paper_motion, write_bag  # noqa: E402


def run_replay(ros_env: dict, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", REPLAY, *args], env=ros_env, capture_output=True, text=True,
                          timeout=timeout)


def test_a_bag_damaged_at_35_percent_is_played_as_far_as_it_reads_then_exit_2_saying_what_is_missing(
        ros_env: dict, tmp_path: Path) -> None:
    bag = damage_at(write_bag(tmp_path / "whole", paper_motion()), tmp_path / "damaged")
    done = run_replay(ros_env, str(bag), "--rate", "20", "--wait-subscribers", "0")
    assert done.returncode == 2, done.stderr
    text = done.stdout + done.stderr
    assert "damaged" in text and "checksum" in text and "of 701 messages" in text, text
    assert "Traceback" not in text


def test_an_empty_bag_and_an_offset_past_the_end_are_one_line_errors(ros_env: dict, tmp_path: Path) -> None:
    from task_recognition.bag_writer import BagWriter

    with BagWriter(tmp_path / "empty"):
        pass
    cases = [([str(tmp_path / "empty")], "holds no message"),
             ([str(REPO_ROOT / "bags/paper/motion_2a"), "--start-offset", "5"], "past the end")]
    for args, needle in cases:
        done = run_replay(ros_env, *args)
        lines = done.stderr.strip().splitlines()
        assert done.returncode == 2 and len(lines) == 1 and needle in lines[0], (args, done.stderr)
        assert "-9223372036" not in done.stderr + done.stdout


def test_a_type_name_from_the_data_never_imports_a_module() -> None:
    """`this/msg/Foo` would import `this` (and print the Zen of Python); only types declared by installed
    message packages (ament index) are imported."""
    code = ("import sys; from task_recognition.nodes.replay import message_class as m; "
            "assert m('this/msg/Foo') is None and m('os/msg/path') is None and m('sensor_msgs/msg/Nope') is None; "
            "assert m('sensor_msgs/msg/JointState').__name__ == 'JointState'; "
            "print(sorted(x for x in ('this', 'antigravity') if x in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_replay_waits_for_the_recognizer_not_for_any_subscriber(ros_env: dict, tmp_path: Path) -> None:
    """A subscriber that is not the recognizer (a `ros2 topic hz`, here a test node) does not start the replay:
    it plays only after --wait-timeout, saying so."""
    from sensor_msgs.msg import JointState

    from task_recognition.nodes.qos import STREAM_QOS

    with listener(ros_env) as ros:
        ros.subscribe(JointState, "/joint_states", STREAM_QOS)
        replay = start_node(REPLAY, ros_env, tmp_path / "replay.log",
                            args=[str(REPO_ROOT / "bags/paper/motion_2a"), "--rate", "20", "--wait-timeout", "2"])
        with nodes(replay):
            assert ros.spin_until(lambda: replay.poll() is not None, 30.0)
        log = (tmp_path / "replay.log").read_text()
        assert "waiting for node 'recognizer'" in log and "playing anyway" in log, log
        assert replay.returncode == 0, log


def test_paper_mocap_bags_do_not_wait_for_a_ground_truth_subscriber(ros_env: dict, tmp_path: Path) -> None:
    """bags/paper_mocap carry /ground_truth/joint_states: replay waits only on /joint_states, and the listener
    gets every one of the bag's 601 joint states, in order.

    The replay exits once the listener's reader has acknowledged every message (it is then in the reader's
    history, depth 1000), not once the listener's callbacks have run: at rate 10 the bag is played in 0.6 s
    (1000 messages/s), and on a loaded machine this process takes the messages out of its history more slowly
    than that (110–186 of 601 taken when the replay exited, at load 15–20). So the listener keeps spinning
    after the exit until it has taken all of them."""
    from sensor_msgs.msg import JointState

    from task_recognition.bag import open_bag
    from task_recognition.nodes.qos import STREAM_QOS

    bag = REPO_ROOT / "bags/paper_mocap/motion_2a"
    with open_bag(bag) as reader:
        expected = next(info.count for info in reader.topics() if info.name == "/joint_states")
    with listener(ros_env) as ros:
        ros.subscribe(JointState, "/joint_states", STREAM_QOS)
        replay = start_node(REPLAY, ros_env, tmp_path / "replay.log",
                            args=[str(bag), "--rate", "10", "--wait-node", "test_listener", "--wait-timeout", "20"])
        with nodes(replay):
            assert ros.spin_until(lambda: replay.poll() is not None, 30.0), (tmp_path / "replay.log").read_text()
        taken_at_exit = len(ros.messages["/joint_states"])
        ros.spin_until(lambda: len(ros.messages["/joint_states"]) >= expected, 30.0)
        log = (tmp_path / "replay.log").read_text()
        assert replay.returncode == 0 and "playing anyway" not in log, log
        stamps = ros.stamps_ns("/joint_states")
        assert len(stamps) == expected == 601, (f"{len(stamps)} of {expected} joint states ({taken_at_exit} taken "
                                                f"when the replay exited)\n{log}")
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
