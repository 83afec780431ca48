"""The recognizer node on streams as real robots send them, over DDS: JointState split over two publishers, and
a stream that begins in the middle of a motion (refused with a /diagnostics WARN, never a result)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from ros_testing import listener, nodes, start_node, status_values

RECOGNIZER = "task_recognition.nodes.recognizer"
T0_NS = 1_700_000_000_000_000_000


def _motion(scenario: str, duration_s: float):
    from sot_sim.scenarios import load_scenarios, simulate_scenario
    from sot_sim.standing import stand_before
    from task_recognition.config import config_file

    scenarios = load_scenarios(config_file("scenarios.yaml"))
    pool = scenarios.load_pool()
    run = simulate_scenario(scenarios[scenario], pool, scenarios, duration_s=duration_s)
    trajectory = run.trajectory(pool.robot.actuated_joints)
    standing, _ = stand_before(trajectory, np.zeros_like(trajectory.positions), 0.5)
    return standing, sorted(run.scenario.task_names)


def _publish_split(ros, publishers, trajectory, first: int, t0_ns: int) -> None:
    """Samples from ``first`` on, each as two messages (legs + torso, then arms + head) with the same stamp."""
    from sensor_msgs.msg import JointState

    from task_recognition.nodes.conversions import ns_to_stamp

    names = trajectory.joint_names
    parts = [[k for k, n in enumerate(names) if n.startswith(("leg", "torso"))],
             [k for k, n in enumerate(names) if not n.startswith(("leg", "torso"))]]
    for k in range(first, trajectory.n_samples):
        stamp = ns_to_stamp(t0_ns + int(round((trajectory.times_s[k] - trajectory.times_s[0]) * 1e9)))
        for publisher, part in zip(publishers, parts):
            msg = JointState()
            msg.header.stamp = stamp
            msg.name = [names[j] for j in part]
            msg.position = [float(trajectory.positions[k, j]) for j in part]
            publisher.publish(msg)
        ros.spin_for(0.004)  # about the stream's own 200 Hz, as a robot's drivers publish


def test_split_publishers_are_merged_and_a_stream_joined_mid_motion_is_refused(ros_env: dict, tmp_path: Path) -> None:
    """Motion 2a (after 0.5 s standing) published as legs+torso and arms+head messages by two publishers: the
    recognizer merges them and publishes the true set, with no refusal. Then motion 2b joined 0.3 s after its
    start (after a 2 s silence): a /diagnostics WARN says its start was missed, and no new result appears."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from task_recognition.nodes.qos import LATCHED_QOS, stream_qos

    first, truth_2a = _motion("2a", 2.0)
    second, _ = _motion("2b", 1.2)
    qos = stream_qos(2 * max(first.n_samples, second.n_samples))
    with listener(ros_env) as ros, nodes(start_node(RECOGNIZER, ros_env, tmp_path / "recognizer.log",
                                                    ros_args=["-p", "use_base_pose:=false"])):
        ros.subscribe(DiagnosticArray, "/recognizer/detected_tasks", LATCHED_QOS)
        ros.subscribe(String, "/recognizer/report", LATCHED_QOS)
        ros.subscribe(DiagnosticArray, "/diagnostics", qos)
        publishers = [ros.node.create_publisher(JointState, "/joint_states", qos) for _ in range(2)]
        log = tmp_path / "recognizer.log"
        assert ros.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers), 20.0), log.read_text()
        _publish_split(ros, publishers, first, 0, T0_NS)
        assert ros.spin_until(lambda: bool(ros.messages["/recognizer/detected_tasks"])
                              and bool(ros.messages["/recognizer/report"]), 30.0), log.read_text()[-2000:]
        result = ros.messages["/recognizer/detected_tasks"][-1]
        assert sorted(s.name for s in result.status) == truth_2a, log.read_text()[-2000:]
        assert result.header.stamp.sec > 0  # stamped with the motion's last sample, not 0
        # every sample accounted for: merged, or counted (a part retransmitted late). The report's counters are
        # those of the moment its motion ended, before the last rest samples came in (on a quiet machine the
        # analysis is done first): read the stream's own counters (/diagnostics, once a second) once they cover it
        def counters() -> dict:
            found = [status_values(s) for m in ros.messages["/diagnostics"] for s in m.status if "joint_states" in s.name]
            return {k: float(v) for k, v in found[-1].items()} if found else {}

        def complete() -> bool:
            c = counters()
            return bool(c) and c["samples"] + c["incomplete"] + c["lost"] >= first.n_samples - 1

        assert ros.spin_until(complete, 10.0), counters()
        stream = counters()
        assert stream["samples"] >= 0.95 * first.n_samples and stream["restarts"] == 0, stream
        assert json.loads(ros.messages["/recognizer/report"][-1].data)["stream"]["restarts"] == 0

        later_ns = T0_NS + int(round((first.times_s[-1] - first.times_s[0] + 2.0) * 1e9))
        _publish_split(ros, publishers, second, int(round(0.8 * 200)), later_ns)  # 0.5 s standing + 0.3 s moving

        def refused() -> list:
            return [s for m in ros.messages["/diagnostics"] for s in m.status
                    if s.name.endswith("motion refused") and "start was missed" in s.message]

        assert ros.spin_until(lambda: bool(refused()), 20.0), log.read_text()[-2000:]
        assert refused()[0].level == DiagnosticStatus.WARN
        assert float(status_values(refused()[0])["samples"]) > 0
        assert len(ros.messages["/recognizer/detected_tasks"]) == 1
