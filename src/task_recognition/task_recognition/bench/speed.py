"""``task-recognition bench speed``: analysis time of a motion vs the time to compute the pool's Jacobians.

The motion is paper motion 2b re-simulated for N samples at 200 Hz (500 by default: 2.5 s); the full 9-task pool
is analysed with the robust method. ``floor_ms`` is the time of :func:`pool_kinematics` alone (every pool
task's Jacobian at every sample); ``pinocchio_floor_ms`` the bare pinocchio pass over the same configurations
(``computeJointJacobians``, ``updateFramePlacements``, ``getFrameJacobian`` of every pool frame,
``jacobianCenterOfMass``) — what is left once no Python surrounds pinocchio. All are medians of repeated runs
in the same process (wall time; ``cpu_ms`` and ``pinocchio_floor_cpu_ms`` are process CPU times, and
``cpu_ratio_to_pinocchio_floor`` their ratio). The growth table repeats this for 250/500/1000/2000 samples.

Each repeat times every quantity once, one after the other, so that all of them see the machine in the same
state: a virtual machine's CPU can run at very different speeds from one minute to the next (on the 2-vCPU
machine of the project, a fixed pure-Python loop takes 8 or 15 ms, and ``recognize`` 57 or 90 ms, in two states
that last tens of seconds), which process CPU time does not see either. ``paired_ratio_to_pinocchio_floor`` is
the median over repeats of each repeat's ratio, and ``reference_ms`` the median time of that fixed loop
(:func:`reference_workload`) with ``reference_spread`` its max/min over the repeats: the state the machine was in,
and whether it changed during the run.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Callable

import numpy as np
import pinocchio as pin

from ..config import config_file
from ..motion import Motion, prepare_motion
from ..pool import TaskPool, load_pool
from ..results import Method
from ..reverse_control import RecognitionOptions, recognize
from ..reverse_control.kinematics import pool_kinematics


def reference_workload() -> None:
    """A fixed pure-Python loop: its time tells how fast the machine runs at the moment (see the module docstring)."""
    total = 0
    for i in range(200_000):
        total += i * i


def reference_ms(repeats: int = 5) -> float:
    """Median wall time [ms] of :func:`reference_workload` over ``repeats`` calls."""
    return float(np.median(_timed({"reference": reference_workload}, repeats)["reference"][:, 0]))


def _timed(functions: dict[str, Callable[[], object]], repeats: int) -> dict[str, np.ndarray]:
    """Wall and CPU times [ms] (repeats, 2) of each of ``functions``, called once each per repeat, in turn."""
    times = {name: np.empty((repeats, 2)) for name in functions}
    for k in range(repeats):
        for name, fn in functions.items():
            wall, cpu = time.perf_counter(), time.process_time()
            fn()
            times[name][k] = (time.perf_counter() - wall) * 1000.0, (time.process_time() - cpu) * 1000.0
    return times


def pool_frames(pool: TaskPool) -> list[int]:
    """Every frame a task of the pool (or its support) reads, once each."""
    frames: set[int] = set()
    for task in [pool.support, *pool.tasks]:
        frames.update(getattr(task, attr) for attr in ("frame_id", "reference_id") if hasattr(task, attr))
    return sorted(frames)


def pinocchio_pass(motion: Motion, pool: TaskPool) -> None:
    """The bare pinocchio pass over the motion's configurations: Jacobians of every pool frame and of the CoM."""
    model = pool.robot.model
    data = model.createData()
    frames = pool_frames(pool)
    local = pin.ReferenceFrame.LOCAL
    for q in motion.configurations:
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for frame in frames:
            pin.getFrameJacobian(model, data, frame, local)
        pin.jacobianCenterOfMass(model, data, q, False)


