"""``task-recognition bench recording``: peak memory and accuracy of ``analyze`` on a long recording.

Generates a bag of ``--minutes`` at 200 Hz (written with :class:`~task_recognition.bag_writer.BagWriter`, out of the
repository: a temporary directory unless ``--out``): the nine motions of the paper's Table I over and over,
each one as a robot would do it in a session — standing still (``--rest`` s), the motion (3 s), then back to
half-sitting by a minimum-jerk joint interpolation (``--return`` s; not a stack-of-tasks motion, so the pool
may not explain it). Then runs ``task-recognition analyze BAG --json`` in a child process and reports its peak
resident memory (``getrusage(RUSAGE_CHILDREN).ru_maxrss``), its wall time, the motions it found, and how many
paper motions got exactly their Table I set (segments matched to motions by time).
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError

T0_NS = 1_700_000_000 * 1_000_000_000
RATE_HZ = 200.0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="task-recognition bench recording", description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="recording length [min] (default %(default)s)")
    parser.add_argument("--rest", type=float, default=1.0, help="standing still before each motion [s]")
    parser.add_argument("--return", dest="return_s", type=float, default=2.0, help="back to half-sitting [s]")
    parser.add_argument("--out", type=Path, default=None, help="write the bag here and keep it (default: a temporary directory, removed)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


def session_cycle(robot, q: np.ndarray, rest_s: float, return_s: float, rate_hz: float = RATE_HZ):
    """One cycle of a session from configurations ``q`` (T, nq) of a motion starting at rest: ``rest_s`` standing
    at ``q[0]``, the motion, then back to ``q[0]`` by a minimum-jerk interpolation on the configuration space
    (``pin.interpolate``) over ``return_s``. Times (N,) from 0, configurations (N, nq), the motion's (start, end)."""
    import pinocchio as pin

    period = 1.0 / rate_hz
    n_rest, n_back = int(round(rest_s * rate_hz)), int(round(return_s * rate_hz))
    tau = np.arange(1, n_back + 1) / n_back
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5  # minimum jerk
    back = np.array([pin.interpolate(robot.model, q[-1], q[0], float(x)) for x in s]).reshape(-1, q.shape[1])
    full = np.vstack([np.repeat(q[:1], n_rest, axis=0), q, back])
    return np.arange(full.shape[0]) * period, full, (n_rest * period, (n_rest + q.shape[0] - 1) * period)


def write_session(path: Path, robot, motions: list[tuple[np.ndarray, list[str]]], total_s: float, rest_s: float,
                  return_s: float) -> list[tuple[float, float, list[str]]]:
    """Write cycles of ``motions`` ((configurations (T, nq), truth) each, in turn) for ``total_s`` to the bag
    ``path`` (joint_states + base_pose at 200 Hz); the (start, end, truth) of every motion written [s]."""
    from task_recognition.bag_writer import BagWriter

    cycles = [(session_cycle(robot, q, rest_s, return_s), truth) for q, truth in motions]
    written, offset, k = [], 0.0, 0
    with BagWriter(path) as bag:
        while offset < total_s:
            (times, full, (start, end)), truth = cycles[k % len(cycles)]
            for t, q in zip(times, full):
                if offset + t >= total_s:
                    break
                t_ns = T0_NS + int(round((offset + t) * 1e9))
                bag.write_joint_states(t_ns, robot.actuated_joints, q[robot.root_nq:])
                bag.write_base_pose(t_ns, q[:7])
            if offset + end < total_s:
                written.append((offset + start, offset + end, truth))
            offset += times[-1] + 1.0 / RATE_HZ
            k += 1
    return written


def write_recording(path: Path, minutes: float, rest_s: float, return_s: float) -> list[tuple[float, float, list[str]]]:
    """Write the bag of the nine paper motions in turn; the (start, end, truth) of every motion [s]."""
    from task_recognition.config import config_file

    from sot_sim.scenarios import load_scenarios, simulate_scenario

    scenarios = load_scenarios(config_file("scenarios.yaml"))
    pool = scenarios.load_pool()
    motions = []
    for sid in scenarios.ids:
        run = simulate_scenario(scenarios[sid], pool, scenarios)
        motions.append((run.result.configurations, sorted(t.name for t in run.ground_truth)))
    return write_session(path, pool.robot, motions, minutes * 60.0, rest_s, return_s)


def score(report: dict, motions: list[tuple[float, float, list[str]]]) -> dict:
    """Paper motions whose overlapping segment has exactly their set (a segment per motion, matched by time)."""
    segments = report.get("segments") or []
    exact = 0
    for start, end, truth in motions:
        overlap = [s for s in segments if s["start_s"] < end and s["end_s"] > start]
        best = max(overlap, key=lambda s: min(end, s["end_s"]) - max(start, s["start_s"]), default=None)
        exact += best is not None and sorted(t["name"] for t in best["tasks"]) == truth
    return {"paper_motions": len(motions), "exact_sets": exact, "segments": len(segments),
            "segments_explained": sum(bool(s["explained"]) for s in segments)}


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    if not args.minutes > 0.0 or args.rest < 0.0 or not args.return_s > 0.0:
        msg = "bench recording: --minutes and --return must be > 0, --rest >= 0"
        raise ConfigError(msg)
    workdir = Path(tempfile.mkdtemp(prefix="bench_recording_")) if args.out is None else None
    bag = args.out if args.out is not None else workdir / "recording"
    try:
        started = time.monotonic()
        motions = write_recording(bag, args.minutes, args.rest, args.return_s)
        written_s = time.monotonic() - started
        size = sum(f.stat().st_size for f in bag.iterdir())
        started = time.monotonic()
        done = subprocess.run([sys.executable, "-m", "task_recognition.cli", "analyze", str(bag), "--json"],
                              capture_output=True, text=True)
        wall_s = time.monotonic() - started
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
        if done.returncode != 0:
            print(done.stderr.strip(), file=sys.stderr)
            return done.returncode
        report = json.loads(done.stdout)
    finally:
        if workdir is not None:
            shutil.rmtree(workdir, ignore_errors=True)
    figures = {"minutes": args.minutes, "samples": report["samples"], "bag_mb": size / 1e6,
               "write_s": written_s, "analyze_s": wall_s, "peak_rss_mb": peak_mb, **score(report, motions)}
    if args.json:
        print(json.dumps(figures))
    else:
        print(f"{args.minutes:g} min at {RATE_HZ:g} Hz: bag {size / 1e6:.0f} MB written in {written_s:.0f} s; "
              f"analyze: {wall_s:.0f} s, peak RSS {peak_mb:.0f} MB; {figures['segments']} motions found "
              f"({figures['segments_explained']} explained by the pool), {figures['exact_sets']}/"
              f"{figures['paper_motions']} paper motions with exactly their set")
    return 0
