"""What every node of the project shares: QoS profiles, parameter declaration, message conversions, main().

* QoS: :data:`STREAM_QOS` for sample streams (``joint_states``, ``base_pose``, ``mocap/bodies``): reliable with
  a deep history so a short stall of the subscriber loses nothing; :data:`LATCHED_QOS` for results and ground
  truth (reliable + transient_local, depth 1): a late subscriber still gets the last message.
* Parameters: a node lists its parameters once as :class:`ParamSpec` (name, type, description, range or
  choices); the default values come from ``config/<node>.yaml`` (``/<node>: ros__parameters:``), installed to
  ``share/task_recognition/config``. :func:`declare_parameters` declares them with descriptors (so ranges are
  enforced by rclpy and shown by ``ros2 param describe``) and rejects bad choices in an on-set callback, both
  at start-up (``-p``, ``--params-file``) and later (``ros2 param set``).
* :func:`run_node` is the ``main()`` of a node: ``--help`` prints the parameter table without starting ROS; a
  bad parameter or any project error at start-up is one line on stderr and exit code 2, never a traceback.
* Conversions between messages and core types (no numerics beyond unpacking fields).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..bag import WORLD_FRAME, pose_to_xyzquat  # noqa: F401 - re-exported: geometry_msgs/Pose → [x, y, z, qx, qy, qz, qw]
from ..config import config_file, load_yaml, resolve_config_path  # noqa: F401 - re-exported for the nodes
from ..errors import ConfigError, TaskRecognitionError
from ..results import RecognitionResult

# ----------------------------------------------------------------------------------------------------- QoS
def _qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    stream = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return stream, latched


STREAM_QOS, LATCHED_QOS = _qos()


# ---------------------------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: its type is the type of the default in ``config/<node>.yaml``.

    Attributes:
        name: parameter name.
        kind: python type of the value: ``float``, ``int``, ``bool``, ``str`` or ``list`` (of strings).
        description: what it does, with its unit.
        low, high: inclusive range for numbers (None: unbounded on that side).
        choices: allowed values for strings.
        read_only: takes effect at start-up only (``ros2 param set`` refuses it).
    """

    name: str
    kind: type
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def constraint_text(self) -> str:
        if self.choices:
            return "one of " + "|".join(self.choices)
        if self.low is not None or self.high is not None:
            low = "-inf" if self.low is None else f"{self.low:g}"
            high = "inf" if self.high is None else f"{self.high:g}"
            return f"in [{low}, {high}]"
        return ""

    def check(self, value: Any) -> str:
        """Why ``value`` is not allowed ("" if it is)."""
        if self.choices and value not in self.choices:
            return f"{self.name}={value!r} is not {self.constraint_text()}"
        if self.kind in (int, float) and not isinstance(value, bool):
            if self.kind is float and not np.isfinite(value):
                return f"{self.name}={value!r} is not a finite number"
            if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
                return f"{self.name}={value!r} is not {self.constraint_text()}"
        return ""