def measure(samples: int, repeats: int, scenario_id: str, method: Method) -> dict:
    from sot_sim.scenarios import load_scenarios, simulate_scenario

    scenarios = load_scenarios(config_file("scenarios.yaml"))
    pool = load_pool(scenarios.pool_file)
    scenario = scenarios[scenario_id]
    run = simulate_scenario(scenario, pool, scenarios, duration_s=(samples - 1) / scenario.rate_hz)
    trajectory = run.trajectory(pool.robot.actuated_joints, pool.robot.root_nq)
    options = RecognitionOptions(method=method)
    recognize(trajectory, pool, options)  # warm-up
    motion = prepare_motion(trajectory, pool.robot, pool.support.frame_id)
    times = _timed({
        "recognize": lambda: recognize(trajectory, pool, options),
        "pool_kinematics": lambda: pool_kinematics(motion, pool),
        "pinocchio": lambda: pinocchio_pass(motion, pool),
        "reference": reference_workload,
    }, repeats)
    reference = times["reference"][:, 0]
    return {
        "samples": trajectory.n_samples,
        "pool_size": len(pool.tasks),
        "median_ms": float(np.median(times["recognize"][:, 0])),
        "cpu_ms": float(np.median(times["recognize"][:, 1])),
        "floor_ms": float(np.median(times["pool_kinematics"][:, 0])),
        "pinocchio_floor_ms": float(np.median(times["pinocchio"][:, 0])),
        "pinocchio_floor_cpu_ms": float(np.median(times["pinocchio"][:, 1])),
        "paired_ratio_to_pinocchio_floor": float(np.median(times["recognize"][:, 0] / times["pinocchio"][:, 0])),
        "reference_ms": float(np.median(reference)),
        "reference_spread": float(reference.max() / reference.min()),
    }


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="task-recognition bench speed", description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=11)
    parser.add_argument("--scenario", default="2b")
    parser.add_argument("--method", choices=[m.value for m in Method], default=Method.ROBUST.value)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    method = Method(args.method)
    report = measure(args.samples, args.repeats, args.scenario, method)
    report["method"] = method.value
    report["ratio_to_floor"] = report["median_ms"] / report["floor_ms"]
    report["ratio_to_pinocchio_floor"] = report["median_ms"] / report["pinocchio_floor_ms"]
    report["cpu_ratio_to_pinocchio_floor"] = report["cpu_ms"] / report["pinocchio_floor_cpu_ms"]
    report["load_average"] = list(os.getloadavg())
    report["growth"] = [measure(n, max(3, args.repeats // 2), args.scenario, method) for n in (250, 500, 1000, 2000)]
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"{report['samples']} samples, {report['pool_size']} tasks, method {method.value}: median {report['median_ms']:.1f} ms "
          f"(CPU {report['cpu_ms']:.1f} ms), pool_kinematics {report['floor_ms']:.1f} ms, bare pinocchio pass "
          f"{report['pinocchio_floor_ms']:.1f} ms (ratio {report['ratio_to_pinocchio_floor']:.2f}, paired "
          f"{report['paired_ratio_to_pinocchio_floor']:.2f}; CPU: pass {report['pinocchio_floor_cpu_ms']:.1f} ms, ratio "
          f"{report['cpu_ratio_to_pinocchio_floor']:.2f}); reference loop {report['reference_ms']:.1f} ms (max/min "
          f"{report['reference_spread']:.2f}); load average " + " / ".join(f"{x:.2f}" for x in report["load_average"]))
    print("| samples | median [ms] | CPU [ms] | pinocchio pass [ms] | pass CPU [ms] | paired ratio | CPU ms/sample | reference [ms] |")
    print("|---|---|---|---|---|---|---|---|")
    for row in report["growth"]:
        print(f"| {row['samples']} | {row['median_ms']:.1f} | {row['cpu_ms']:.1f} | {row['pinocchio_floor_ms']:.1f} "
              f"| {row['pinocchio_floor_cpu_ms']:.1f} | {row['paired_ratio_to_pinocchio_floor']:.2f} "
              f"| {row['cpu_ms'] / row['samples']:.3f} | {row['reference_ms']:.1f} |")
    return 0
