"""``task-recognition bench {accuracy,speed,ik,batch}``: benchmarks (commands, not timed tests).

The benchmarks generate their motions with the ``sot_sim`` package (the simulated stack of tasks), which
depends on this one; it is imported only here, when a benchmark runs.
"""

from __future__ import annotations

import importlib

from ..errors import ConfigError

BENCHMARKS = {
    "accuracy": ("task_recognition.bench.accuracy", "recognition accuracy per benchmark family (paper motions, random stacks, mocap, ...)"),
    "speed": ("task_recognition.bench.speed", "analysis time of a 500-sample motion vs the Jacobian floor"),
    "ik": ("task_recognition.bench.ik", "mocap IK accuracy and time per frame, against pink"),
    "batch": ("task_recognition.bench.batch_speed", "wall time of `batch` on 40 bags, 1 worker vs 2"),
    "soak": ("task_recognition.bench.soak", "a recognizer on a long 1 kHz JointState stream: loss, CPU, memory"),
    "latency": ("task_recognition.bench.latency", "end of a motion to its published result, through DDS"),
    "recording": ("task_recognition.bench.recording", "peak memory and accuracy of analyze on a long recording"),
}


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: task-recognition bench {" + ",".join(BENCHMARKS) + "} [options]\n")
        for name, (_, summary) in BENCHMARKS.items():
            print(f"  {name:<9} {summary}")
        return 0
    if argv[0] not in BENCHMARKS:
        msg = f"unknown benchmark {argv[0]!r} (known: {', '.join(BENCHMARKS)})"
        raise ConfigError(msg)
    return int(importlib.import_module(BENCHMARKS[argv[0]][0]).main(argv[1:]) or 0)
