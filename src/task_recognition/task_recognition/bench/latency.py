"""Time from the publication of a motion's last sample to the arrival of its result, through real DDS.

``task-recognition bench latency [--rate 200] [--motions 9] [--analysis-processes N] [--json]``
(:mod:`task_recognition.bench.live`).

A motion ends for the recognizer when the robot has rested ``settle_time_s``; its last sample is the one at which
it settled. The latency includes the reorder window, the analysis (``analysis_ms_median`` is reported apart) and
two DDS hops on this machine; ``non_analysis_ms_median`` is the median over results of each one's latency minus
its own analysis time (the median latency minus the median analysis mixes results: on a loaded machine, where an
analysis's wall time varies twofold, that difference says little).

The stream alternates paper motions and min-jerk returns to half-sitting, which the recognizer sees as motions
too (half of the results). A return is no stack of tasks: the pool does not explain it, and its analysis (the
separation search) takes ~10x a paper motion's, so the median over all results falls between the two kinds.
``paper`` and ``returns`` give each kind's figures apart.

``reference_ms`` (``before`` and ``after`` the stream) is the time of :func:`.speed.reference_workload`, the fixed
loop that tells which speed the (virtual) machine runs at: this one's CPU runs at two speeds ~1.8x apart, and
every latency scales with it (:mod:`.speed`).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from .live import run_live
from .speed import reference_ms

CYCLE_S = 1.0 + 3.0 + 1.0 + 1.5  # rest, motion, hold, return (bench.live_stream defaults)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="task-recognition bench latency", description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=200.0, help="JointState rate [Hz] (default %(default)s)")
    parser.add_argument("--motions", type=int, default=9, help="paper motions streamed (default %(default)s)")
    parser.add_argument("--domain", type=int, default=None)
    parser.add_argument("--analysis-processes", type=int, default=None,
                        help="the recognizer's analysis_processes (default: its configured value)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    recognizer_args = () if args.analysis_processes is None else ("-p", f"analysis_processes:={args.analysis_processes}")
    before = _round(reference_ms())
    run = run_live(args.rate, args.motions * CYCLE_S + 0.5, args.domain, recognizer_args=recognizer_args)
    reference = {"before": before, "after": _round(reference_ms())}
    latencies = run.latencies_ms()
    analysis = np.array([r.report.get("analysis_time_s", np.nan) for r in run.results]) * 1e3
    paper = {id(result) for _, result in run.matched() if result is not None}
    kinds = {"paper": [r for r in run.results if id(r) in paper], "returns": [r for r in run.results if id(r) not in paper]}
    figures = {"rate_hz": args.rate, "results": int(latencies.size), **_figures(latencies, analysis),
               "non_analysis_ms_median": _non_analysis(run, run.results)}
    for kind, results in kinds.items():
        figures[kind] = {"results": len(results), **_figures(run.latencies_ms(results), np.array(
            [r.report.get("analysis_time_s", np.nan) for r in results]) * 1e3),
            "non_analysis_ms_median": _non_analysis(run, results)}
    figures["reference_ms"] = reference
    figures["latencies_ms"] = [_round(v) for v in latencies]
    print(json.dumps(figures) if args.json else "\n".join(f"{k:>20}: {v}" for k, v in figures.items()))
    return 0


def _figures(latencies: np.ndarray, analysis: np.ndarray) -> dict:
    """Median, p90 and max of ``latencies`` [ms]; median of ``analysis`` [ms]."""
    return {"latency_ms": {"median": _round(np.median(latencies)), "p90": _round(np.percentile(latencies, 90)),
                           "max": _round(np.max(latencies))} if latencies.size else None,
            "analysis_ms_median": _round(np.nanmedian(analysis)) if np.isfinite(analysis).any() else None}


def _non_analysis(run, results: list) -> float | None:
    """Median over ``results`` of latency − that result's analysis time [ms] (the stream, hops, DDS)."""
    diffs = [latency[0] - r.report["analysis_time_s"] * 1e3 for r in results
             if (latency := run.latencies_ms([r])).size and "analysis_time_s" in r.report]
    return _round(np.median(diffs)) if diffs else None


def _round(value: float) -> float:
    return round(float(value), 1)
