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


def watched_topics(args: argparse.Namespace) -> list[str]:
    """The ``detected_tasks`` topics of ``--topic`` and ``--recognizer`` (default: the recognizer's)."""
    topics = list(args.topic or []) + [f"{node.rstrip('/')}/detected_tasks" for node in (args.recognizer or [])]
    return topics or ["/recognizer/detected_tasks"]


class Watch:
    """The subscriptions of ``watch`` on ``node``: results are printed as they come, beside the latest truth."""

    def __init__(self, node, topics: list[str], truth_topic: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import String

        self.started = time.monotonic()
        self.received = 0  # results printed
        self.scenario = ""
        self.truth: list[str] | None = None
        self.pending: list[tuple[float, str, list[str]]] = []  # results held until the ground truth is known
        node.create_subscription(String, truth_topic, self.on_truth, LATCHED_QOS)
        for topic in topics:
            node.create_subscription(DiagnosticArray, topic, self.on_result(topic), LATCHED_QOS)

    def on_truth(self, msg) -> None:
        scenario, names = ground_truth_names(msg.data)
        if names:
            self.scenario, self.truth = scenario, names

    def on_result(self, topic: str):
        def callback(msg) -> None:
            self.pending.append((time.monotonic(), topic, diagnostics_to_names(msg)))
            self.flush()
        return callback

    def flush(self) -> None:
        """Print the pending results, unless the truth may still come (a latched result and the latched truth arrive
        together at start-up, in any order: the truth gets ``TRUTH_GRACE_S`` to come first)."""
        if self.truth is None and time.monotonic() - self.started < TRUTH_GRACE_S:
            return
        for arrival, topic, names in self.pending:
            self.received += 1
            print(format_line(arrival - self.started, topic, names, self.scenario, self.truth), flush=True)
        self.pending.clear()


def spin(node, watch: Watch, count: int, timeout_s: float) -> int:
    """Until ``count`` results were printed (0: until shutdown) or ``timeout_s`` passed (0: never): the exit code."""
    import rclpy

    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.1)
        watch.flush()
        if count and watch.received >= count:
            return 0
        if timeout_s and time.monotonic() - watch.started > timeout_s:
            print(f"task-recognition watch: {watch.received} of {count or 'any'} results after {timeout_s:g} s",
                  file=sys.stderr)
            return 1
    return 0


def main(argv: list[str]) -> int:
    args = make_parser().parse_args(argv)
    if args.count < 0 or args.timeout < 0:
        print("task-recognition watch: error: --count and --timeout must be >= 0", file=sys.stderr)
        return 2
    topics = watched_topics(args)

    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = rclpy.create_node("watch")
    try:
        watch = Watch(node, topics, args.truth_topic)
        print(f"watching {', '.join(topics)} (truth: {args.truth_topic})", flush=True)
        return spin(node, watch, args.count, args.timeout)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
