"""The joint stream of the live benchmarks (``bench soak``, ``bench latency``): the paper's motions embedded in
a continuous ``JointState`` stream, published by a process of its own over real DDS.

The stream cycles through the Table I motions, simulated by ``sot_sim`` at the stream's rate: the robot stands
in half-sitting for ``rest_s``, performs the motion, holds its final configuration for ``hold_s`` (longer than
the recognizer's settle time, so that the motion ends there), then returns to half-sitting in ``return_s`` by a
minimum-jerk joint interpolation (a motion of its own, not a stack-of-tasks one: its result is not scored).
Stamps are ``t0 + k / rate`` (``t0`` = the wall clock when publishing starts); every sample is published
on time (the publisher catches up after a scheduling delay, it never skips). The publisher process records
the wall time at which each stamp was published, for the latency measurement.

``python -m task_recognition.bench.live_stream OUT_DIR --rate HZ --seconds S`` writes ``OUT_DIR/schedule.json``
(the paper motions: stamps of their start and end, truth) once the stream is ready, prints ``READY``, waits for a
``joint_states`` subscriber, publishes, then writes ``OUT_DIR/published.npz`` (stamps [ns], publish times [ns]).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from array import array
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import config_file
from ..messages import ns_to_sec_nanosec

PAPER_MOTIONS = ("1", "2a", "2b", "3a", "3b", "4a", "4b", "5a", "5b")


@dataclass
class Piece:
    """A stretch of the stream: positions (T, n) at the stream's rate; the paper motion it is, if any."""

    positions: np.ndarray
    scenario: str = ""
    truth: tuple[str, ...] = ()


def min_jerk(start: np.ndarray, end: np.ndarray, count: int) -> np.ndarray:
    """``count`` samples from ``start`` to ``end`` (both excluded... start excluded, end included), min-jerk."""
    tau = np.arange(1, count + 1) / count
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    return start + s[:, None] * (end - start)


def paper_pieces(rate_hz: float, rest_s: float, hold_s: float, return_s: float) -> tuple[list[str], list[list[Piece]]]:
    """Joint names and, per paper motion, its pieces: rest, motion, hold, return."""
    from sot_sim.scenarios import load_scenarios, simulate_scenario

    scenarios = load_scenarios(config_file("scenarios.yaml"))
    pool = scenarios.load_pool()
    names = list(pool.robot.actuated_joints)
    cycles = []
    for scenario_id in PAPER_MOTIONS:
        run = simulate_scenario(scenarios[scenario_id], pool, scenarios, rate_hz=rate_hz)
        motion = run.trajectory(names).positions
        q0, q_end = motion[0], motion[-1]
        cycles.append([
            Piece(np.repeat(q0[None], int(round(rest_s * rate_hz)), axis=0)),
            Piece(motion, scenario_id, tuple(sorted(run.scenario.task_names))),
            Piece(np.repeat(q_end[None], int(round(hold_s * rate_hz)), axis=0)),
            Piece(min_jerk(q_end, q0, int(round(return_s * rate_hz)))),
        ])
    return names, cycles


class Schedule:
    """The stream: pieces one after the other (cycling through the motions) until ``seconds`` are filled."""

    def __init__(self, cycles: list[list[Piece]], rate_hz: float, seconds: float) -> None:
        self.rate_hz = rate_hz
        self.pieces: list[Piece] = []
        self.starts: list[int] = []  # sample index of each piece's first sample
        total = int(round(seconds * rate_hz))
        count, k = 0, 0
        while count < total:
            for piece in cycles[k % len(cycles)]:
                self.pieces.append(piece)
                self.starts.append(count)
                count += piece.positions.shape[0]
            k += 1
        self.n_samples = count

    def motions(self, t0_ns: int) -> list[dict]:
        """The paper motions: scenario, truth, stamps of the first and last sample [ns]."""
        period_ns = 1e9 / self.rate_hz
        return [{"scenario": p.scenario, "truth": list(p.truth),
                 "start_ns": int(t0_ns + round(s * period_ns)),
                 "end_ns": int(t0_ns + round((s + p.positions.shape[0] - 1) * period_ns))}
                for p, s in zip(self.pieces, self.starts) if p.scenario]

    def samples(self):
        """Positions of every sample in order (views into the pieces)."""
        for piece in self.pieces:
            yield from piece.positions


def publish(out: Path, rate_hz: float, seconds: float, rest_s: float, hold_s: float, return_s: float,
            subscriber_timeout_s: float) -> int:
    import rclpy
    from sensor_msgs.msg import JointState

    from ..nodes.qos import stream_qos

    names, cycles = paper_pieces(rate_hz, rest_s, hold_s, return_s)
    schedule = Schedule(cycles, rate_hz, seconds)
    rclpy.init()
    node = rclpy.create_node("bench_stream")
    pub = node.create_publisher(JointState, "joint_states", stream_qos(int(2 * rate_hz)))
    print("READY", flush=True)
    deadline = time.monotonic() + subscriber_timeout_s
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    if pub.get_subscription_count() < 1:
        print("live_stream: error: no joint_states subscriber", file=sys.stderr)
        return 2
    time.sleep(0.5)
    period_ns = 1e9 / rate_hz
    t0_ns = time.time_ns()
    (out / "schedule.json").write_text(json.dumps({"t0_ns": t0_ns, "rate_hz": rate_hz,
                                                   "samples": schedule.n_samples,
                                                   "motions": schedule.motions(t0_ns)}))
    msg = JointState()
    msg.name = names
    published = np.zeros(schedule.n_samples, dtype=np.int64)
    start = time.monotonic()
    for k, q in enumerate(schedule.samples()):
        due = start + k / rate_hz
        delay = due - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_sec_nanosec(t0_ns + round(k * period_ns))
        msg.position = array("d", q.tobytes())
        pub.publish(msg)
        published[k] = time.time_ns()
    stamps = t0_ns + np.round(np.arange(schedule.n_samples) * period_ns).astype(np.int64)
    np.savez(out / "published.npz", stamps=stamps, published=published)
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--rest", type=float, default=1.0)
    parser.add_argument("--hold", type=float, default=1.0)
    parser.add_argument("--return-time", type=float, default=1.5)
    parser.add_argument("--subscriber-timeout", type=float, default=60.0)
    args = parser.parse_args(argv)
    return publish(args.out, args.rate, args.seconds, args.rest, args.hold, args.return_time, args.subscriber_timeout)


if __name__ == "__main__":
    raise SystemExit(main())
