"""Helpers of the ROS integration tests of the recognizer, replay and demo: node processes and an in-process
listener on the test's own ROS domain (``ros_env``)."""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

from task_recognition.messages import stamp_to_ns
from task_recognition.processes import NodeProcess, node_command


def start_node(module: str, env: dict[str, str], log: Path, args: list[str] | None = None,
                ros_args: list[str] | None = None) -> NodeProcess:
    """``python -m module args --ros-args ros_args`` in its own process group, stdout+stderr to ``log``."""
    return NodeProcess(module, node_command(module, *(ros_args or []), args=args or []), log).start(env)


def stop(process: NodeProcess) -> int | None:
    """SIGINT to the process group, then SIGTERM, then SIGKILL; the exit code."""
    return process.stop()


@contextmanager
def nodes(*processes: NodeProcess) -> Iterator[tuple[NodeProcess, ...]]:
    try:
        yield processes
    finally:
        for process in processes:
            process.stop()


class Listener:
    """An rclpy node in the test process, on the domain of ``env``; collects messages per topic."""

    def __init__(self, env: dict[str, str], name: str = "test_listener") -> None:
        import rclpy

        for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
            os.environ[key] = env[key]
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list[Any]] = {}
        self.arrivals: dict[str, list[float]] = {}
        self.subscriptions: dict[str, Any] = {}

    def subscribe(self, msg_type: Any, topic: str, qos: Any, raw: bool = False) -> None:
        self.messages.setdefault(topic, [])
        self.arrivals.setdefault(topic, [])

        def callback(msg: Any) -> None:
            self.messages[topic].append(msg)
            self.arrivals[topic].append(time.monotonic())

        self.subscriptions[topic] = self.node.create_subscription(msg_type, topic, callback, qos, raw=raw)

    def matched(self, *topics: str) -> bool:
        """Whether each subscription of ``topics`` is matched with a publisher: a volatile subscription only gets
        what is published after that (wait for it before the publisher's first message is due)."""
        return all(self.subscriptions[topic].get_publisher_count() > 0 for topic in topics)

    def spin_until(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return condition()

    def spin_for(self, duration_s: float) -> None:
        self.spin_until(lambda: False, duration_s)

    def spin_until_exit(self, process: NodeProcess, timeout_s: float) -> int | None:
        """Spin (collecting messages) until ``process`` exits; its exit code (None: still running at timeout)."""
        self.spin_until(lambda: not process.running(), timeout_s)
        return process.poll()

    def stamps_ns(self, topic: str) -> list[int]:
        """Header stamps of the messages received on ``topic`` [ns], in arrival order."""
        return [stamp_to_ns(msg.header.stamp) for msg in self.messages.get(topic, [])]

    def call(self, srv_type: Any, name: str, request: Any, timeout_s: float = 20.0,
             resend_s: float | None = 3.0) -> Any:
        """Call a service once it is available; the response (None on timeout). A request without an answer after
        ``resend_s`` is sent again, and the first answer to any of them is returned (None: never resent, for a
        request that must not be carried out twice). A server that has just started can drop its response to a
        client whose response reader it has not discovered yet, while the client already sees the service ready
        (discovery is per endpoint: ros2/rmw_fastrtps#390, ros2/rmw_cyclonedds#187)."""
        client = self.node.create_client(srv_type, name)
        deadline = time.monotonic() + timeout_s
        if not self.spin_until(client.service_is_ready, timeout_s):
            return None
        futures = []
        while time.monotonic() < deadline:
            futures.append(client.call_async(request))
            remaining = deadline - time.monotonic()
            wait = remaining if resend_s is None else min(resend_s, remaining)
            if self.spin_until(lambda: any(f.done() for f in futures), wait):
                return next(f for f in futures if f.done()).result()
        return None

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


@contextmanager
def listener(env: dict[str, str]) -> Iterator[Listener]:
    handle = Listener(env)
    try:
        yield handle
    finally:
        handle.close()


def status_values(status: Any) -> dict[str, str]:
    """``diagnostic_msgs/DiagnosticStatus`` key/values as a dict."""
    return {kv.key: kv.value for kv in status.values}
