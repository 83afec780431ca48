"""The live benchmarks' harness: a recognizer process fed by a :mod:`~task_recognition.bench.live_stream`
process over real DDS, watched by a listener in this process.

What is measured, on the recognizer process only (``/proc``: Linux):

* ``cpu_share``: its CPU time (user + system, every thread, its analysis process included: intake,
  segmentation, analyses) over the wall time of the stream, as a share of one core; the stream starts once
  the recognizer is up (its analysis process has loaded the pool), so its start-up is not counted;
* ``rss_mb``: its resident memory at given minutes of the stream;
* ``received``: JointState messages it took in; ``lost``: samples published but never handed to its segmenter
  (dropped in the middleware, late, incomplete: published − its ``samples`` counter);
* per result: which paper motion it belongs to (its header stamp = the motion's last sample), whether its set is
  the truth, and its latency = arrival of the result here − publication of that last sample (same machine clock).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..processes import NodeProcess, node_command, ros_environment

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
RESULT_GRACE_S = 15.0  # after the stream ends, results may still come for this long
READY_TIMEOUT_S = 180.0  # the recognizer's start (imports, pool, analysis process) on a loaded machine


def proc_stat(pid: int) -> list[str]:
    """The fields of ``/proc/PID/stat`` after the command name (state, parent id, ..., utime at [11], stime at [12])."""
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def process_tree(pid: int) -> list[int]:
    """``pid`` and its descendants (the recognizer's analysis worker)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parents[int(entry.name)] = int(proc_stat(int(entry.name))[1])
            except (OSError, IndexError, ValueError):
                continue
    tree, frontier = [pid], [pid]
    while frontier:
        children = [child for child, parent in parents.items() if parent in frontier]
        tree += children
        frontier = children
    return tree


def cpu_seconds(pids: list[int]) -> float:
    """User + system CPU time of processes ``pids`` (all their threads) [s]."""
    total = 0.0
    for pid in pids:
        try:
            fields = proc_stat(pid)
            total += (int(fields[11]) + int(fields[12])) / CLOCK_TICKS
        except (OSError, IndexError, ValueError):
            continue
    return total


def rss_mb(pids: list[int]) -> float:
    """Resident memory of processes ``pids`` [MB]."""
    total = 0
    for pid in pids:
        try:
            total += next(int(line.split()[1]) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
                          if line.startswith("VmRSS:"))
        except (OSError, StopIteration, ValueError):
            continue
    return total / 1024.0


@dataclass
class Result:
    """One result as the listener saw it."""

    end_ns: int  # header stamp: the motion's last sample
    names: list[str]
    arrival_ns: int
    report: dict = field(default_factory=dict)


@dataclass
class LiveRun:
    """What one run gave (see the module docstring)."""

    rate_hz: float
    seconds: float
    published: int  # samples published
    stream: dict  # the recognizer's stream counters at the end
    results: list[Result]
    motions: list[dict]  # schedule of the paper motions
    stamps: np.ndarray  # (N,) [ns]
    publish_ns: np.ndarray  # (N,) wall time of each publication [ns]
    cpu_share: float
    rss_mb: dict[float, float]  # minute → MB
    refusals: int
    intake_only: bool = False

    def matched(self) -> list[tuple[dict, Result | None]]:
        """Each paper motion with the result whose motion ended inside it (its hold included), if any."""
        hold_ns = int(1.0e9)
        out = []
        for motion in self.motions:
            inside = [r for r in self.results if motion["start_ns"] <= r.end_ns <= motion["end_ns"] + hold_ns]
            out.append((motion, inside[0] if inside else None))
        return out

    def latencies_ms(self, results: list[Result] | None = None) -> np.ndarray:
        """Latency of every result (of ``results``, default all) whose last sample was published here [ms]."""
        index = {int(s): int(p) for s, p in zip(self.stamps, self.publish_ns)}
        return np.array([(r.arrival_ns - index[r.end_ns]) * 1e-6 for r in (self.results if results is None else results)
                         if r.end_ns in index])


def _wait_until_ready(recognizer: NodeProcess) -> None:
    """Until the recognizer's analysis process has loaded the pool: the stream starts then, so that the measured
    CPU is the recognizer's at work, not its start-up (seconds of imports, once per run of the node)."""
    from ..nodes.recognizer import WORKER_READY

    deadline = time.monotonic() + READY_TIMEOUT_S
    while WORKER_READY not in recognizer.text():
        if not recognizer.running() or time.monotonic() > deadline:
            msg = f"live benchmark: the recognizer did not get ready:\n{recognizer.tail()}"
            raise RuntimeError(msg)
        time.sleep(0.2)


class _Listener:
    """The benchmark's subscriptions on ``node``: the recognizer's results and reports, its stream counters and
    refusals (``/diagnostics``)."""

    def __init__(self, node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        from ..nodes.qos import LATCHED_QOS

        self.results: list[Result] = []
        self.reports: dict[int, dict] = {}  # analysis number (from 1) → its report
        self.stream_stats: dict = {}
        self.refusals = 0
        deep = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(String, "/recognizer/report", self.on_report, LATCHED_QOS)
        node.create_subscription(DiagnosticArray, "/recognizer/detected_tasks", self.on_detected, LATCHED_QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, deep)

    def on_report(self, msg) -> None:
        doc = json.loads(msg.data)
        self.reports[int(doc.get("analysis", 0))] = doc

    def on_detected(self, msg) -> None:
        from ..messages import stamp_to_ns
        from ..nodes.conversions import diagnostics_to_names

        self.results.append(Result(stamp_to_ns(msg.header.stamp), diagnostics_to_names(msg), time.time_ns()))

    def on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name.endswith(": joint_states"):
                self.stream_stats.update({kv.key: int(kv.value) for kv in status.values})
            elif status.name.endswith(": motion refused"):
                self.refusals += 1

    def reported_results(self) -> list[Result]:
        """The results, each with its report (the k-th result is the k-th analysis)."""
        for k, result in enumerate(self.results):
            result.report = self.reports.get(k + 1, {})
        return self.results


def _start_stream(node, recognizer: NodeProcess, source: NodeProcess, env: dict, schedule_file: Path) -> None:
    """Start the recognizer, then (once it is ready) the stream; return when the stream has started."""
    import rclpy

    recognizer.start(env)
    _wait_until_ready(recognizer)
    source.start(env)
    while not schedule_file.is_file():  # written when the stream starts
        rclpy.spin_once(node, timeout_sec=0.1)
        if not (source.running() and recognizer.running()):
            msg = f"live benchmark: a process ended before the stream started:\n{source.tail()}\n{recognizer.tail()}"
            raise RuntimeError(msg)


def _measure_stream(node, source: NodeProcess, pids: list[int], marks_min: tuple[float, ...], rss: dict[float, float],
                    listener: _Listener, progress) -> float:
    """Spin until the stream ends, reading the memory of ``pids`` at the minutes ``marks_min`` into ``rss``; the
    recognizer's CPU share over the stream."""
    import rclpy

    started = time.monotonic()
    cpu_start = cpu_seconds(pids)
    marks = sorted(marks_min)
    while source.running():
        rclpy.spin_once(node, timeout_sec=0.05)
        minutes = (time.monotonic() - started) / 60.0
        while marks and minutes >= marks[0]:
            rss[marks.pop(0)] = rss_mb(pids)
        if progress is not None:
            progress(minutes, len(listener.results))
    return (cpu_seconds(pids) - cpu_start) / (time.monotonic() - started)


def _wait_for_last_results(node, listener: _Listener, samples: int) -> None:
    """Spin for up to ``RESULT_GRACE_S`` while the last samples and analyses are on their way: until the recognizer
    took in all ``samples`` and no result came for 4 s."""
    import rclpy

    deadline = time.monotonic() + RESULT_GRACE_S
    last_change, count = time.monotonic(), len(listener.results)
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
        if len(listener.results) != count:
            last_change, count = time.monotonic(), len(listener.results)
        if listener.stream_stats.get("messages", 0) >= samples and time.monotonic() - last_change > 4.0:
            break


def run_live(rate_hz: float, seconds: float, domain: int | None = None, marks_min: tuple[float, ...] = (),
             recognizer_args: tuple[str, ...] = (), progress=None) -> LiveRun:
    """Stream ``seconds`` of paper motions at ``rate_hz`` into a recognizer; measure it."""
    import rclpy

    env = ros_environment(domain)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    work = Path(tempfile.mkdtemp(prefix="task_recognition_live_"))
    recognizer = NodeProcess("recognizer", node_command(
        "task_recognition.nodes.recognizer", "-p", "use_base_pose:=false", "-p", f"queue_depth:={int(5 * rate_hz)}",
        *recognizer_args), work / "recognizer.log")
    source = NodeProcess("stream", node_command("task_recognition.bench.live_stream", args=[
        str(work), "--rate", str(rate_hz), "--seconds", str(seconds)]), work / "stream.log")
    rclpy.init()
    node = rclpy.create_node("bench_live_listener")
    listener = _Listener(node)
    rss: dict[float, float] = {}
    try:
        _start_stream(node, recognizer, source, env, work / "schedule.json")
        pids = process_tree(recognizer.pid)
        cpu_share = _measure_stream(node, source, pids, marks_min, rss, listener, progress)
        schedule = json.loads((work / "schedule.json").read_text())
        _wait_for_last_results(node, listener, schedule["samples"])
        for mark in marks_min:  # the stream was shorter than the mark: the last value
            rss.setdefault(mark, rss_mb(pids))
        published = np.load(work / "published.npz")
    finally:
        source.stop()
        recognizer.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    return LiveRun(rate_hz, seconds, int(published["stamps"].size), listener.stream_stats, listener.reported_results(),
                   schedule["motions"], published["stamps"], published["published"], cpu_share, rss, listener.refusals,
                   "auto_analyze:=false" in recognizer_args)
