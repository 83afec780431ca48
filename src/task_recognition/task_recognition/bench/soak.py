"""``task-recognition bench soak --rate 1000 --minutes M [--json]``: a recognizer fed a long 32-joint JointState
stream with the paper's motions embedded (real DDS between processes, see :mod:`task_recognition.bench.live`).

Reports ``received`` (JointState messages the recognizer took in), ``lost`` (published samples that never reached
its segmenter), ``published`` (results it published), ``motions`` (paper motions in the stream), ``correct``
(paper motions whose published set is the truth), ``cpu_share`` (its CPU over the stream's wall time, share of
one core), ``rss_mb`` at 1, 5 and 10 minutes (those within the run), and the latency of its results. Run it
``nice``'d on a shared machine; the figures are of this machine, under whatever load it carries.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from .live import run_live

MARKS_MIN = (1.0, 5.0, 10.0)


def summary(run) -> dict:
    matched = run.matched()
    stream_end = int(run.stamps[-1]) if run.stamps.size else 0
    scored = [(m, r) for m, r in matched if m["end_ns"] + 1_000_000_000 <= stream_end]
    correct = sum(1 for m, r in scored if r is not None and sorted(r.names) == sorted(m["truth"]))
    latencies = run.latencies_ms()
    analysis = [r.report.get("analysis_time_s") for r in run.results if r.report.get("analysis_time_s")]
    return {
        "rate_hz": run.rate_hz,
        "minutes": run.seconds / 60.0,
        "published_samples": run.published,
        "received": int(run.stream.get("messages", 0)),
        "lost": int(run.published - run.stream.get("samples", 0)),
        "published": len(run.results),
        "motions": len(scored),
        "correct": correct,
        "missed_motions": [m["scenario"] for m, r in scored if r is None],
        "wrong_motions": [m["scenario"] for m, r in scored if r is not None and sorted(r.names) != sorted(m["truth"])],
        "refused": run.refusals,
        "intake_only": run.intake_only,
        "cpu_share": round(run.cpu_share, 4),
        "rss_mb": [round(run.rss_mb[m], 1) for m in MARKS_MIN if m in run.rss_mb],
        "latency_ms_median": round(float(np.median(latencies)), 1) if latencies.size else None,
        "analysis_s_median": round(float(np.median(analysis)), 3) if analysis else None,
        "stream": run.stream,
    }


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="task-recognition bench soak", description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=1000.0, help="JointState rate [Hz] (default %(default)s)")
    parser.add_argument("--minutes", type=float, default=1.0, help="stream length [min] (default %(default)s)")
    parser.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (default: from the environment)")
    parser.add_argument("--intake-only", action="store_true",
                        help="the recognizer only reads and segments the stream (auto_analyze:=false): its cost alone")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)
    if args.rate <= 0 or args.minutes <= 0:
        print("task-recognition bench soak: error: --rate and --minutes must be > 0", file=sys.stderr)
        return 2
    marks = tuple(m for m in MARKS_MIN if m <= args.minutes + 1e-9) or (args.minutes,)
    extra = ("-p", "auto_analyze:=false") if args.intake_only else ()
    run = run_live(args.rate, args.minutes * 60.0, args.domain, marks, recognizer_args=extra)
    figures = summary(run)
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key:>20}: {value}")
    return 0
