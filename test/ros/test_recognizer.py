"""The recognizer node with real processes over DDS: sot_sim → recognizer gives the scenario's task set on
``~/detected_tasks`` and ``~/report``; ``~/analyze`` analyses on demand."""

from __future__ import annotations

import json
from pathlib import Path

from ros_testing import listener, nodes, start_node, status_values

SIM = "sot_sim.nodes.sot_sim_node"
RECOGNIZER = "task_recognition.nodes.recognizer"
FAST_SIM = ["-p", "real_time:=false", "-p", "linger_s:=3.0"]  # publish the 3 s motion at once (stamps = sim time)


def _qos():
    from task_recognition.nodes.qos import LATCHED_QOS

    return LATCHED_QOS


def header_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def offline_result(joint_states: list, overrides: dict) -> dict:
    """The ``to_dict()`` of ``recognize()`` in this process on the motion a recognizer with its default parameters
    and ``overrides`` cuts from these messages (the core's stream session: the node's own), with the motion's
    warnings and segment, as JSON."""
    from task_recognition.config import config_file
    from task_recognition.messages import stamp_to_ns
    from task_recognition.nodes.parameters import load_defaults
    from task_recognition.nodes.recognizer import SPECS, segmentation_params, stream_params
    from task_recognition.pool import load_pool
    from task_recognition.results import Method
    from task_recognition.reverse_control import RecognitionOptions, recognize
    from task_recognition.stream import MotionReady, StreamSession

    values = {**load_defaults("recognizer", SPECS), **overrides}
    pool = load_pool(config_file(values["pool_file"]))
    session = StreamSession(stream_params(values), segmentation_params(values), required_joints=pool.robot.controlled_joints,
                            use_base_pose=values["use_base_pose"])
    for k, msg in enumerate(joint_states):
        session.joint_state(stamp_to_ns(msg.header.stamp), list(msg.name), list(msg.position), 0.001 * k)
    for k in range(40):  # the stream stops: what is held comes out
        session.poll(0.001 * len(joint_states) + 0.05 * (k + 1))
    motions = [event for event in session.take_events() if isinstance(event, MotionReady)]
    assert len(motions) == 1, f"the stream session cut {len(motions)} motions"
    options = RecognitionOptions(method=Method(values["method"]), epsilon=values["epsilon"] if values["epsilon"] > 0 else None,
                                 skip_ms=values["skip_ms"])
    result = recognize(motions[0].segment.trajectory, pool, options)
    result.warnings.extend(motions[0].warnings)
    return json.loads(json.dumps({**result.to_dict(), "segment": motions[0].segment.describe()}))


