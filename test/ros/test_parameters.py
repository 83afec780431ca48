"""Parameters of the recognizer and replay nodes: defaults from config/<node>.yaml, overrides with -p and
--params-file, invalid values refused with one line (start-up) or a reason (ros2 param set); relative topic
names follow namespaces and remapping."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ros_testing import listener, nodes, start_node
from task_recognition.config import load_yaml
from task_recognition.nodes import recognizer, replay
from task_recognition.config import REPO_CONFIG_DIR
from task_recognition.nodes.parameters import load_defaults

RECOGNIZER = "task_recognition.nodes.recognizer"
SIM = "sot_sim.nodes.sot_sim_node"
NODE_SPECS = {"recognizer": recognizer.SPECS, "replay": replay.SPECS}


@pytest.mark.parametrize("node", sorted(NODE_SPECS))
def test_config_file_has_exactly_the_declared_parameters_with_their_types(node: str) -> None:
    """config/<node>.yaml is `/<node>: ros__parameters:` with one default per declared parameter (no
    undeclared leftovers), each of the declared type and within its declared range/choices."""
    doc = load_yaml(REPO_CONFIG_DIR / f"{node}.yaml")
    assert list(doc) == [f"/{node}"] and list(doc[f"/{node}"]) == ["ros__parameters"]
    specs = NODE_SPECS[node]
    assert set(doc[f"/{node}"]["ros__parameters"]) == {spec.name for spec in specs}
    defaults = load_defaults(node, specs)
    for spec in specs:
        assert spec.check(defaults[spec.name]) == "", spec.name
        assert spec.description


def _get_parameters(ros, node: str, names: list[str]) -> dict:
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    response = ros.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names))
    assert response is not None, f"{node}/get_parameters did not answer"
    return dict(zip(names, (parameter_value_to_python(v) for v in response.values)))


def test_params_file_and_p_override_the_defaults_and_ros2_param_set_is_validated(
        ros_env: dict, tmp_path: Path) -> None:
    """--params-file sets method and speed_threshold, a later -p beats the file for settle_time_s, untouched
    parameters keep their YAML default; at run time a bad method or an out-of-range threshold is refused with
    a reason and a good value is accepted."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    params = tmp_path / "params.yaml"
    params.write_text("/recognizer:\n  ros__parameters:\n    method: paper\n    speed_threshold: 0.2\n"
                      "    settle_time_s: 2.0\n")
    process = start_node(RECOGNIZER, ros_env, tmp_path / "recognizer.log",
                         ros_args=["--params-file", str(params), "-p", "settle_time_s:=0.7"])
    defaults = load_defaults("recognizer", recognizer.SPECS)
    with listener(ros_env) as ros, nodes(process):
        values = _get_parameters(ros, "/recognizer", ["method", "speed_threshold", "settle_time_s", "max_buffer_samples"])
        assert values == {"method": "paper", "speed_threshold": 0.2, "settle_time_s": 0.7,
                          "max_buffer_samples": defaults["max_buffer_samples"]}

        def set_parameter(name: str, value: ParameterValue):
            request = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
            return ros.call(SetParameters, "/recognizer/set_parameters", request).results[0]

        bad_method = set_parameter("method", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="fast"))
        assert not bad_method.successful and "paper|robust" in bad_method.reason
        bad_range = set_parameter("speed_threshold", ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                    double_value=-1.0))
        assert not bad_range.successful and bad_range.reason
        read_only = set_parameter("pool_file", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="x"))
        assert not read_only.successful
        good = set_parameter("method", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="robust"))
        assert good.successful
        assert _get_parameters(ros, "/recognizer", ["method"]) == {"method": "robust"}
        assert process.poll() is None


@pytest.mark.parametrize(("how", "needle"), [
    (["-p", "method:=fast"], "paper|robust"),
    (["-p", "speed_threshold:=-1.0"], "speed_threshold"),
    (["-p", "epsilon:=abc"], "epsilon"),
    (["--params-file", "BAD_FILE"], "max_buffer_samples"),
    (["-p", "pool_file:=/nonexistent/pool.yaml"], "/nonexistent/pool.yaml"),
])
def test_invalid_start_up_value_is_one_line_error_and_exit_code_2(how: list[str], needle: str, ros_env: dict,
                                                                   tmp_path: Path) -> None:
    """A bad value from -p or --params-file stops the node at start-up with one line naming the parameter
    (or file) and exit code 2, never a traceback."""
    bad_file = tmp_path / "bad.yaml"
    bad_file.write_text("/recognizer:\n  ros__parameters:\n    max_buffer_samples: 2\n")
    how = [str(bad_file) if arg == "BAD_FILE" else arg for arg in how]
    result = subprocess.run([sys.executable, "-m", RECOGNIZER, "--ros-args", *how], env=ros_env,
                            capture_output=True, text=True, timeout=60)
    errors = [line for line in result.stderr.splitlines() if "error" in line]
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and len(errors) == 1, result.stderr
    assert errors[0].startswith("recognizer: error: ") and needle in errors[0], result.stderr


def test_help_lists_every_parameter_with_its_description_and_range() -> None:
    """`recognizer --help` prints each parameter, its YAML default and its constraint, without starting ROS."""
    result = subprocess.run([sys.executable, "-m", RECOGNIZER, "--help"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    for spec in recognizer.SPECS:
        assert f"  {spec.name} (" in result.stdout
    assert "one of paper|robust" in result.stdout and "in [1e-06, 100]" in result.stdout


def test_namespace_and_remapping_move_every_topic_of_the_recognizer(ros_env: dict, tmp_path: Path) -> None:
    """sot_sim in namespace /robot1 publishes /robot1/joint_states; a recognizer in the same namespace
    publishes on /robot1/recognizer/detected_tasks, and one renamed `other` in the root namespace with its
    inputs remapped to /robot1/... publishes on /other/detected_tasks: both find the motion's task set."""
    from diagnostic_msgs.msg import DiagnosticArray

    from task_recognition.nodes.qos import LATCHED_QOS

    in_namespace = start_node(RECOGNIZER, ros_env, tmp_path / "ns.log", ros_args=["-r", "__ns:=/robot1"])
    remapped = start_node(RECOGNIZER, ros_env, tmp_path / "remap.log",
                          ros_args=["-r", "__node:=other", "-r", "joint_states:=/robot1/joint_states",
                                    "-r", "base_pose:=/robot1/base_pose"])
    with listener(ros_env) as ros, nodes(in_namespace, remapped):
        ros.subscribe(DiagnosticArray, "/robot1/recognizer/detected_tasks", LATCHED_QOS)
        ros.subscribe(DiagnosticArray, "/other/detected_tasks", LATCHED_QOS)
        ros.subscribe(DiagnosticArray, "/recognizer/detected_tasks", LATCHED_QOS)
        sim = start_node(SIM, ros_env, tmp_path / "sim.log",
                         ros_args=["-r", "__ns:=/robot1", "-p", "scenario:=2a", "-p", "real_time:=false",
                                   "-p", "min_subscribers:=2"])
        with nodes(sim):
            arrived = ros.spin_until(lambda: ros.messages["/robot1/recognizer/detected_tasks"] and
                                     ros.messages["/other/detected_tasks"], 28.0)
        logs = "\n".join(p.read_text()[-800:] for p in tmp_path.glob("*.log"))
        assert arrived, logs
        for topic in ("/robot1/recognizer/detected_tasks", "/other/detected_tasks"):
            assert sorted(s.name for s in ros.messages[topic][-1].status) == ["com", "right_grab", "two_feet"], logs
        assert ros.messages["/recognizer/detected_tasks"] == []
