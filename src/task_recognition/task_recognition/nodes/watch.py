"""``task-recognition watch``: print detected task sets as they arrive, beside the ground truth.

For people without ros2cli (on a full ROS 2 install, ``ros2 topic echo /recognizer/detected_tasks`` shows the
raw messages). Subscribes one or more ``detected_tasks`` topics (``diagnostic_msgs/DiagnosticArray`` of the
recognizer, reliable + transient_local: the last result is received even when started late) and
``ground_truth`` (``std_msgs/String`` JSON, when a simulator publishes one), and prints one line per result::

    [t=4.1 s] /recognizer: detected left_grab, right_grab, com, two_feet | truth 2b: left_grab, right_grab, com, two_feet ✓

The comparison is on the sets of names (detection order is not priority order). Exit code 0 once ``--count``
results arrived (or on Ctrl-C without ``--count``), 1 if ``--timeout`` expired first.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

from .conversions import diagnostics_to_names, ground_truth_names
from .qos import LATCHED_QOS

TRUTH_GRACE_S = 1.0  # [s] after start-up, results wait this long for the ground truth before being printed


@dataclass
class Comparison:
    """Detected set vs. ground truth."""

    detected: list[str]
    truth: list[str] | None

    @property
    def matches(self) -> bool | None:
        return None if self.truth is None else set(self.detected) == set(self.truth)

    def verdict(self) -> str:
        if self.truth is None:
            return ""
        if self.matches:
            return "✓"
        missing = [n for n in self.truth if n not in self.detected]
        extra = [n for n in self.detected if n not in self.truth]
        parts = ([f"missing {', '.join(missing)}"] if missing else []) + ([f"extra {', '.join(extra)}"] if extra else [])
        return "✗ (" + "; ".join(parts) + ")"


def format_line(elapsed_s: float, topic: str, detected: list[str], scenario: str, truth: list[str] | None) -> str:
    """One printed result (see the module docstring)."""
    comparison = Comparison(detected, truth)
    source = topic[: -len("/detected_tasks")] if topic.endswith("/detected_tasks") else topic
    line = f"[t={elapsed_s:.1f} s] {source}: detected {', '.join(detected) or '(none)'}"
    if truth is not None:
        line += f" | truth {scenario or '?'}: {', '.join(truth)} {comparison.verdict()}"
    return line


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="task-recognition watch", description=__doc__.split("\n\n")[0])
    parser.add_argument("--topic", action="append", metavar="TOPIC",
                        help="detected_tasks topic to watch (repeatable; default /recognizer/detected_tasks)")
    parser.add_argument("--recognizer", action="append", metavar="NODE",
                        help="watch NODE/detected_tasks (e.g. /mocap/recognizer); repeatable")
    parser.add_argument("--truth-topic", default="/ground_truth", help="ground-truth topic (default %(default)s)")
    parser.add_argument("--count", type=int, default=0, help="exit after N results (0: run until Ctrl-C)")
    parser.add_argument("--timeout", type=float, default=0.0, help="give up after S seconds, exit code 1 (0: never)")
    return parser


def main(argv: list[str]) -> int:
    args = make_parser().parse_args(argv)
    topics = list(args.topic or []) + [f"{node.rstrip('/')}/detected_tasks" for node in (args.recognizer or [])]
    topics = topics or ["/recognizer/detected_tasks"]
    if args.count < 0 or args.timeout < 0:
        print("task-recognition watch: error: --count and --timeout must be >= 0", file=sys.stderr)
        return 2

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node("watch")
    truth: dict[str, object] = {"scenario": "", "names": None}
    received = 0
    started = time.monotonic()

    def on_truth(msg) -> None:
        scenario, names = ground_truth_names(msg.data)
        if names:
            truth.update(scenario=scenario, names=names)

    pending: list[tuple[float, str, list[str]]] = []  # results held until the ground truth is known

    def flush() -> None:
        nonlocal received
        # a latched result and the latched truth arrive together at start-up, in any order: give the truth
        # TRUTH_GRACE_S to come before printing without it
        if truth["names"] is None and time.monotonic() - started < TRUTH_GRACE_S:
            return
        for arrival, topic, names in pending:
            received += 1
            print(format_line(arrival - started, topic, names, str(truth["scenario"]), truth["names"]),  # type: ignore[arg-type]
                  flush=True)
        pending.clear()

    def on_result(topic: str):
        def callback(msg) -> None:
            pending.append((time.monotonic(), topic, diagnostics_to_names(msg)))
            flush()
        return callback

    node.create_subscription(String, args.truth_topic, on_truth, LATCHED_QOS)
    for topic in topics:
        node.create_subscription(DiagnosticArray, topic, on_result(topic), LATCHED_QOS)
    print(f"watching {', '.join(topics)} (truth: {args.truth_topic})", flush=True)
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
            flush()
            if args.count and received >= args.count:
                return 0
            if args.timeout and time.monotonic() - started > args.timeout:
                print(f"task-recognition watch: {received} of {args.count or 'any'} results after {args.timeout:g} s",
                      file=sys.stderr)
                return 1
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
