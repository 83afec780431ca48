"""ROS 1 bags (issue 11): analyze and calibrate read ``.bag`` files (rosbags' rosbag1 reader, ROS 1 message
definitions from the bag); a bag from another robot gets the robot's own one-line message. The ``.bag`` files
are made here from the committed rosbag2 bags with rosbags' converter (ROS 1 Noetic types)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from task_recognition import cli
from task_recognition.bag import read_ground_truth, read_trajectory
from task_recognition.bag_writer import BagWriter

REPO = Path(__file__).resolve().parents[2]


def to_ros1(source: Path, out: Path) -> Path:
    """``source`` (rosbag2) converted to a ROS 1 bag ``out``."""
    from rosbags.convert import convert
    from rosbags.typesys import Stores, get_typestore

    convert([source], out, dst_storage="", dst_version=2, compress=None, compress_mode="",
            default_typestore=get_typestore(Stores.ROS2_JAZZY), typestore=get_typestore(Stores.ROS1_NOETIC),
            exclude_topics=[], include_topics=[], exclude_msgtypes=[], include_msgtypes=[])
    return out


def test_a_ros1_bag_of_a_paper_motion_is_recognised_as_its_set(tmp_path, capsys):
    bag = to_ros1(REPO / "bags/paper/motion_2b", tmp_path / "motion_2b.bag")
    assert cli.main(["analyze", str(bag), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    truth = sorted(t["name"] for t in read_ground_truth(bag)["tasks"])
    assert sorted(t["name"] for t in report["tasks"]) == truth
    assert report["warnings"] == []


def test_a_ros1_bag_of_another_robot_gets_the_none_of_the_robots_joints_message(tmp_path, capsys):
    source = read_trajectory(REPO / "bags/paper/motion_2a")
    ros2 = tmp_path / "other_robot"
    with BagWriter(ros2) as writer:
        for k, t_s in enumerate(source.times_s[:50]):
            writer.write_joint_states(1_700_000_000_000_000_000 + int(t_s * 1e9),
                                      [f"r_{n}" for n in source.joint_names], source.positions[k])
    bag = to_ros1(ros2, tmp_path / "other_robot.bag")
    code = cli.main(["analyze", str(bag)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "none of the robot's joints" in err[0] and "r_leg_left_1_joint" in err[0]


def test_calibrate_reads_a_ros1_static_recording(tmp_path, capsys):
    bag = to_ros1(REPO / "bags/paper_mocap/calibration", tmp_path / "calibration.bag")
    out = tmp_path / "calibration.yaml"
    assert cli.main(["calibrate", str(bag), "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert out.is_file() and max(report["position_residual_m"].values()) < 0.01


@pytest.mark.parametrize("name", ["motion.bag"])
def test_a_missing_ros1_bag_is_one_line(tmp_path, capsys, name):
    assert cli.main(["analyze", str(tmp_path / name)]) == 2
    assert "no such file" in capsys.readouterr().err
