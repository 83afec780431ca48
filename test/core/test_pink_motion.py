"""Properties of the pink generator (sot_sim.pink_motion) and of the publisher model (sot_sim.sampling)."""

from __future__ import annotations

import numpy as np
import pytest

from sot_sim.pink_motion import PinkMotion, PinkTaskSpec, min_jerk, simulate_pink
from sot_sim.pink_random import PinkMotionOptions, pink_truth, random_pink_motion
from sot_sim.sampling import Interpolation, Sampling, resample
from sot_sim.scenarios import TargetKind, TargetSpec, TaskSpec
from task_recognition.configuration import Configuration
from task_recognition.errors import ConfigError
from task_recognition.pool import TaskPool

RATE_HZ = 200.0


def _task(name: str, gain: float, offset: dict | None, **kwargs) -> PinkTaskSpec:
    target = TargetSpec(TargetKind.HOLD) if offset is None else TargetSpec(TargetKind.RELATIVE, offset=offset)
    return PinkTaskSpec(TaskSpec(name, gain, target), **kwargs)


REACH = {"translation": [0.15, -0.05, 0.1]}


def test_an_uncontested_task_decreases_exponentially_at_its_gain_and_the_sole_stays(pool: TaskPool) -> None:
    """pink's α = λ dt: an uncontested task follows ė = −λ e (eq. 1); the support constraint holds the sole."""
    motion = PinkMotion((_task("right_grab", 3.0, REACH),), duration_s=0.5, rate_hz=RATE_HZ)
    run = simulate_pink(motion, pool)
    e = np.linalg.norm(run.task_errors["right_grab"], axis=1)
    ratio = e[1:] / e[:-1]
    assert np.allclose(ratio, 1.0 - 3.0 / RATE_HZ, atol=2e-3)
    sole0 = Configuration(pool.robot, run.configurations[0]).frame_placement(pool.support.frame_id)
    sole1 = Configuration(pool.robot, run.configurations[-1]).frame_placement(pool.support.frame_id)
    assert np.linalg.norm(sole1.translation - sole0.translation) < 1e-6


def test_posture_task_changes_the_motion_but_is_not_truth(pool: TaskPool) -> None:
    tasks = (_task("right_grab", 3.0, REACH, cost=1.0),)
    plain = simulate_pink(PinkMotion(tasks, 0.5), pool)
    regularised = simulate_pink(PinkMotion(tasks, 0.5, posture_cost=0.1), pool)
    assert np.abs(plain.configurations - regularised.configurations).max() > 1e-3
    truth = pink_truth(regularised, pool)
    assert truth.tasks == ["right_grab"] and truth.gains == {"right_grab": 3.0}


def test_configuration_and_velocity_limits_bound_the_motion(pool: TaskPool) -> None:
    model = pool.robot.model
    tasks = (_task("right_grab", 5.0, {"translation": [0.3, -0.2, 0.3]}),)
    run = simulate_pink(PinkMotion(tasks, 0.5, configuration_limit=True, velocity_limit_scale=0.2), pool)
    q = run.configurations[:, 7:]
    assert np.all(q >= model.lowerPositionLimit[7:] - 1e-9) and np.all(q <= model.upperPositionLimit[7:] + 1e-9)
    assert np.all(np.abs(run.velocities[:, 6:]) <= 0.2 * model.velocityLimit[6:] + 1e-6)
    assert run.limit_samples > 0  # the bounds are active, not merely declared
    free = simulate_pink(PinkMotion(tasks, 0.5), pool)
    assert np.abs(free.velocities[:, 6:]).max(axis=0).max() > (0.2 * model.velocityLimit[6:]).min()


