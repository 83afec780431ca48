"""``recognizer`` node: cuts the live joint stream into motions and runs reverse control on each.

Subscribes ``joint_states`` (``sensor_msgs/JointState``, possibly split over several publishers) and, with
``use_base_pose``, ``base_pose`` (``geometry_msgs/PoseStamped``). The stream handling — merging, reordering,
gaps, restarts, timeouts, refusals — is :class:`task_recognition.stream.StreamSession` (core, tested without
ROS); this node only converts messages and publishes. When a motion ends it is analysed by
:func:`task_recognition.reverse_control.recognize` (Alg. 1) if ``auto_analyze``; the service ``~/analyze``
(``std_srvs/Trigger``) analyses the last motion, or the whole buffer if none, on demand.

Outputs (results reliable + transient_local):

* ``~/detected_tasks`` (``diagnostic_msgs/DiagnosticArray``): one status per detected task, header stamp = the
  motion's last sample; level WARN when the result is flagged (not explained by the pool, or warnings);
* ``~/report`` (``std_msgs/String``): the JSON report of ``task-recognition analyze --json`` plus the segment
  and the stream's counters;
* ``~/segments`` (``diagnostic_msgs/DiagnosticArray``, reliable, depth :data:`SEGMENT_QUEUE_DEPTH`): one
  message per constant stack, in time order, as each analysis finds them (a motion without stack switches is one
  stack): a first status ``segment`` (values ``index``, ``count``, ``start_s``, ``end_s`` in seconds from the
  motion's first sample, ``start_stamp_s``, ``end_stamp_s``, ``explained``, ``at_rest``), then one status per task
  of that stack as on ``~/detected_tasks`` (none for a stretch at rest: a robot at rest before, between or after
  its stacks is a segment of its own); header stamp = the stack's last sample. A stack is known once the motion that
  contains it has ended and been analysed (the switches are found on the whole motion), not before;
* ``~/markers`` (``visualization_msgs/MarkerArray``, frame ``markers_frame``): the detected targets drawn at
  the motion's last sample (:mod:`task_recognition.nodes.markers`), replacing the previous result's;
* ``/diagnostics`` (``DiagnosticArray``): WARN for each refused motion (too short, start missed, joints the
  pool needs missing) and for each flagged result, OK "robot at rest" for a result at rest (no joint moved beyond
  its noise floor: no task, and nothing left unexplained); once a second the stream's counters (samples received,
  lost, late, incomplete), WARN while samples go missing.

JointStates are taken serialized (``raw``) and read by :class:`~task_recognition.joint_state_cdr.JointStateReader`
(rclpy's own deserialisation for what it does not read): an rclpy message object per sample cost more than the
whole stream handling at 1 kHz. Callbacks run on one executor thread (rclpy's EventsExecutor); analyses run in
``analysis_processes`` worker processes (:class:`task_recognition.analysis_worker.AnalysisProcesses`), so samples
keep being read, at 1 kHz, during an analysis, and a motion the pool does not explain (seconds of analysis) does
not hold back the next motion's result. With more than one, results are published as their analyses end: a
result may come before that of an earlier motion (each is stamped with its motion's last sample). A motion's
analysis starts when its end is foreseen, before the reorder window lets its last samples through (results equal).
"""

from __future__ import annotations

import json
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ..config import resolve_config_path
from ..errors import ConfigError, TaskRecognitionError
from ..joint_state_cdr import JointStateReader
from ..messages import pose_to_xyzquat, stamp_to_ns
from ..pool import load_pool
from .. import analysis_worker
from ..reverse_control import RecognitionOptions
from ..results import AT_REST_NOTE, Method, RecognitionResult
from ..segmentation import SegmentationParams
from ..stream import MotionForeseen, MotionReady, MotionRefused, Notice, StreamParams, StreamSession
from .conversions import (OK, WARN, joint_state_fields, no_task, ns_to_stamp, result_caveat, result_flagged,
                          result_to_diagnostics, segment_arrays, status_array)
from .keyed_log import KeyedLog
from .markers import result_marker_array
from .parameters import ParamSpec, declare_parameters, help_text
from .qos import DURABILITIES, LATCHED_QOS, incompatible_qos_warning, stream_qos
from .runner import run_node

