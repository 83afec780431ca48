"""``recognizer`` node: segments the live joint stream into motions and runs reverse control on each.

Subscribes ``joint_states`` (``sensor_msgs/JointState``) and, with ``use_base_pose``, ``base_pose``
(``geometry_msgs/PoseStamped``). Samples go into a bounded :class:`~task_recognition.segmentation.MotionSegmenter`;
when a motion ends (speed settled, or the stream stopped for ``stream_timeout_s``) it is analysed by
:func:`task_recognition.reverse_control.recognize` (Alg. 1) if ``auto_analyze``, and the service ``~/analyze``
(``std_srvs/Trigger``) analyses the last completed motion, or the whole buffer if none, on demand.

Each result is published on ``~/detected_tasks`` (``diagnostic_msgs/DiagnosticArray``, one status per detected
task) and ``~/report`` (``std_msgs/String``, the JSON report of ``task-recognition analyze --json`` plus the
segment), both reliable + transient_local. Analysis runs on a worker thread, off the subscription callback,
so samples keep being buffered during an analysis.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from ..errors import ConfigError, TaskRecognitionError
from ..segmentation import MotionSegmenter, Segment, SegmentationParams
from .common import (LATCHED_QOS, STREAM_QOS, ParamSpec, declare_parameters, help_text, joint_state_sample,
                     pose_to_xyzquat, resolve_config_path, result_to_diagnostics, run_node, stamp_to_s)

NODE_NAME = "recognizer"
SUMMARY = ("Recognises the tasks of each motion on `joint_states` by reverse control (Hak et al. 2012) and "
           "publishes them on ~/detected_tasks and ~/report; service ~/analyze analyses on demand.")

SPECS = [
    ParamSpec("pool_file", str, "task pool YAML; a relative path is looked up in share/task_recognition/config",
              read_only=True),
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
    ParamSpec("pre_roll_s", float, "samples kept before the speed trigger, beyond the speed window [s]",
              low=0.0, high=5.0),
    ParamSpec("stream_timeout_s", float, "a motion in progress ends when no sample arrived for this long "
              "(wall clock) [s]", low=0.05, high=600.0),
    ParamSpec("max_buffer_samples", int, "capacity of the sample buffer; the oldest samples are dropped beyond it",
              low=10, high=10_000_000),
    ParamSpec("min_motion_samples", int, "motions with fewer samples are ignored", low=3, high=10_000_000),
    ParamSpec("auto_analyze", bool, "analyse every motion when it ends (else only on ~/analyze)"),
    ParamSpec("use_base_pose", bool, "use the base placement on `base_pose` (else it is reconstructed from the "
              "support foot)", read_only=True),
]
SEGMENTATION_KEYS = ("speed_threshold", "settle_time_s", "speed_window_s", "pre_roll_s", "max_buffer_samples",
                     "min_motion_samples")


def segmentation_params(values: dict[str, Any]) -> SegmentationParams:
    params = SegmentationParams(**{key: values[key] for key in SEGMENTATION_KEYS})
    params.validate(where="recognizer parameters")
    return params


def _make_node_class():
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    from rclpy.node import Node

    class RecognizerNode(Node):
        """Thin adapter: messages → :class:`MotionSegmenter` → ``recognize`` → messages."""

        def __init__(self) -> None:
            super().__init__(NODE_NAME)
            self.values = declare_parameters(self, SPECS, config_name=NODE_NAME)
            self.segmentation = segmentation_params(self.values)

            from diagnostic_msgs.msg import DiagnosticArray
            from geometry_msgs.msg import PoseStamped
            from sensor_msgs.msg import JointState
            from std_msgs.msg import String
            from std_srvs.srv import Trigger

            from ..pool import load_pool
            from ..reverse_control import RecognitionOptions, recognize
            from ..results import Method

            self._recognize, self._options_cls, self._method_cls = recognize, RecognitionOptions, Method
            pool_path = resolve_config_path(self.values["pool_file"])
            self.pool = load_pool(pool_path)
            self.get_logger().info(f"task pool {pool_path}: {', '.join(self.pool.names)}")

            self._lock = threading.Lock()  # guards the segmenter and the last segment
            self._segmenter: MotionSegmenter | None = None
            self._early_base: deque[tuple[float, Any]] = deque(maxlen=1000)
            # segments waiting for their base poses (the base stream may lag the joint stream): (segmenter,
            # segment, wall-clock deadline)
            self._awaiting_base: list[tuple[MotionSegmenter, Segment, float]] = []
            self._last_segment: Segment | None = None
            self._last_sample_wall = 0.0
            self._warned_drop = False
            self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="analysis")
            self.analyses = 0

            streams = MutuallyExclusiveCallbackGroup()
            service_group = MutuallyExclusiveCallbackGroup()
            if self.values["use_base_pose"]:  # first: sources wait for joint_states subscribers, then publish both
                self.create_subscription(PoseStamped, "base_pose", self._on_base_pose, STREAM_QOS,
                                         callback_group=streams)
            self.create_subscription(JointState, "joint_states", self._on_joint_state, STREAM_QOS,
                                     callback_group=streams)
            self.detected_pub = self.create_publisher(DiagnosticArray, "~/detected_tasks", LATCHED_QOS)
            self.report_pub = self.create_publisher(String, "~/report", LATCHED_QOS)
            self._string_cls = String
            self.create_service(Trigger, "~/analyze", self._on_analyze, callback_group=service_group)
            self.create_timer(0.05, self._check_stream_timeout, callback_group=streams)
            self.add_post_set_parameters_callback(self._on_parameters_set)
            self.get_logger().info(
                f"listening on {self.resolve_topic_name('joint_states')}; results on "
                f"{self.detected_pub.topic_name} and {self.report_pub.topic_name}; method {self.values['method']}")

        # ------------------------------------------------------------------------------ parameters
        def _on_parameters_set(self, params) -> None:
            """Apply accepted changes: analysis options at the next analysis, segmentation at once."""
            for param in params:
                self.values[param.name] = param.value
            if any(param.name in SEGMENTATION_KEYS for param in params):
                try:
                    params_new = segmentation_params(self.values)
                except ConfigError as err:
                    self.get_logger().error(str(err))
                    return
                with self._lock:
                    self.segmentation = params_new
                    self._segmenter = None  # rebuilt with the new thresholds at the next sample
                self.get_logger().info("segmentation parameters changed: buffer restarted")

        # ---------------------------------------------------------------------------------- streams
        def _on_base_pose(self, msg) -> None:
            stamp_s = stamp_to_s(msg.header.stamp)
            with self._lock:
                if self._segmenter is not None:
                    self._segmenter.add_base_pose(stamp_s, pose_to_xyzquat(msg.pose))
                else:
                    self._early_base.append((stamp_s, pose_to_xyzquat(msg.pose)))

        def _on_joint_state(self, msg) -> None:
            stamp_s, names, positions = joint_state_sample(msg)
            if stamp_s == 0.0:  # unstamped source: use the arrival time
                stamp_s = self.get_clock().now().nanoseconds * 1e-9
            if positions.size != len(names):
                self.get_logger().warn(f"joint_states: {len(names)} names but {positions.size} positions: "
                                       "sample ignored", throttle_duration_sec=5.0)
                return
            segments: list[Segment] = []
            with self._lock:
                self._last_sample_wall = time.monotonic()
                seg = self._segmenter
                if seg is None or seg.joint_names != names:
                    if seg is not None:
                        segments += self._close(seg)
                        self.get_logger().info("joint names changed: buffer restarted")
                    seg = self._segmenter = MotionSegmenter(names, self.segmentation,
                                                            source=self.resolve_topic_name("joint_states"))
                    for early in self._early_base:  # base poses that came before the first joint sample
                        seg.add_base_pose(*early)
                    self._early_base.clear()
                if seg.n_buffered and stamp_s < seg.last_stamp_s:
                    segments += self._close(seg)  # time went back: the stream restarted (bag loop, new run)
                    seg.reset()
                    self.get_logger().info("joint_states stamps went back: stream restarted")
                result = seg.add(stamp_s, positions)
                if result.rejected:
                    self.get_logger().warn(f"joint_states sample ignored: {result.rejected}",
                                           throttle_duration_sec=5.0)
                if result.dropped and not self._warned_drop:
                    self._warned_drop = True
                    self.get_logger().warn(f"buffer full (max_buffer_samples={seg.params.max_buffer_samples}): "
                                           "dropping the oldest samples")
                if result.started:
                    self.get_logger().info(f"motion started at t={stamp_s:.3f} s")
                if result.discarded:
                    self.get_logger().info(f"motion of {result.discarded} samples ignored "
                                           f"(min_motion_samples={seg.params.min_motion_samples})")
                if result.segment is not None:
                    segments.append(result.segment)
            for segment in segments:
                self._on_segment(segment)

        def _close(self, seg: MotionSegmenter) -> list[Segment]:
            closed = seg.close().segment
            return [closed] if closed is not None else []

        def _check_stream_timeout(self) -> None:
            closed: list[Segment] = []
            ready: list[tuple[Segment, bool]] = []
            with self._lock:
                now = time.monotonic()
                for entry in list(self._awaiting_base):
                    seg, segment, deadline = entry
                    complete = seg.attach_base_poses(segment)
                    if complete or now >= deadline:
                        self._awaiting_base.remove(entry)
                        ready.append((segment, complete))
            for segment, complete in ready:
                self._deliver(segment, complete)
            with self._lock:
                seg = self._segmenter
                if seg is not None and seg.in_motion and \
                        time.monotonic() - self._last_sample_wall > self.values["stream_timeout_s"]:
                    closed = self._close(seg)
                    self.get_logger().info("joint_states stopped during a motion: motion ended")
            for segment in closed:
                self._on_segment(segment)

        def _on_segment(self, segment: Segment) -> None:
            """A motion ended: wait (up to stream_timeout_s) for its base poses if they lag, then deliver."""
            self.get_logger().info(
                f"motion segmented: {segment.end_s - segment.start_s:.3f} s from t={segment.start_s:.3f} s, "
                f"{segment.n_samples} samples ({segment.end_reason}{', truncated' if segment.truncated else ''})")
            with self._lock:
                seg = self._segmenter
                waiting = (self.values["use_base_pose"] and seg is not None and seg.has_base_poses
                           and not seg.attach_base_poses(segment))
                if waiting:
                    self._awaiting_base.append((seg, segment, time.monotonic() + self.values["stream_timeout_s"]))
            if not waiting:
                self._deliver(segment, segment.trajectory.base_poses is not None)

        def _deliver(self, segment: Segment, has_base: bool) -> None:
            with self._lock:
                self._last_segment = segment
                self._warned_drop = False
            if self.values["use_base_pose"] and not has_base:
                self.get_logger().warn("base_pose does not cover every sample of the motion: the base is "
                                       "reconstructed from the support foot")
            if self.values["auto_analyze"]:
                self._worker.submit(self._analyze, segment)

        # --------------------------------------------------------------------------------- analysis
        def _analyze(self, segment: Segment) -> tuple[bool, str]:
            """Run reverse control on ``segment`` and publish; (success, message) for the service."""
            try:
                options = self._options_cls(method=self._method_cls(self.values["method"]),
                                            epsilon=self.values["epsilon"] if self.values["epsilon"] > 0 else None,
                                            skip_ms=self.values["skip_ms"])
                started = time.perf_counter()
                result = self._recognize(segment.trajectory, self.pool, options)
                elapsed = time.perf_counter() - started
            except TaskRecognitionError as err:
                self.get_logger().error(f"analysis of {segment.start_s:.3f}-{segment.end_s:.3f} s failed: {err}")
                return False, f"analysis failed: {err}"
            except Exception as err:  # noqa: BLE001 - a node logs and keeps running
                self.get_logger().error(f"analysis of {segment.start_s:.3f}-{segment.end_s:.3f} s failed: "
                                        f"{type(err).__name__}: {err}")
                return False, f"analysis failed: {type(err).__name__}: {err}"
            self.analyses += 1
            stamp = self.get_clock().now().to_msg()
            self.detected_pub.publish(result_to_diagnostics(result, stamp, self.get_fully_qualified_name()))
            report = result.to_dict()
            report.update(segment=segment.describe(), node=self.get_fully_qualified_name(),
                          analysis_time_s=elapsed, analysis=self.analyses)
            self.report_pub.publish(self._string_cls(data=json.dumps(report)))
            names = ", ".join(result.names) or "(none)"
            self.get_logger().info(f"detected: {names} ({elapsed:.2f} s analysis)")
            return True, f"detected: {names} (motion {segment.start_s:.3f}-{segment.end_s:.3f} s, " \
                         f"{segment.n_samples} samples)"

        def _on_analyze(self, request, response):
            with self._lock:
                segment = self._last_segment
                if segment is None and self._segmenter is not None:
                    segment = self._segmenter.snapshot()
            if segment is None:
                response.success, response.message = False, "no motion and no samples received yet"
                return response
            future: Future = self._worker.submit(self._analyze, segment)
            response.success, response.message = future.result()
            return response

        def close(self) -> None:
            self._worker.shutdown(wait=False, cancel_futures=True)

    return RecognizerNode


def main(argv: list[str] | None = None) -> int:
    """``ros2 run task_recognition recognizer [--ros-args ...]``."""
    return run_node(NODE_NAME, lambda args: _make_node_class()(),
                    argv, help_message=help_text(SUMMARY, NODE_NAME, SPECS), multithreaded=True)


if __name__ == "__main__":
    raise SystemExit(main())