def test_min_jerk_reference_reaches_the_target_smoothly(pool: TaskPool) -> None:
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0 and min_jerk(0.5) == pytest.approx(0.5)
    motion = PinkMotion((_task("right_grab", 20.0, REACH, min_jerk_s=0.6),), duration_s=1.0)
    run = simulate_pink(motion, pool)
    speed = np.linalg.norm(run.velocities[:, 6:], axis=1)
    assert speed[0] < 0.05 * speed.max()  # starts at rest, unlike an exponential
    task = pool["right_grab"]
    task.set_target(task.target_from_list(run.resolved["right_grab"].target))
    start = np.linalg.norm(task.compute_error(Configuration(pool.robot, run.configurations[0])))
    end = np.linalg.norm(task.compute_error(Configuration(pool.robot, run.configurations[-1])))
    assert start == pytest.approx(np.linalg.norm(REACH["translation"])) and end < 1e-3 * start


def test_a_task_added_mid_motion_gives_two_segments_with_their_truth(pool: TaskPool) -> None:
    tasks = (_task("right_grab", 3.0, REACH), _task("gaze", 4.0, {"point": [1.5, -0.3, 1.0]}, start_s=0.4))
    run = simulate_pink(PinkMotion(tasks, 0.8), pool)
    assert run.motion.switch_times_s == [0.4]
    gaze = run.task_errors["gaze"]
    assert np.all(np.isnan(gaze[:80])) and np.all(np.isfinite(gaze[80:]))
    truth = pink_truth(run, pool)
    assert sorted(truth.tasks) == ["gaze", "right_grab"]
    assert truth.segments == [["right_grab"], ["right_grab", "gaze"]]


def test_random_pink_motions_are_reproducible_and_converge(pool: TaskPool) -> None:
    options = PinkMotionOptions(max_tasks=3)
    a = random_pink_motion(np.random.default_rng(5), pool, options)
    b = random_pink_motion(np.random.default_rng(5), pool, options)
    assert a.motion == b.motion and np.array_equal(a.configurations, b.configurations)
    assert a.converged(options.convergence)


# ------------------------------------------------------------------------------------------- sampling


def _pink_trajectory(pool: TaskPool):
    run = simulate_pink(PinkMotion((_task("right_grab", 3.0, REACH), _task("chest", 2.0, None)), 0.5), pool)
    return run, run.trajectory(pool.robot.actuated_joints)


def test_publishing_slower_keeps_control_samples_and_faster_lies_on_the_control_geodesic(pool: TaskPool) -> None:
    run, traj = _pink_trajectory(pool)
    slow = resample(traj, Sampling(rate_hz=100.0))
    assert np.array_equal(slow.positions, traj.positions[::2]) and np.allclose(slow.times_s, traj.times_s[::2])
    fast = resample(traj, Sampling(rate_hz=1000.0))
    assert fast.n_samples == 5 * (traj.n_samples - 1) + 1
    assert np.allclose(fast.positions[::5], traj.positions, atol=1e-12)
    # between control samples the joints move at the applied velocity (constant over the control period)
    dq = np.diff(fast.positions[:10], axis=0) * 1000.0
    assert np.allclose(dq[:5], run.velocities[0, 6:], atol=1e-9)
    assert np.allclose(fast.base_poses[::5], traj.base_poses, atol=1e-12)
    held = resample(traj, Sampling(rate_hz=1000.0, interpolation=Interpolation.HOLD))
    assert np.array_equal(held.positions[1:5], np.repeat(traj.positions[:1], 4, axis=0))


def test_encoders_quantise_to_one_count_and_stamps_jitter_within_bounds(pool: TaskPool) -> None:
    _, traj = _pink_trajectory(pool)
    quantised = resample(traj, Sampling(encoder_counts=2**17))
    quantum = 2 * np.pi / 2**17
    counts = quantised.positions / quantum
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert np.abs(quantised.positions - traj.positions).max() <= quantum / 2 + 1e-12
    jittered = resample(traj, Sampling(jitter_s=1e-3), seed=3)
    offsets = jittered.times_s - traj.times_s
    assert np.abs(offsets).max() <= 1e-3 and np.abs(offsets).max() > 5e-4
    assert np.all(np.diff(jittered.times_s) > 0) and np.array_equal(jittered.positions, traj.positions)
    with pytest.raises(ConfigError, match="jitter_s must be in"):
        resample(traj, Sampling(rate_hz=1000.0, jitter_s=1e-3))
