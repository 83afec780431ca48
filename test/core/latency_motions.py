"""A paper motion and the min-jerk return from its end to its start, between rests, as ``bench latency`` streams
them (the return is no stack of tasks: the pool does not explain it, and its set is chosen by separation)."""

from __future__ import annotations

import numpy as np

from sot_sim.scenarios import load_scenarios, simulate_scenario
from task_recognition.bench.live_stream import min_jerk
from task_recognition.config import config_file
from task_recognition.trajectory import JointTrajectory

RATE_HZ = 200.0


def motion_and_return(scenario: str = "2a") -> tuple[JointTrajectory, JointTrajectory]:
    """Paper motion ``scenario`` simulated at :data:`RATE_HZ`, and its return to half-sitting (1.5 s, 5 samples
    of rest before, 0.5 s after)."""
    scenarios = load_scenarios(config_file("scenarios.yaml"))
    pool = scenarios.load_pool()
    names = list(pool.robot.actuated_joints)
    motion = simulate_scenario(scenarios[scenario], pool, scenarios, rate_hz=RATE_HZ).trajectory(names)
    q0, q_end = motion.positions[0], motion.positions[-1]
    back = np.vstack([np.repeat(q_end[None], 5, axis=0), min_jerk(q_end, q0, int(1.5 * RATE_HZ)),
                      np.repeat(q0[None], int(0.5 * RATE_HZ), axis=0)])
    return motion, JointTrajectory(np.arange(back.shape[0]) / RATE_HZ, names, back, source="return")