NODE_NAME = "recognizer"
SUMMARY = ("Recognises the tasks of each motion on `joint_states` by reverse control (Hak et al. 2012) and "
           "publishes them on ~/detected_tasks and ~/report; service ~/analyze analyses on demand.")
LOG_THROTTLE_S = 5.0  # a repeated warning of one kind is logged at most this often
POLL_PERIOD_S = 0.05  # stream session timer (timeouts, held samples)
STATS_PERIOD_S = 1.0  # stream counters on /diagnostics
SEGMENT_QUEUE_DEPTH = 100  # ~/segments messages kept for a slow subscriber
WORKER_READY = "analysis processes ready"  # logged once every analysis process has loaded the pool

SPECS = [
    ParamSpec("pool_file", str, "task pool YAML; a relative path is looked up in the current directory, then in "
              "share/task_recognition/config", read_only=True),
    ParamSpec("method", str, "task selection: 'paper' = Alg. 1 as published, 'robust' = this project's variant",
              choices=("paper", "robust")),
    ParamSpec("epsilon", float, "stop threshold ε of Alg. 1 on the residual motion ∫‖P q̇‖² dt; <= 0: automatic "
              "(from the estimated noise floor)"),
    ParamSpec("skip_ms", float, "start of each motion left out of the analysis [ms] (paper: 100 ms on the robot)",
              low=0.0, high=10000.0),
    ParamSpec("speed_threshold", float, "joint speed above which the robot is moving [rad/s]", low=1e-6, high=100.0),
    ParamSpec("settle_time_s", float, "a motion ends when the speed stayed below the threshold this long [s]",
              low=0.01, high=60.0),
    ParamSpec("speed_window_s", float, "window of the least-squares joint speed estimate [s]", low=0.005, high=5.0),
    ParamSpec("pre_roll_s", float, "samples looked at before the speed trigger, beyond the speed window, for the "
              "motion's onset [s]", low=0.0, high=5.0),
    ParamSpec("stream_timeout_s", float, "a motion in progress ends after this long without samples: a gap in the "
              "stamps, or no message (a stall of this process does not count) [s]", low=0.05, high=600.0),
    ParamSpec("reorder_window_s", float, "samples are held this long (stamps) to put late ones back in order [s]",
              low=0.0, high=1.0),
    ParamSpec("merge_tolerance_s", float, "JointState parts whose stamps differ by at most this are one sample "
              "(split publishers) [s]", low=0.0, high=0.1),
    ParamSpec("merge_wait_s", float, "a sample lacking a part is held up to this long (stamps) for it, holding the "
              "later ones back (a publisher that lags) [s]", low=0.0, high=5.0),
    ParamSpec("queue_depth", int, "joint_states messages the middleware keeps while this node is busy",
              low=10, high=1_000_000, read_only=True),
    ParamSpec("input_durability", str, "durability requested of joint_states and base_pose: volatile for a robot; "
              "transient_local behind a relay (mocap_ik), which then delivers what it sent before matching this node "
              "(incompatible with a volatile publisher: nothing arrives, logged)", choices=tuple(DURABILITIES),
              read_only=True),
    ParamSpec("max_buffer_samples", int, "capacity of the sample buffer; the oldest samples are dropped beyond it",
              low=10, high=10_000_000),
    ParamSpec("min_motion_samples", int, "motions with fewer samples are refused", low=3, high=10_000_000),
    ParamSpec("max_analysis_rate_hz", float, "a motion sampled faster is analysed on every k-th sample, at most this "
              "rate [Hz] (0: all samples; decimating exact simulated data changes its results)", low=0.0,
              high=100_000.0),
    ParamSpec("analysis_processes", int, "analyses that may run at once, each in a process of its own (a long "
              "analysis, of a motion the pool does not explain, then does not hold back the next)", low=1, high=16,
              read_only=True),
    ParamSpec("max_pending_analyses", int, "motions waiting for the analysis process at most; beyond, a motion is "
              "refused (logged, /diagnostics WARN)", low=1, high=1000),
    ParamSpec("auto_analyze", bool, "analyse every motion when it ends (else only on ~/analyze)"),
    ParamSpec("use_base_pose", bool, "use the base placement on `base_pose` (else it is reconstructed from the "
              "support foot)", read_only=True),
    ParamSpec("markers_frame", str, "frame_id of the ~/markers drawing of the detected targets (the world frame of "
              "the joint states' base pose)"),
]
SEGMENTATION_KEYS = ("speed_threshold", "settle_time_s", "speed_window_s", "pre_roll_s", "max_buffer_samples",
                     "min_motion_samples")
