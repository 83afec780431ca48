"""``task-recognition bench batch``: wall time of ``task-recognition batch`` on N bags, 1 worker vs N workers.

Records ``--bags`` simulated bags (the nine paper motions at 2, 2.5, 3, 3.5, 4 s, … in turn, 400–800 samples
each; or all ``--duration`` long: the motion, then the robot at rest) into a temporary directory, then runs
``task-recognition batch`` on them in a fresh process — imports and cluster start included — with ``--jobs 1``
(in-process analysis) and with ``--jobs J`` (a local Dask cluster of J processes), ``--repeat`` pairs in turn
(the speed-up is the median of the pairs': on a shared machine one pair says little), and checks that both
wrote the same rows. The CPU time of all the processes of each run (workers and forkserver included) and the load average of
the machine are reported next to the wall times: on a shared machine they say how much of the figure is the machine.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .live import cpu_seconds, proc_stat, process_tree

DURATIONS_S = (2.0, 2.5, 3.0, 3.5, 4.0)


def record_bags(out: Path, count: int, durations_s: tuple[float, ...] = DURATIONS_S) -> list[Path]:
    """``count`` bags: every paper scenario at each of ``durations_s`` in turn."""
    from sot_sim.record_all import record
    from sot_sim.scenarios import load_scenarios

    from ..config import config_file

    ids = load_scenarios(config_file("scenarios.yaml")).ids
    paths: list[Path] = []
    for k, duration in enumerate(durations_s * (count // (len(ids) * len(durations_s)) + 1)):
        wanted = ids[: count - len(paths)]
        if not wanted:
            break
        paths += [bag.path for bag in record(wanted, out / f"set{k}_{duration:g}s", duration_s=duration)]
    return paths


BUSY_CPU_S = 0.1  # a worker that has used this much CPU is in its first task (its own start uses ~0.05 CPU-s)


def _role(pid: int, main_pid: int, roles: dict[int, str]) -> str:
    """What a process of the run is: the batch itself, its multiprocessing forkserver or resource tracker, or a
    Dask worker (forked by the forkserver: same command line, the forkserver's parent id); ``roles``: those of
    the processes already seen."""
    if pid == main_pid:
        return "main"
    try:
        parent = int(proc_stat(pid)[1])
        command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except (OSError, IndexError, ValueError):
        return "gone"
    if roles.get(parent) == "forkserver":
        return "worker"
    for role in ("forkserver", "resource_tracker"):
        if f"multiprocessing.{role}" in command:
            return role
    return "other"


def timed_batch(bags: Path, out: Path, jobs: int) -> dict:
    """``task-recognition batch`` in a fresh process, as a user runs it (imports and cluster start included).

    CPU time: of every process of the run's tree (looked for every 0.5 s), read from ``/proc`` every 0.1 s (the
    last reading of each process counts: up to 0.1 s of a process's end can be missed). Not
    ``getrusage(RUSAGE_CHILDREN)``: the Dask workers are children of the multiprocessing forkserver, which
    nobody waits for. Per process (``by_process``): its role, CPU, and the critical path's marks, to 0.1 s:
    ``busy_from_s`` when it had used ``BUSY_CPU_S`` (for a worker: in its first task), ``busy_until_s`` its last
    CPU increase (a worker: its last task's end), both from the start of the run.
    """
    load_before = os.getloadavg()
    start = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-m", "task_recognition.cli", "batch", str(bags), "--out", str(out),
                              "--jobs", str(jobs), "--quiet"], stdout=subprocess.DEVNULL)
    seen: dict[int, dict] = {}
    tree: list[int] = []
    for tick in itertools.count():
        if child.poll() is not None:
            break
        if tick % 5 == 0:  # a scan of /proc costs ~5 ms: not every reading
            tree = process_tree(child.pid)
        now = time.perf_counter() - start
        for pid in tree:
            seconds = cpu_seconds([pid])
            if seconds <= 0.0:  # the process has gone
                continue
            if pid not in seen:  # the tree lists parents before children: a worker's forkserver is known
                roles = {p: e["role"] for p, e in seen.items()}
                seen[pid] = {"role": _role(pid, child.pid, roles), "cpu_s": 0.0, "busy_from_s": None, "busy_until_s": None}
            entry = seen[pid]
            if seconds > entry["cpu_s"]:
                entry["busy_until_s"] = round(now, 2)
                if entry["busy_from_s"] is None and seconds >= BUSY_CPU_S:
                    entry["busy_from_s"] = round(now, 2)
            entry["cpu_s"] = seconds
        time.sleep(0.1)
    elapsed = time.perf_counter() - start
    return {"jobs": jobs, "elapsed_s": elapsed, "cpu_s": sum(e["cpu_s"] for e in seen.values()), "processes": len(seen),
            "by_process": sorted(seen.values(), key=lambda e: e["role"]), "exit_code": child.returncode,
            "load_before": load_before[0], "load_after": os.getloadavg()[0]}


def _workers_busy(run: dict) -> str:
    """``from–until`` of a cluster run's workers: the first one's first task start, the last one's last task end [s]."""
    workers = [e for e in run["by_process"] if e["role"] == "worker" and e["busy_from_s"] is not None]
    if not workers:  # the in-process run: its analyses start after its imports, which the CPU does not tell
        return "-"
    return f"{min(e['busy_from_s'] for e in workers):.1f}–{max(e['busy_until_s'] for e in workers):.1f}"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="task-recognition bench batch", description=__doc__.splitlines()[0])
    parser.add_argument("--bags", type=int, default=40, help="number of bags (default: %(default)s)")
    parser.add_argument("--jobs", type=int, default=2, help="workers of the parallel run (default: %(default)s)")
    parser.add_argument("--duration", type=float, default=None,
                        help="length of every recording [s] (default: 2, 2.5, 3, 3.5, 4 s in turn)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="pairs of runs (1 worker, then J), alternated; the speed-up is the median of the pairs' "
                             "(default: %(default)s)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.bags < 1 or args.jobs < 2 or args.repeat < 1:
        raise ConfigError("bench batch: --bags and --repeat must be >= 1 and --jobs >= 2")
    runs, speedups, same = [], [], True
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        root = Path(tmp)
        bags = record_bags(root / "bags", args.bags, DURATIONS_S if args.duration is None else (args.duration,))
        for _ in range(args.repeat):
            serial = timed_batch(root / "bags", root / "serial.csv", 1)
            parallel = timed_batch(root / "bags", root / "parallel.csv", args.jobs)
            same &= (root / "serial.csv").read_text() == (root / "parallel.csv").read_text()
            rows = len((root / "serial.csv").read_text().splitlines()) - 1
            for path in (root / "serial.csv", root / "parallel.csv"):
                path.unlink()
            runs += [serial, parallel]
            speedups.append(serial["elapsed_s"] / parallel["elapsed_s"])
    report = {"bags": len(bags), "duration_s": args.duration, "rows": rows, "identical_rows": same, "runs": runs,
              "speedups": speedups, "speedup": float(np.median(speedups)), "cpus": os.cpu_count()}
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(f"{report['bags']} bags, {rows} rows, rows identical: {'yes' if same else 'NO'}")
        print("| workers | wall time [s] | CPU time, all processes [s] | busy from–until [s] | load average before / after |")
        print("|---|---|---|---|---|")
        for run in report["runs"]:
            label = "1 (in-process)" if run["jobs"] == 1 else f"{run['jobs']} (local Dask cluster, start included)"
            print(f"| {label} | {run['elapsed_s']:.1f} | {run['cpu_s']:.1f} | {_workers_busy(run)} | "
                  f"{run['load_before']:.1f} / {run['load_after']:.1f} |")
        pairs = f" (median of {', '.join(f'{v:.2f}' for v in speedups)})" if len(speedups) > 1 else ""
        print(f"speed-up {report['speedup']:.2f}x{pairs} on {report['cpus']} CPUs")
    return 0 if same else 1
