"""``python -m task_recognition.demo`` (``make demo``): the whole system as separate processes over DDS.

Started, each in its own process group, on a ROS domain of its own with localhost-only discovery:

* ``recognizer`` on ``/joint_states`` (results on ``/recognizer/detected_tasks``);
* the motion-capture chain: ``mocap_sim`` following ``/joint_states`` → ``/mocap/bodies`` → ``mocap_ik`` →
  ``/mocap/joint_states`` → a second ``recognizer`` in namespace ``/mocap`` (``/mocap/recognizer/...``);
* ``task-recognition watch`` on both result topics, printing each detected set beside the ground truth;
* once all of the above are subscribed (checked on the ROS graph), ``sot_sim`` playing scenario 2b.

It ends by itself when both results arrived (or after ``--timeout``), stops every process (SIGINT, then
SIGTERM, then SIGKILL to the process group: nothing is left behind) and exits 0 only if both sets arrived.
Node logs go to a temporary directory, printed at the start and kept when something failed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .processes import NodeProcess as Process
from .processes import node_command, ros_environment

# the mocap chain's relays (mocap_sim, mocap_ik) publish transient_local: their subscribers ask for it, so they get
# what was sent before discovery matched them (nodes/qos.py)
RELAYED = ("-p", "input_durability:=transient_local")


def wait_for_graph(subscribers: dict[str, int], timeout_s: float, processes: list[Process]) -> list[str]:
    """Wait until every topic has its number of subscriptions on the graph; the topics still lacking them."""
    import rclpy

    from .nodes.runner import lacking_subscribers

    rclpy.init(args=[])
    node = rclpy.create_node("demo_graph_probe")
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            lacking = lacking_subscribers(node, subscribers)
            dead = [p.name for p in processes if not p.running()]
            if not lacking or dead or time.monotonic() > deadline:
                return lacking + [f"(process {name} exited)" for name in dead]
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m task_recognition.demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="2b", help="sot_sim scenario (default %(default)s)")
    parser.add_argument("--timeout", type=float, default=50.0, help="give up after this long [s]")
    parser.add_argument("--no-mocap", action="store_true", help="leave out the motion-capture chain")
    parser.add_argument("--keep-logs", action="store_true", help="keep the node logs (else kept only on failure)")
    return parser


def _processes(args: argparse.Namespace, logs: Path, recognizers: list[str]) -> tuple[list[Process], Process, Process]:
    """(the nodes started first, the result watcher, sot_sim) of the demo's graph, logging into ``logs``."""
    mocap = not args.no_mocap
    watch_args = [a for name in recognizers for a in ("--recognizer", name)]
    watch_args += ["--count", str(len(recognizers)), "--timeout", str(args.timeout)]
    background = [Process("recognizer", node_command("task_recognition.nodes.recognizer"), logs / "recognizer.log")]
    if mocap:
        background += [
            Process("mocap recognizer", node_command("task_recognition.nodes.recognizer", "-r", "__ns:=/mocap",
                                                     *RELAYED), logs / "mocap_recognizer.log"),
            Process("mocap_ik", node_command("task_recognition.nodes.mocap_ik", "-r", "__ns:=/mocap",
                                             "-r", "mocap/bodies:=/mocap/bodies", *RELAYED), logs / "mocap_ik.log"),
            Process("mocap_sim", node_command("sot_sim.nodes.mocap_sim_node", "-p", "source:=joint_states"),
                    logs / "mocap_sim.log"),
        ]
    watch = Process("watch", node_command("task_recognition.nodes.watch", args=tuple(watch_args)), logs / "watch.log")
    sot_sim = Process("sot_sim", node_command("sot_sim.nodes.sot_sim_node", "-p", f"scenario:={args.scenario}",
                                              "-p", f"min_subscribers:={2 if mocap else 1}"), logs / "sot_sim.log")
    return background, watch, sot_sim


def _relay_results(watch: Process) -> int:
    """Print the watcher's lines until it exits (after --count results or --timeout); the results counted."""
    results = 0
    for line in watch.popen.stdout:
        line = line.rstrip()
        if line.startswith("[t="):
            results += 1
        print(f"  {line}", flush=True)
    return results


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    env = ros_environment()
    logs = Path(tempfile.mkdtemp(prefix="task_recognition_demo_"))
    mocap = not args.no_mocap
    recognizers = ["/recognizer"] + (["/mocap/recognizer"] if mocap else [])
    background, watch, sot_sim = _processes(args, logs, recognizers)
    processes = [*background, watch, sot_sim]
    print(f"demo: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, localhost discovery; node logs in {logs}")
    print("demo: sot_sim (scenario {}) -> /joint_states -> recognizer{}".format(
        args.scenario, "; /joint_states -> mocap_sim -> /mocap/bodies -> mocap_ik -> /mocap/joint_states -> "
        "/mocap/recognizer" if mocap else ""), flush=True)
    started = time.monotonic()
    ok = False
    try:
        for process in background:
            process.start(env)
        watch.start(env, stdout=subprocess.PIPE)
        needed = {"/joint_states": 2 if mocap else 1, "/recognizer/detected_tasks": 1}
        if mocap:
            needed.update({"/mocap/bodies": 1, "/mocap/joint_states": 1, "/mocap/recognizer/detected_tasks": 1})
        os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
        lacking = wait_for_graph(needed, timeout_s=max(5.0, args.timeout / 2), processes=[*background, watch])
        if lacking:
            print(f"demo: error: nodes not ready after start-up: {', '.join(lacking)}", file=sys.stderr)
            return 1
        print(f"demo: nodes ready after {time.monotonic() - started:.1f} s; starting sot_sim", flush=True)
        sot_sim.start(env)
        if watch.popen is None or watch.popen.stdout is None:
            return 1
        results = _relay_results(watch)
        code = watch.popen.wait()
        ok = code == 0 and results == len(recognizers)
        elapsed = time.monotonic() - started
        if ok:
            print(f"demo: {results} detected task set(s) received in {elapsed:.1f} s")
        else:
            print(f"demo: error: {results} of {len(recognizers)} results after {elapsed:.1f} s", file=sys.stderr)
        return 0 if ok else 1
    except KeyboardInterrupt:
        return 130
    finally:
        for process in reversed(processes):
            process.stop()
        if not ok:
            for process in processes:
                if process.popen is not None:
                    print(f"--- {process.name} ({process.log_path}), last lines:\n{process.tail()}", file=sys.stderr)
        elif not args.keep_logs:
            shutil.rmtree(logs, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