def load_defaults(node_name: str, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Default values of ``node_name``'s parameters from ``config/<node_name>.yaml`` (``/<node>: ros__parameters``).

    Every spec must have a default there, of its type: the YAML file is the one place defaults live.
    """
    path = config_file(f"{node_name}.yaml")
    doc = load_yaml(path)
    section = doc.get(f"/{node_name}", doc.get(node_name, doc.get("/**")))
    if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
        msg = f"{path}: expected '/{node_name}: ros__parameters: {{...}}'"
        raise ConfigError(msg)
    values = section["ros__parameters"]
    defaults: dict[str, Any] = {}
    for spec in specs:
        if spec.name not in values:
            msg = f"{path}: /{node_name} has no default for parameter {spec.name!r}"
            raise ConfigError(msg)
        value = values[spec.name]
        if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if spec.kind is list:
            ok = isinstance(value, list) and all(isinstance(v, str) for v in value)
        else:
            ok = isinstance(value, spec.kind) and not (spec.kind is int and isinstance(value, bool))
        if not ok:
            msg = f"{path}: /{node_name} parameter {spec.name!r} must be a {spec.kind.__name__}, got {value!r}"
            raise ConfigError(msg)
        defaults[spec.name] = value
    return defaults


def _descriptor(spec: ParamSpec):
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    text = spec.description + (f" ({spec.constraint_text()})" if spec.constraint_text() else "")
    descriptor = ParameterDescriptor(name=spec.name, description=text, read_only=spec.read_only)
    if spec.kind is float and (spec.low is not None or spec.high is not None):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(-sys.float_info.max if spec.low is None else spec.low),
            to_value=float(sys.float_info.max if spec.high is None else spec.high), step=0.0)]
    elif spec.kind is int and (spec.low is not None or spec.high is not None):
        descriptor.integer_range = [IntegerRange(
            from_value=int(-(2**63) if spec.low is None else spec.low),
            to_value=int(2**63 - 1 if spec.high is None else spec.high), step=0)]
    if spec.choices:
        descriptor.additional_constraints = spec.constraint_text()
    return descriptor


def declare_parameters(node, specs: Sequence[ParamSpec], config_name: str | None = None) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` with their YAML defaults and descriptors; returns the effective values.

    ``config_name`` is the node's default name, which names ``config/<config_name>.yaml`` (default: the node's
    current name; pass it so that a node renamed with ``-r __node:=other`` still finds its defaults).

    Values set by ``-p``/``--params-file`` override the defaults; a value out of range, of the wrong type or
    not among the choices raises :class:`ConfigError` with one line naming the parameter.
    """
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.exceptions import ParameterException

    by_name = {spec.name: spec for spec in specs}

    def on_set(params) -> SetParametersResult:
        for param in params:
            spec = by_name.get(param.name)
            reason = spec.check(param.value) if spec is not None else ""
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    defaults = load_defaults(config_name or node.get_name(), specs)
    values: dict[str, Any] = {}
    for spec in specs:
        default = defaults[spec.name]
        try:
            if spec.kind is list:
                from rclpy.parameter import Parameter

                # an empty list has no type of its own: declare it as a string array explicitly
                value = node.declare_parameter(spec.name, default if default else Parameter.Type.STRING_ARRAY,
                                               _descriptor(spec))
                values[spec.name] = list(value.value or [])
            else:
                values[spec.name] = node.declare_parameter(spec.name, default, _descriptor(spec)).value
        except ParameterException as err:
            msg = f"invalid parameter {spec.name!r} of node {node.get_fully_qualified_name()}: {_one_line(err)}"
            raise ConfigError(msg) from err
    return values


def _one_line(err: Exception) -> str:
    return " ".join(str(err).split())


def help_text(summary: str, node_name: str, specs: Sequence[ParamSpec], usage: str = "") -> str:
    """``--help`` of a node: usage, then every parameter with its default (from the YAML) and constraint."""
    try:
        defaults: dict[str, Any] = load_defaults(node_name, specs)
    except TaskRecognitionError:
        defaults = {}
    lines = [usage or f"usage: {node_name} [--ros-args -p NAME:=VALUE ... | --params-file FILE]", "", summary, "",
             f"parameters (defaults from {config_file(node_name + '.yaml')}):"]
    for spec in specs:
        default = json.dumps(defaults.get(spec.name)) if spec.name in defaults else "?"
        constraint = f"; {spec.constraint_text()}" if spec.constraint_text() else ""
        lines.append(f"  {spec.name} ({spec.kind.__name__}, default {default}{constraint})")
        lines.append(f"      {spec.description}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------- main
def split_ros_args(args: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the node's own arguments, the ``--ros-args ... [--]`` sections) of ``args`` (without ``argv[0]``).

    Only the ROS sections are given to rcl: an own option such as ``--remap /a:=/b`` would otherwise be taken
    by rcl for a (deprecated) bare remapping rule.
    """
    own: list[str] = []
    ros: list[str] = []
    in_ros = False
    for arg in args:
        if arg == "--ros-args":
            in_ros = True
            ros.append(arg)
        elif in_ros and arg == "--":
            in_ros = False
            ros.append(arg)
        elif in_ros:
            ros.append(arg)
        else:
            own.append(arg)
    return own, ros


def run_node(name: str, make_node: Callable[[list[str]], Any], argv: list[str] | None = None,
             help_message: str | None = None, multithreaded: bool = False) -> int:
    """Standard ``main()``: init, build the node, spin until Ctrl-C/SIGTERM or the node's own end, shut down.

    ``make_node(args)`` receives the non-ROS arguments (:func:`split_ros_args`). ``--help`` (before ``--ros-args``) prints
    ``help_message`` and returns 0 without touching ROS. Project errors and invalid parameters at start-up
    are printed as ``<name>: error: ...`` (one line), exit code 2. A node may end itself by setting
    ``node.done = True`` and ``node.exit_code``.
    """
    argv = list(sys.argv if argv is None else argv)
    user_args, ros_args = split_ros_args(argv[1:])
    if help_message is not None and any(a in ("-h", "--help") for a in user_args):
        print(help_message)
        return 0

    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

    try:
        rclpy.init(args=[argv[0], *ros_args])
    except Exception as err:  # rcl argument parsing errors (e.g. a missing --params-file) are RCLError
        print(f"{name}: error: {_one_line(err)}", file=sys.stderr)
        return 2
    node = None
    try:
        try:
            node = make_node(user_args)
        except TaskRecognitionError as err:
            print(f"{name}: error: {err}", file=sys.stderr)
            return 2
        executor = MultiThreadedExecutor(num_threads=4) if multithreaded else SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not getattr(node, "done", False):
            executor.spin_once(timeout_sec=0.1)
        return int(getattr(node, "exit_code", 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except TaskRecognitionError as err:
        print(f"{name}: error: {err}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()


# ----------------------------------------------------------------------------------------------- messages
def stamp_to_s(stamp) -> float:
    """``builtin_interfaces/Time`` to seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def joint_state_sample(msg) -> tuple[float, list[str], np.ndarray]:
    """``sensor_msgs/JointState`` → (stamp [s], joint names, positions (n,) [rad])."""
    return stamp_to_s(msg.header.stamp), list(msg.name), np.asarray(msg.position, dtype=float)


def _number(value: float | None) -> str:
    return "null" if value is None else repr(float(value))


def result_to_diagnostics(result: RecognitionResult, stamp, hardware_id: str):
    """A :class:`RecognitionResult` as ``diagnostic_msgs/DiagnosticArray``: one status per detected task.

    Status name = task name; key/values ``order``, ``score``, ``gain`` (``null`` for a hold task), ``hold``,
    ``target`` (JSON list) and ``subsumes`` (comma-separated).
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    array = DiagnosticArray()
    array.header.stamp = stamp
    for task in result.tasks:
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=task.name, hardware_id=hardware_id,
                                  message=f"detected #{task.order}" + (" (hold)" if task.hold else ""))
        status.values = [
            KeyValue(key="order", value=str(task.order)),
            KeyValue(key="score", value=_number(task.score)),
            KeyValue(key="gain", value=_number(task.gain)),
            KeyValue(key="hold", value="true" if task.hold else "false"),
            KeyValue(key="target", value=json.dumps([float(v) for v in task.target])),
            KeyValue(key="subsumes", value=",".join(task.subsumes)),
        ]
        array.status.append(status)
    return array


def diagnostics_to_names(msg) -> list[str]:
    """Detected task names of a ``~/detected_tasks`` message, in detection order."""
    def order(status) -> int:
        values = {kv.key: kv.value for kv in status.values}
        return int(values.get("order", "0") or 0)

    return [status.name for status in sorted(msg.status, key=order)]


def ground_truth_names(text: str) -> tuple[str, list[str]]:
    """(scenario id, task names) of a ``ground_truth`` JSON string; ("", []) if it cannot be read."""
    try:
        doc = json.loads(text)
        return str(doc.get("scenario", "")), [str(task["name"]) for task in doc.get("tasks", [])]
    except (ValueError, TypeError, KeyError, AttributeError):
        return "", []


# ------------------------------------------------------------------------------- outgoing messages
def joint_state_msg(stamp, names: list[str], positions, velocities):
    """``sensor_msgs/JointState`` of one sample."""
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names)
    msg.position = [float(x) for x in positions]
    msg.velocity = [float(x) for x in velocities]
    return msg


def pose_stamped_msg(stamp, xyzquat, frame_id: str = WORLD_FRAME):
    """``geometry_msgs/PoseStamped`` from ``[x, y, z, qx, qy, qz, qw]``."""
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = (float(v) for v in xyzquat)
    return msg


def pose_array_msg(stamp, poses: np.ndarray, frame_id: str):
    """``geometry_msgs/PoseArray`` from poses (B, 7) ``[x, y, z, qx, qy, qz, qw]`` (NaN rows kept)."""
    from geometry_msgs.msg import Pose, PoseArray

    msg = PoseArray()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    for row in poses:
        pose = Pose()
        p, o = pose.position, pose.orientation
        p.x, p.y, p.z, o.x, o.y, o.z, o.w = (float(v) for v in row)
        msg.poses.append(pose)
    return msg
