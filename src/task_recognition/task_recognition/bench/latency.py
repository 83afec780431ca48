"""``task-recognition bench latency [--rate 200] [--motions 9] [--json]``: time from the publication of a
motion's last sample to the arrival of its result, through real DDS (:mod:`task_recognition.bench.live`).

A motion ends for the recognizer when the robot has rested ``settle_time_s``; its last sample is the one at which
it settled. The latency includes the reorder window, the analysis (``analysis_s`` is reported apart) and two
DDS hops on this machine.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from .live import run_live

CYCLE_S = 1.0 + 3.0 + 1.0 + 1.5  # rest, motion, hold, return (bench.live_stream defaults)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="task-recognition bench latency", description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=200.0, help="JointState rate [Hz] (default %(default)s)")
    parser.add_argument("--motions", type=int, default=9, help="paper motions streamed (default %(default)s)")
    parser.add_argument("--domain", type=int, default=None)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    run = run_live(args.rate, args.motions * CYCLE_S + 0.5, args.domain)
    latencies = run.latencies_ms()
    analysis = np.array([r.report.get("analysis_time_s", np.nan) for r in run.results]) * 1e3
    figures = {
        "rate_hz": args.rate,
        "results": int(latencies.size),
        "latency_ms": {"median": _round(np.median(latencies)), "p90": _round(np.percentile(latencies, 90)),
                       "max": _round(np.max(latencies))} if latencies.size else None,
        "analysis_ms_median": _round(np.nanmedian(analysis)) if analysis.size else None,
        "latencies_ms": [_round(v) for v in latencies],
    }
    print(json.dumps(figures) if args.json else "\n".join(f"{k:>20}: {v}" for k, v in figures.items()))
    return 0


def _round(value: float) -> float:
    return round(float(value), 1)