STREAM_KEYS = ("stream_timeout_s", "reorder_window_s", "merge_tolerance_s", "merge_wait_s")


def segmentation_params(values: dict[str, Any]) -> SegmentationParams:
    params = SegmentationParams(**{key: values[key] for key in SEGMENTATION_KEYS})
    params.validate(where="recognizer parameters")
    return params


def stream_params(values: dict[str, Any]) -> StreamParams:
    params = StreamParams(**{key: values[key] for key in STREAM_KEYS})
    params.validate(where="recognizer parameters")
    return params


class RecognizerNode(Node):
    """Thin adapter: messages → :class:`StreamSession` → ``recognize`` → messages (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.values = declare_parameters(self, SPECS, config_name=NODE_NAME)
        self.pool_path = pool_path = resolve_config_path(self.values["pool_file"])
        self.pool = load_pool(pool_path)
        self.get_logger().info(f"task pool {pool_path}: {', '.join(self.pool.names)}")
        self.source = self.resolve_topic_name("joint_states")
        self.session = self._new_session()
        self._reader = JointStateReader()
        count = self.values["analysis_processes"]  # processes: an analysis never stalls the intake
        self._workers = analysis_worker.AnalysisProcesses(  # logged once every process has loaded the pool
            pool_path, count, lambda pids: self.get_logger().info(f"{WORKER_READY} (pid {', '.join(map(str, pids))})"))
        self._publisher = ThreadPoolExecutor(max_workers=count, thread_name_prefix="results")  # wait for the workers
        self._publishing = threading.Lock()  # one result's outputs at a time, and its analysis number
        self._log = KeyedLog(self.get_logger(), LOG_THROTTLE_S)
        self._pending: list[Future] = []
        self.backlog_refused = self._reported_missing = self.analyses = 0

        durability = self.values["input_durability"]
        qos = stream_qos(self.values["queue_depth"], durability)
        if self.values["use_base_pose"]:  # first: sources wait for joint_states subscribers, then publish both
            self.create_subscription(PoseStamped, "base_pose", self._on_base_pose, qos,
                                     event_callbacks=incompatible_qos_warning(self, "base_pose", durability))
        # raw: the serialized message, read by JointStateReader (an rclpy message object costs more than the intake)
        self.create_subscription(JointState, "joint_states", self._on_joint_state, qos, raw=True,
                                 event_callbacks=incompatible_qos_warning(self, "joint_states", durability))
        self.detected_pub = self.create_publisher(DiagnosticArray, "~/detected_tasks", LATCHED_QOS)
        self.report_pub = self.create_publisher(String, "~/report", LATCHED_QOS)
        self.segments_pub = self.create_publisher(DiagnosticArray, "~/segments", SEGMENT_QUEUE_DEPTH)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.markers_pub = self.create_publisher(MarkerArray, "~/markers", LATCHED_QOS)
        self.create_service(Trigger, "~/analyze", self._on_analyze)
        self.create_timer(POLL_PERIOD_S, self._on_poll)
        self.create_timer(STATS_PERIOD_S, self._report_stream)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.get_logger().info(f"listening on {self.source}; results on {self.detected_pub.topic_name} and "
                               f"{self.report_pub.topic_name}; method {self.values['method']}")

    def _new_session(self) -> StreamSession:
        return StreamSession(stream_params(self.values), segmentation_params(self.values), source=self.source,
                             required_joints=self.pool.robot.controlled_joints,
                             use_base_pose=self.values["use_base_pose"], foresee=True)

    def _on_parameters_set(self, params) -> None:
        """Apply accepted changes: analysis options at the next analysis, stream and segmentation at once."""
        self.values.update((param.name, param.value) for param in params)
        if any(param.name in SEGMENTATION_KEYS + STREAM_KEYS for param in params):
            try:
                self.session = self._new_session()
            except ConfigError as err:
                self.get_logger().error(str(err))
                return
            self.get_logger().info("stream parameters changed: buffer restarted")

    # ------------------------------------------------------------------------------------------ stream
    def _on_joint_state(self, raw: bytes) -> None:
        try:
            stamp_ns, names, positions = joint_state_fields(raw, self._reader)
        except Exception as err:  # noqa: BLE001 - a node logs and keeps running
            self.session.reject_message(f"cannot deserialize ({type(err).__name__}: {err})")
            self._handle(self.session.take_events())
            return
        self.session.joint_state(stamp_ns, names, positions, time.time())
        self._handle(self.session.take_events())

    def _on_base_pose(self, msg: PoseStamped) -> None:
        self.session.base_pose(stamp_to_ns(msg.header.stamp), pose_to_xyzquat(msg.pose), time.time())
        self._handle(self.session.take_events())

    def _on_poll(self) -> None:
        self.session.poll(time.time())
        self._handle(self.session.take_events())

    def _handle(self, events: list) -> None:
        for event in events:
            if isinstance(event, MotionReady):
                self._log("info", "segment", f"motion segmented: {event.describe()}")
                if self.values["auto_analyze"]:
                    self._submit(event)
            elif isinstance(event, MotionRefused):
                self._log("warn", "", event.reason)
                self._diagnose(WARN, "motion refused", event.reason,
                               {"start_s": event.start_s, "end_s": event.end_s, "samples": event.samples})
            elif isinstance(event, Notice):
                self._log(event.level, event.key, event.text)
            elif isinstance(event, MotionForeseen) and self.values["auto_analyze"] and not self._backlogged():
                self._workers.foresee(event.trajectory, *self._analysis_options())  # its end still held: start now

    # -------------------------------------------------------------------------------------------- analysis
    def _backlogged(self) -> bool:
        """Whether ``max_pending_analyses`` motions wait for the analysis: the next one is refused, none foreseen."""
        self._pending = [f for f in self._pending if not f.done()]
        return len(self._pending) >= self.values["max_pending_analyses"]

    def _submit(self, motion: MotionReady) -> None:
        """Queue ``motion`` for analysis, unless the analysis process is that far behind (bounded backlog)."""
        if self._backlogged():
            segment = motion.segment
            reason = (f"motion {segment.start_s:.3f}-{segment.end_s:.3f} s not analysed: {len(self._pending)} motions "
                      f"already wait for the analysis (max_pending_analyses={self.values['max_pending_analyses']})")
            self._log("warn", "backlog", reason)
            self._diagnose(WARN, "motion refused", reason, {"start_s": segment.start_s, "end_s": segment.end_s})
            self.backlog_refused += 1
            return
        self._pending.append(self._publisher.submit(self.analyze, motion))

    def analyze(self, motion: MotionReady) -> tuple[bool, str]:
        """Run reverse control on ``motion`` and publish; (success, message) for the service."""
        segment = motion.segment
        try:
            result, elapsed, step = self._workers.run(segment.trajectory, *self._analysis_options())
        except TaskRecognitionError as err:
            self.get_logger().error(f"analysis of {segment.start_s:.3f}-{segment.end_s:.3f} s failed: {err}")
            return False, f"analysis failed: {err}"
        except BrokenProcessPool:
            self.get_logger().error(f"analysis of {segment.start_s:.3f}-{segment.end_s:.3f} s failed: its analysis "
                                    "process died; a new one was started")
            return False, "analysis failed: the analysis process died"
        except Exception as err:  # noqa: BLE001 - a node logs and keeps running
            self.get_logger().error(f"analysis of {segment.start_s:.3f}-{segment.end_s:.3f} s failed: "
                                    f"{type(err).__name__}: {err}")
            return False, f"analysis failed: {type(err).__name__}: {err}"
        result.warnings.extend(motion.warnings)
        with self._publishing:
            self.analyses += 1
            self.publish_result(result, motion, elapsed, step)
        names = ", ".join(result.names) or f"({no_task(result)})"
        caveat = f" [{result_caveat(result)}]" if result_flagged(result) else ""
        self.get_logger().info(f"detected: {names} ({elapsed:.3f} s analysis){caveat}")
        return True, f"detected: {names} (motion {segment.start_s:.3f}-{segment.end_s:.3f} s, " \
                     f"{segment.n_samples} samples){caveat}"

    def _analysis_options(self) -> tuple[RecognitionOptions, float]:
        values = self.values
        options = RecognitionOptions(method=Method(values["method"]), skip_ms=values["skip_ms"],
                                     epsilon=values["epsilon"] if values["epsilon"] > 0 else None)
        return options, values["max_analysis_rate_hz"]

    def publish_result(self, result: RecognitionResult, motion: MotionReady, analysis_time_s: float,
                       step: int = 1) -> None:
        """Every output of one result (``step``: the analysis used every step-th sample); stamped with the motion's
        last sample."""
        stamp = ns_to_stamp(motion.end_ns) if motion.end_ns is not None else self.get_clock().now().to_msg()
        self.detected_pub.publish(result_to_diagnostics(result, stamp, self.get_fully_qualified_name()))
        report = result.to_dict()
        report.update(segment=motion.segment.describe(), node=self.get_fully_qualified_name(),
                      analysis_time_s=analysis_time_s, analysis=self.analyses, analysed_every=step,
                      stream=self.session.stats.as_dict())
        self.report_pub.publish(String(data=json.dumps(report)))
        for array in segment_arrays(result, float(motion.segment.trajectory.times_s[0]), self.get_fully_qualified_name(),
                                    motion.end_ns):
            self.segments_pub.publish(array)
        try:  # the detected targets drawn for RViz / Foxglove, replacing the previous result's
            self.markers_pub.publish(result_marker_array(result, self.pool, motion.segment.trajectory,
                                                         self.values["markers_frame"], stamp))
        except TaskRecognitionError as err:
            self.get_logger().error(f"markers of this result not published: {err}")
        if result_flagged(result):
            self._diagnose(WARN, "result", result_caveat(result), {"tasks": ",".join(result.names)}, stamp)
        elif result.at_rest:
            self._diagnose(OK, "result", AT_REST_NOTE, {"tasks": "", "at_rest": "true"}, stamp)

    def _on_analyze(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        target = self.session.analysis_target()
        if target is None:
            response.success, response.message = False, "no motion and no samples received yet"
        elif isinstance(target, MotionRefused):
            response.success, response.message = False, target.reason
        else:
            response.success, response.message = self._publisher.submit(self.analyze, target).result()
        return response

    # ------------------------------------------------------------------------------------------- reporting
    def _diagnose(self, level: bytes, what: str, message: str, values: dict[str, Any] | None = None,
                  stamp=None) -> None:
        self.diagnostics_pub.publish(status_array(stamp or self.get_clock().now().to_msg(), level,
                                                  f"{self.get_fully_qualified_name()}: {what}", message,
                                                  self.get_fully_qualified_name(), values))

    def _report_stream(self) -> None:
        stats = self.session.stats
        missing = stats.missing
        level = WARN if missing > self._reported_missing else OK
        message = f"{stats.samples} samples, {missing} missing" + (
            f" ({missing - self._reported_missing} in the last {STATS_PERIOD_S:g} s)" if level == WARN else "")
        self._reported_missing = missing
        self._diagnose(level, "joint_states", message, stats.as_dict())

    def close(self) -> None:
        self._publisher.shutdown(wait=False, cancel_futures=True)
        self._workers.shutdown()


def main(argv: list[str] | None = None) -> int:
    """``ros2 run task_recognition recognizer [--ros-args ...]``."""
    return run_node(NODE_NAME, lambda args: RecognizerNode(), argv, help_message=help_text(SUMMARY, NODE_NAME, SPECS),
                    executor="events")


if __name__ == "__main__":
    raise SystemExit(main())