def test_sot_sim_to_recognizer_gives_the_scenario_task_set_equal_to_offline_recognize_and_a_late_subscriber_gets_it(
        ros_env: dict, tmp_path: Path) -> None:
    """Motion 2b streamed by sot_sim is segmented and analysed automatically: the detected set equals the
    ground truth, each status carries order/score/gain/target/subsumes, the JSON report matches and equals, field
    by field, ``recognize()`` in this process on the samples the node was sent (the node's analysis processes and
    stream path change nothing), and a subscriber that joins after the result still receives it (reliable +
    transient_local). The base is reconstructed from the support foot, as in ``bench latency``: sot_sim waits
    for ``joint_states`` subscribers only, and its first base poses can reach a subscriber that is not matched
    yet (seen here at load 20: the node then falls back to the support foot, with a warning)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from task_recognition.nodes.qos import stream_qos

    overrides = {"use_base_pose": False}
    with listener(ros_env) as ros, nodes(start_node(RECOGNIZER, ros_env, tmp_path / "recognizer.log",
                                                    ros_args=["-p", "use_base_pose:=false"])):
        ros.subscribe(JointState, "/joint_states", stream_qos(5000))  # what the recognizer is sent
        ros.subscribe(DiagnosticArray, "/recognizer/detected_tasks", _qos())
        ros.subscribe(String, "/recognizer/report", _qos())
        ros.subscribe(String, "/ground_truth", _qos())
        ros.subscribe(DiagnosticArray, "/recognizer/segments", 10)
        assert ros.spin_until(lambda: ros.matched("/recognizer/segments"), 20.0), "~/segments not matched"
        with nodes(start_node(SIM, ros_env, tmp_path / "sot_sim.log",
                              ros_args=["-p", "scenario:=2b", "-p", "min_subscribers:=2", *FAST_SIM])):
            arrived = ros.spin_until(lambda: ros.messages["/recognizer/detected_tasks"] and
                                     ros.messages["/recognizer/report"] and ros.messages["/ground_truth"] and
                                     ros.messages["/recognizer/segments"], 25.0)
            if arrived:  # the samples after the motion's end, which the node saw before it cut it
                end_s = json.loads(ros.messages["/recognizer/report"][-1].data)["segment"]["end_s"]
                ros.spin_until(lambda: header_s(ros.messages["/joint_states"][-1]) > end_s + 0.5, 20.0)
        log = (tmp_path / "recognizer.log").read_text()
        missing = [topic for topic, got in ros.messages.items() if not got]
        assert arrived, f"nothing on {missing}; recognizer log:\n{log[-1500:]}"
        truth = json.loads(ros.messages["/ground_truth"][-1].data)
        result = ros.messages["/recognizer/detected_tasks"][-1]
        names = [status.name for status in result.status]
        assert sorted(names) == sorted(task["name"] for task in truth["tasks"]), log[-1500:]
        for status in result.status:
            values = status_values(status)
            assert set(values) >= {"order", "score", "gain", "target", "subsumes"}
            assert int(values["order"]) >= 1 and float(values["score"]) >= 0.0
            assert isinstance(json.loads(values["target"]), list)
        assert sorted(int(status_values(s)["order"]) for s in result.status) == list(range(1, len(names) + 1))
        report = json.loads(ros.messages["/recognizer/report"][-1].data)
        assert [task["name"] for task in report["tasks"]] == [
            s.name for s in sorted(result.status, key=lambda s: int(status_values(s)["order"]))]
        assert report["segment"]["samples"] >= 100 and report["segment"]["end_reason"] in ("settled", "stream_stopped")
        offline = offline_result(ros.messages["/joint_states"], overrides)
        assert report["segment"] == offline["segment"], "the node and the stream session here cut other motions"
        assert {key: report[key] for key in offline} == offline

        segment = ros.messages["/recognizer/segments"][-1]  # one constant stack: one message, its set first
        head = segment.status[0]
        assert head.name == "segment" and status_values(head)["index"] == "1" == status_values(head)["count"]
        assert [s.name for s in segment.status[1:]] == names
        assert (segment.header.stamp.sec, segment.header.stamp.nanosec) == (result.header.stamp.sec, result.header.stamp.nanosec)

        late = []
        ros.node.create_subscription(DiagnosticArray, "/recognizer/detected_tasks", late.append, _qos())
        assert ros.spin_until(lambda: bool(late), 10.0), "a late subscriber did not get the last result"
        assert [s.name for s in late[0].status] == names


def test_analyze_service_reports_the_last_motion_and_refuses_when_there_is_none(ros_env: dict, tmp_path: Path) -> None:
    """With auto_analyze off nothing is published by itself; ~/analyze first answers success=false (no data),
    then, after motion 2a, success=true with the detected names, which are also published."""
    from diagnostic_msgs.msg import DiagnosticArray
    from std_srvs.srv import Trigger

    recognizer = start_node(RECOGNIZER, ros_env, tmp_path / "recognizer.log", ros_args=["-p", "auto_analyze:=false"])
    with listener(ros_env) as ros, nodes(recognizer):
        ros.subscribe(DiagnosticArray, "/recognizer/detected_tasks", _qos())
        empty = ros.call(Trigger, "/recognizer/analyze", Trigger.Request(), resend_s=None)
        assert empty is not None and not empty.success and "no motion" in empty.message
        sim = start_node(SIM, ros_env, tmp_path / "sot_sim.log", ros_args=["-p", "scenario:=2a", "-p", "real_time:=false"])
        with nodes(sim):
            assert ros.spin_until(lambda: sim.poll() is not None, 25.0), "sot_sim did not finish"
        assert sim.returncode == 0
        ros.spin_for(1.0)
        assert ros.messages["/recognizer/detected_tasks"] == []  # auto_analyze is off
        response = ros.call(Trigger, "/recognizer/analyze", Trigger.Request(), timeout_s=20.0, resend_s=None)
        log = (tmp_path / "recognizer.log").read_text()
        assert response is not None and response.success, log[-1500:]
        assert ros.spin_until(lambda: bool(ros.messages["/recognizer/detected_tasks"]), 5.0)
        names = [s.name for s in ros.messages["/recognizer/detected_tasks"][-1].status]
        assert sorted(names) == ["com", "right_grab", "two_feet"], log[-1500:]
        assert response.message.startswith("detected: ") and all(name in response.message for name in names)


def test_mocap_chain_sot_sim_mocap_sim_mocap_ik_recognizer_gives_the_scenario_task_set(
        ros_env: dict, tmp_path: Path) -> None:
    """sot_sim → mocap_sim (following joint_states) → mocap_ik → recognizer, all in their own processes
    (the IK and its recognizer in namespace /mocap), all started at once as a launch file does: the recognizer on
    the IK's joint angles finds the task set of the simulated motion (2a), which stands only 0.5 s first. sot_sim
    waits for mocap_sim only; the relays (mocap_sim, mocap_ik) publish transient_local and their subscribers (mocap_ik,
    the recognizer) request it, as the demo sets them, so DDS delivers what was sent before a late match. Before (25 Dec, load ~10): the relays' first frames went out before their
    output had matched the next node (the IK's joint_states matched the recognizer up to 1.4 s after the
    recognizer showed on the graph), and the recognizer, seeing a robot already moving, rightly refused the
    motion, or saw nothing: 3 failures in 3 runs of this test; 7 passes in 7 since (4 with a CPU hog)."""
    from diagnostic_msgs.msg import DiagnosticArray

    from task_recognition.demo import RELAYED

    chain = [
        start_node(RECOGNIZER, ros_env, tmp_path / "recognizer.log", ros_args=["-r", "__ns:=/mocap", *RELAYED]),
        start_node("task_recognition.nodes.mocap_ik", ros_env, tmp_path / "mocap_ik.log",
                   ros_args=["-r", "__ns:=/mocap", "-r", "mocap/bodies:=/mocap/bodies", *RELAYED]),
        start_node("sot_sim.nodes.mocap_sim_node", ros_env, tmp_path / "mocap_sim.log",
                   ros_args=["-p", "source:=joint_states"]),
        start_node(SIM, ros_env, tmp_path / "sot_sim.log", ros_args=["-p", "scenario:=2a", *FAST_SIM]),
    ]
    with listener(ros_env) as ros, nodes(*chain):
        ros.subscribe(DiagnosticArray, "/mocap/recognizer/detected_tasks", _qos())
        arrived = ros.spin_until(lambda: bool(ros.messages["/mocap/recognizer/detected_tasks"]), 45.0)
        logs = "\n".join(f"--- {p.name}\n" + p.read_text()[-700:] for p in tmp_path.glob("*.log"))
        assert arrived, logs
        names = sorted(s.name for s in ros.messages["/mocap/recognizer/detected_tasks"][-1].status)
        assert names == ["com", "right_grab", "two_feet"], logs


def test_a_transient_local_recognizer_says_in_one_line_that_a_volatile_robot_publisher_is_incompatible(
        ros_env: dict, tmp_path: Path) -> None:
    """A recognizer set up for a relay (input_durability transient_local) next to a volatile joint_states publisher
    (a real robot's): DDS pairs them never, and the recognizer's log says so in one warning line naming the
    topic, the policy and the parameter to change, rather than sitting silent."""
    from sensor_msgs.msg import JointState

    from task_recognition.nodes.qos import STREAM_QOS

    log = tmp_path / "recognizer.log"
    recognizer = start_node(RECOGNIZER, ros_env, log, ros_args=["-p", "input_durability:=transient_local",
                                                                "-p", "use_base_pose:=false"])
    with listener(ros_env) as ros, nodes(recognizer):
        publisher = ros.node.create_publisher(JointState, "/joint_states", STREAM_QOS)
        warned = ros.spin_until(lambda: "incompatible" in log.read_text(), 20.0)
        ros.spin_for(0.5)
        assert warned, log.read_text()
        assert publisher.get_subscription_count() == 0
    lines = [line for line in log.read_text().splitlines() if "incompatible" in line.lower()]
    assert len(lines) == 1, lines
    assert "/joint_states" in lines[0] and "DURABILITY" in lines[0] and "input_durability:=volatile" in lines[0]


def test_a_robot_standing_still_is_reported_at_rest_on_every_output(ros_env: dict, tmp_path: Path, repo_root: Path) -> None:
    """2 s of one posture (no joint moves) analysed through ~/analyze: the answer says the robot was at rest, the
    JSON report has ``"at_rest": true`` and no task, ~/segments one segment at rest with no task status, and
    /diagnostics an OK "robot at rest" status — not a WARN "not explained"."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from task_recognition.bag import read_trajectory
    from task_recognition.nodes.conversions import ns_to_stamp
    from task_recognition.nodes.qos import stream_qos
    from task_recognition.results import AT_REST_NOTE

    posture = read_trajectory(repo_root / "bags" / "paper" / "motion_2a").slice(0, 1)
    recognizer = start_node(RECOGNIZER, ros_env, tmp_path / "recognizer.log",
                            ros_args=["-p", "auto_analyze:=false", "-p", "use_base_pose:=false"])
    with listener(ros_env) as ros, nodes(recognizer):
        ros.subscribe(String, "/recognizer/report", _qos())
        ros.subscribe(DiagnosticArray, "/recognizer/segments", 10)
        ros.subscribe(DiagnosticArray, "/diagnostics", 100)
        publisher = ros.node.create_publisher(JointState, "/joint_states", stream_qos(1000))
        log = tmp_path / "recognizer.log"
        assert ros.spin_until(lambda: publisher.get_subscription_count() >= 1 and
                              ros.matched("/recognizer/segments", "/diagnostics"), 20.0), log.read_text()
        for k in range(400):  # 2 s at 200 Hz
            msg = JointState(name=list(posture.joint_names), position=[float(v) for v in posture.positions[0]])
            msg.header.stamp = ns_to_stamp(1_700_000_000_000_000_000 + k * 5_000_000)
            publisher.publish(msg)
            ros.spin_for(0.001)
        ros.spin_for(1.0)
        response = ros.call(Trigger, "/recognizer/analyze", Trigger.Request(), timeout_s=20.0, resend_s=None)
        assert response is not None and response.success and "at rest" in response.message, log.read_text()[-1500:]
        assert ros.spin_until(lambda: bool(ros.messages["/recognizer/report"]) and bool(ros.messages["/recognizer/segments"]), 10.0)
        report = json.loads(ros.messages["/recognizer/report"][-1].data)
        assert report["at_rest"] is True and report["tasks"] == [] and report["explained"] is True
        segment = ros.messages["/recognizer/segments"][-1]
        assert len(segment.status) == 1 and status_values(segment.status[0])["at_rest"] == "true"
        assert segment.status[0].level == DiagnosticStatus.OK
        assert ros.spin_until(lambda: any(s.message == AT_REST_NOTE for m in ros.messages["/diagnostics"] for s in m.status), 5.0)
        at_rest = [s for m in ros.messages["/diagnostics"] for s in m.status if s.message == AT_REST_NOTE]
        assert all(s.level == DiagnosticStatus.OK for s in at_rest)
        assert not any("not explained" in s.message for m in ros.messages["/diagnostics"] for s in m.status)
