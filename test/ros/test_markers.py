"""``~/markers`` of the recognizer through real DDS: the detected targets as a ``visualization_msgs/MarkerArray``
where the result puts them, in the configured frame, latched for late subscribers (RViz, Foxglove)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin

from ros_testing import listener, nodes, start_node

SIM = "sot_sim.nodes.sot_sim_node"
RECOGNIZER = "task_recognition.nodes.recognizer"
FAST_SIM = ["-p", "real_time:=false", "-p", "linger_s:=3.0"]  # publish the 3 s motion at once (stamps = sim time)


def _tip(marker) -> np.ndarray:
    """End point of an ARROW marker given by pose + length (scale.x along the pose's x axis)."""
    q = marker.pose.orientation
    rotation = pin.Quaternion(q.w, q.x, q.y, q.z).toRotationMatrix()
    start = np.array([marker.pose.position.x, marker.pose.position.y, marker.pose.position.z])
    return start + marker.scale.x * rotation[:, 0]


def test_recognizer_publishes_the_detected_targets_as_markers(ros_env: dict, tmp_path: Path) -> None:
    """Motion 3b (screw, gaze, CoM, two feet): after a DELETEALL, the screw target is a frame (three axes) at
    the reported target, the gaze ray ends at the reported gazed point, the CoM is a sphere at its target, the
    support foot is drawn, one label per task; frame_id is the ``markers_frame`` parameter, the stamp the
    motion's last sample (as ~/detected_tasks), and a subscriber that joins later still gets the array."""
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String
    from visualization_msgs.msg import Marker, MarkerArray

    from task_recognition.nodes.qos import LATCHED_QOS

    recognizer = start_node(RECOGNIZER, ros_env, tmp_path / "recognizer.log", ros_args=["-p", "markers_frame:=map"])
    with listener(ros_env) as ros, nodes(recognizer):
        for msg_type, topic in ((MarkerArray, "/recognizer/markers"), (String, "/recognizer/report"),
                                (DiagnosticArray, "/recognizer/detected_tasks")):
            ros.subscribe(msg_type, topic, LATCHED_QOS)
        with nodes(start_node(SIM, ros_env, tmp_path / "sot_sim.log", ros_args=["-p", "scenario:=3b", *FAST_SIM])):
            arrived = ros.spin_until(lambda: all(ros.messages[t] for t in ros.messages), 90.0)  # waits on arrival: slack for a loaded machine
        log = (tmp_path / "recognizer.log").read_text()
        assert arrived, f"no markers; recognizer log:\n{log[-1500:]}"
        report = json.loads(ros.messages["/recognizer/report"][-1].data)
        array = ros.messages["/recognizer/markers"][-1]
        assert array.markers[0].action == Marker.DELETEALL
        drawn = {(m.ns, m.id): m for m in array.markers[1:]}
        assert all(m.header.frame_id == "map" for m in array.markers)
        stamp = ros.messages["/recognizer/detected_tasks"][-1].header.stamp
        assert all((m.header.stamp.sec, m.header.stamp.nanosec) == (stamp.sec, stamp.nanosec) for m in array.markers)

        tasks = {task["name"]: task for task in report["tasks"]}
        assert {"right_screw", "gaze", "com", "two_feet"} <= set(tasks), log[-1500:]
        assert {ns for ns, _ in drawn} == set(tasks) | {"support", "labels"}
        screw = drawn[("right_screw", 0)]
        target = tasks["right_screw"]["params"]["target"]
        assert screw.type == Marker.LINE_LIST and len(screw.points) == 6
        position = [screw.pose.position.x, screw.pose.position.y, screw.pose.position.z]
        orientation = [screw.pose.orientation.x, screw.pose.orientation.y, screw.pose.orientation.z, screw.pose.orientation.w]
        assert np.allclose(position, target[:3], atol=1e-9) and np.allclose(orientation, target[3:], atol=1e-9)
        ray = drawn[("gaze", 1)]
        assert ray.type == Marker.ARROW and np.allclose(_tip(ray), tasks["gaze"]["params"]["gazed_point"], atol=1e-6)
        com = drawn[("com", 0)]
        assert com.type == Marker.SPHERE and np.allclose(
            [com.pose.position.x, com.pose.position.y, com.pose.position.z], tasks["com"]["params"]["target"], atol=1e-9)
        assert drawn[("support", 0)].type == Marker.CUBE
        labels = sorted(m.text.split()[0] for (ns, _), m in drawn.items() if ns == "labels")
        assert labels == sorted([*tasks, "support"])

        late: list = []
        ros.node.create_subscription(MarkerArray, "/recognizer/markers", late.append, LATCHED_QOS)
        assert ros.spin_until(lambda: bool(late), 10.0), "a late subscriber did not get the markers"
        assert len(late[0].markers) == len(array.markers)


def test_a_segmented_result_is_drawn_with_its_last_segment() -> None:
    """With stack switches the markers show the stack in effect at the drawn (last) sample, not the union."""
    from builtin_interfaces.msg import Time
    from visualization_msgs.msg import Marker

    from task_recognition.nodes.markers import result_marker_array
    from task_recognition.pool import load_pool
    from task_recognition.results import DetectedTask, Method, RecognitionResult, SegmentResult
    from task_recognition.trajectory import JointTrajectory

    pool = load_pool(Path(__file__).resolve().parents[2] / "config" / "task_pool.yaml")
    robot = pool.robot

    def result(tasks):
        return RecognitionResult(Method.ROBUST, tasks, 1.0, [0.0] * len(tasks), 0.0, 1e-3, 5, 0.2)

    grab = DetectedTask("right_grab", 1, 0.0, 2.0, [0.35, -0.25, 0.95])
    com = DetectedTask("com", 1, 0.0, 1.0, [0.01, 0.0, 0.86])
    union = result([grab, com])
    union.segments = [SegmentResult(0.0, 0.1, result([grab])), SegmentResult(0.1, 0.2, result([com]))]
    trajectory = JointTrajectory(np.linspace(0.0, 0.2, 5), list(robot.actuated_joints), np.tile(robot.q_reference[7:], (5, 1)),
                                 np.tile(robot.q_reference[:7], (5, 1)), "synthetic")
    array = result_marker_array(union, pool, trajectory, "world", Time())
    drawn = {m.ns for m in array.markers if m.action == Marker.ADD}
    assert drawn == {"com", "support", "labels"}

