"""What the simulator nodes (``sot_sim``, ``mocap_sim``) share: playing a precomputed motion over ROS.

:class:`PlaybackNode` declares the node's parameters, waits for its subscribers (a
:class:`~task_recognition.nodes.runner.SubscriberGate`), publishes sample ``k`` stamped by the node clock at
the motion's own times (:meth:`PlaybackNode.publish_sample`, the subclass's), paced by the wall clock (or all
at once), starts over with ``loop``, else stays up ``linger_s`` (latched topics) and is done.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node

from task_recognition.config import resolve_config_path
from task_recognition.nodes.parameters import ParamSpec, declare_parameters
from task_recognition.nodes.runner import SubscriberGate

from sot_sim.scenarios import ScenarioSet, load_scenarios


class PlaybackNode(Node):
    """A node that plays the samples of a motion (see the module docstring); :meth:`start_playback` arms it."""

    def __init__(self, name: str, specs: Sequence[ParamSpec]) -> None:
        super().__init__(name)
        self.done = False
        self.exit_code = 0
        self.params = declare_parameters(self, specs, config_name=name)
        self.times_s = np.zeros(0)
        self.sample = 0
        self.start_time = None  # node-clock time of the first sample
        self.end_time = None

    def scenarios(self) -> ScenarioSet:
        """The scenario file of parameter ``scenarios_file`` (empty: the shared one)."""
        return load_scenarios(resolve_config_path(self.params["scenarios_file"] or "scenarios.yaml"))

    def start_playback(self, times_s: np.ndarray, gate: SubscriberGate, period_s: float, real_time: bool = True,
                       acked: Sequence[Any] = ()) -> None:
        """Play samples stamped ``times_s`` (T,) [s] once ``gate`` opens, checking every ``period_s``: those whose
        time has come by the wall clock (``real_time``; every sample is published, none dropped), else all at
        once; at the end, wait for the subscribers of ``acked`` to acknowledge."""
        self.times_s = np.asarray(times_s, dtype=float)
        self.gate = gate
        self.real_time = real_time
        self.acked = list(acked)
        self.timer = self.create_timer(period_s, self._tick)

    def publish_sample(self, k: int, stamp: Any) -> None:
        """Publish sample ``k`` stamped ``stamp`` (``builtin_interfaces/Time``)."""
        raise NotImplementedError

    def on_start(self) -> None:
        """The gate opened: the first sample goes out now."""

    def on_loop(self) -> None:
        """``loop``: the motion starts over, at once (subclasses may wait for the gate again)."""
        self.start_time = self.get_clock().now()

    def on_end(self) -> None:
        """Every sample was published (before lingering)."""

    def _tick(self) -> None:
        if self.end_time is not None:  # motion over: linger for late (latched) subscribers, then exit
            if (self.get_clock().now() - self.end_time).nanoseconds * 1e-9 >= self.params["linger_s"]:
                self.done = True
            return
        if self.start_time is None:
            if not self.gate.open():
                return
            self.start_time = self.get_clock().now()
            self.on_start()
        times = self.times_s
        elapsed = (self.get_clock().now() - self.start_time).nanoseconds * 1e-9 if self.real_time else np.inf
        while self.sample < times.size and times[self.sample] - times[0] <= elapsed + 1e-9:
            offset_ns = int(round((times[self.sample] - times[0]) * 1e9))
            self.publish_sample(self.sample, (self.start_time + Duration(nanoseconds=offset_ns)).to_msg())
            self.sample += 1
        if self.sample < times.size:
            return
        self.sample = 0
        if self.params["loop"]:
            self.on_loop()
            return
        for publisher in self.acked:
            publisher.wait_for_all_acked(Duration(seconds=5.0))
        self.on_end()
        self.end_time = self.get_clock().now()
