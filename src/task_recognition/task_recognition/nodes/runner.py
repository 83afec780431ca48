"""How a node runs: ``main()`` (:func:`run_node`), its ROS arguments, and waiting for subscribers.

* :func:`run_node` is the ``main()`` of a node: ``--help`` prints the parameter table without starting ROS; a
  bad parameter or any project error at start-up is one line on stderr and exit code 2, never a traceback.
  A node is spun by rclpy's single-threaded executor, or by its C++ ``EventsExecutor`` (one thread, no
  per-message Python executor overhead: what lets the recognizer take a 1 kHz stream).
* :class:`SubscriberGate` is the one "wait until N subscribers are there" of the project (simulators and
  replay start publishing only then, so the first sample is not lost to discovery); :func:`lacking_subscribers`
  is the same check for a process that watches the graph (demo, tests). A relay, whose input keeps coming,
  cannot wait: its output is transient_local instead (:func:`~task_recognition.nodes.qos.relay_qos`).
"""

from __future__ import annotations

import sys
import time
from typing import Any, Callable, Mapping, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

from ..errors import TaskRecognitionError
from .parameters import one_line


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


def make_executor(kind: str, context=None):
    """``events`` (rclpy's C++ EventsExecutor, single thread), ``single`` or ``multi`` (4 threads)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "multi":
        return MultiThreadedExecutor(num_threads=4, context=context)
    return SingleThreadedExecutor(context=context)


def run_node(name: str, make_node: Callable[[list[str]], Any], argv: list[str] | None = None,
             help_message: str | None = None, executor: str = "single") -> int:
    """Standard ``main()``: init, build the node, spin until Ctrl-C/SIGTERM or the node's own end, shut down.

    ``make_node(args)`` receives the non-ROS arguments (:func:`split_ros_args`). ``--help`` (before ``--ros-args``) prints
    ``help_message`` and returns 0 without touching ROS. Project errors and invalid parameters at start-up
    are printed as ``<name>: error: ...`` (one line), exit code 2. A node may end itself by setting
    ``node.done = True`` and ``node.exit_code``. ``executor``: see :func:`make_executor`.
    """
    argv = list(sys.argv if argv is None else argv)
    user_args, ros_args = split_ros_args(argv[1:])
    if help_message is not None and any(a in ("-h", "--help") for a in user_args):
        print(help_message)
        return 0
    try:
        rclpy.init(args=[argv[0], *ros_args])
    except Exception as err:  # rcl argument parsing errors (e.g. a missing --params-file) are RCLError
        print(f"{name}: error: {one_line(err)}", file=sys.stderr)
        return 2
    node = None
    try:
        try:
            node = make_node(user_args)
        except TaskRecognitionError as err:
            print(f"{name}: error: {err}", file=sys.stderr)
            return 2
        spinner = make_executor(executor)
        spinner.add_node(node)
        while rclpy.ok() and not getattr(node, "done", False):
            spinner.spin_once(timeout_sec=0.1)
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


# ------------------------------------------------------------------------------------- subscribers
def lacking_subscribers(node, wanted: Mapping[str, int]) -> list[str]:
    """Topics of ``wanted`` (topic → subscriber count) that ``node`` sees with fewer subscribers on the graph."""
    return [topic for topic, count in wanted.items() if node.count_subscribers(topic) < count]


class SubscriberGate:
    """Opens once every publisher has its subscribers (matched, so QoS-compatible), or after ``timeout_s``.

    Call :meth:`open` from a timer: it returns False while waiting, logs one warning if the timeout expires
    (then opens anyway), and True once ``delay_s`` has passed since it opened. ``count`` 0 opens at once;
    ``timeout_s`` 0 waits forever.
    """

    def __init__(self, node, publishers: Sequence[Any], count: int, timeout_s: float = 0.0,
                 delay_s: float = 0.0) -> None:
        self.node = node
        self.publishers = list(publishers)
        self.count = count
        self.timeout_s = timeout_s
        self.delay_s = delay_s
        self._started = time.monotonic()
        self._opened: float | None = None

    def lacking(self) -> list[str]:
        return [p.topic_name for p in self.publishers if p.get_subscription_count() < self.count]

    def open(self) -> bool:
        now = time.monotonic()
        if self._opened is None:
            lacking = self.lacking()
            waited = now - self._started
            if lacking and not (self.timeout_s > 0.0 and waited >= self.timeout_s):
                return False
            if lacking:
                self.node.get_logger().warn(f"{', '.join(lacking)}: fewer than {self.count} subscriber(s) after "
                                            f"{self.timeout_s:g} s: publishing anyway")
            self._opened = now
        return now - self._opened >= self.delay_s

    def reset(self) -> None:
        """Wait again (e.g. before a loop starts over)."""
        self._started = time.monotonic()
        self._opened = None
