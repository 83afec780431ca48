"""The noise floor read from the data (issue 9): what publish rates, smoothing and quantised encoders add to the
threshold ε, velocity bounds held for a single step, and the gazed point of a non-exponential gaze task
(:mod:`task_recognition.reverse_control.discretisation`, ``.bounds``, ``.gaze_point``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sot_sim.scenarios import load_scenarios, simulate_scenario
from task_recognition.bench.families import MotionSpec, load_family
from scipy.signal import savgol_filter

from task_recognition.motion import (
    NOISELESS_SIGMA_RAD,
    SMOOTHING_ORDER,
    Motion,
    encoder_quanta,
    estimate_position_noise,
    filter_gains,
    prepare_motion,
)
from task_recognition.pool import TaskPool
from task_recognition.reverse_control import recognize
from task_recognition.reverse_control.bounds import at_bounds, joint_bounds
from task_recognition.reverse_control.discretisation import VelocityErrors, quantisation_error, step_change, velocity_errors
from task_recognition.reverse_control.noise_floor import EXPLAINED_TOLERANCE, NUMERICAL_FLOOR, ROUND_OFF_FLOOR, NoiseFloor
from task_recognition.reverse_control.row_space import RowSpace
from task_recognition.trajectory import JointTrajectory


def _motion(pool: TaskPool, velocities: np.ndarray) -> Motion:
    n, nv = velocities.shape
    q = np.tile(pool.robot.q_reference, (n, 1))
    zeros = np.zeros(nv)
    return Motion(np.arange(n) * 0.005, np.full(n, 0.005), q, velocities, zeros, np.zeros((nv, nv)), False)


def _bench_motion(pool: TaskPool, family: str, index: int):
    """Motion ``index`` of ``family`` on the tuning seed 0."""
    return load_family(family).build(MotionSpec(family, f"{family} {index:03d}", 0, {"index": index}), pool)


def test_encoder_grid_is_read_per_joint_and_float_columns_have_none():
    """Columns whose changes are whole multiples of their smallest change are on a grid of that count."""
    rng = np.random.default_rng(0)
    quantum = 2 * np.pi / 2**17
    smooth = np.cumsum(rng.normal(scale=1e-3, size=(200, 3)), axis=0)
    positions = smooth.copy()
    positions[:, :2] = np.round(smooth[:, :2] / quantum) * quantum
    quanta = encoder_quanta(JointTrajectory(np.arange(200) * 0.005, ["a", "b", "c"], positions))
    assert quanta[:2] == pytest.approx([quantum, quantum], rel=1e-9) and quanta[2] == 0.0


def test_first_sample_of_exact_data_gets_the_forward_change():
    """δ_0 is the forward change (q̇_1 − q̇_0)/2: the first step has no earlier one, and is not free of error."""
    v = np.arange(12.0).reshape(4, 3) ** 2
    delta = step_change(Motion(np.arange(4.0), np.ones(4), np.zeros((4, 3)), v, np.zeros(3), np.zeros((3, 3)), False))
    assert delta[0] == pytest.approx(0.5 * (v[1] - v[0])) and delta[2] == pytest.approx(0.5 * (v[2] - v[1]))


def test_a_velocity_jump_at_the_first_step_is_not_counted_as_the_first_samples_error():
    """Where a bound takes hold over the first step, the jump between the first two samples is a kink, not an
    error of the forward difference: δ_0 is the smaller of the first two forward changes. Without a bound
    changing hold, the first sample keeps its forward change (a stiff start published below the control rate
    errs by it); the same at the last sample."""
    smooth = np.outer(np.exp(-0.1 * np.arange(6.0)), [1.0, 2.0, 3.0])
    kinked = smooth.copy()
    kinked[0] += 10.0
    bounded = np.zeros((6, 3), dtype=bool)
    bounded[1:, 2] = True  # coordinate 2 bounded from the second sample on
    motion = Motion(np.arange(6.0), np.ones(6), np.zeros((6, 3)), kinked, np.zeros(3), np.zeros((3, 3)), False)
    assert step_change(motion, bounded)[0] == pytest.approx(0.5 * (smooth[2] - smooth[1]))
    assert step_change(motion)[0] == pytest.approx(0.5 * (kinked[1] - kinked[0]))
    assert step_change(motion, bounded)[-1] == pytest.approx(0.5 * (smooth[5] - smooth[4]))


def test_a_task_that_explains_only_the_datas_systematic_error_is_not_significant():
    """A residual that is a systematic velocity error of the data (here δ of exact data, which overestimates
    it) loses at most the error's part in a new task's rows when that task is added: above the white-noise
    level (here none), yet not significant; the same rows taking a motion ten times the error are."""
    t, nv = 50, 4
    rng = np.random.default_rng(3)
    error = 1e-3 * rng.normal(size=(t, nv))
    weights = np.full(t, 0.01)
    rows = np.zeros((t, 1, nv))
    rows[:, 0, 0] = 1.0  # the candidate's row: coordinate 0
    noise = NoiseFloor(weights, np.zeros((nv, nv)), 0.0, 0.0, None, VelocityErrors(error[None], np.zeros(1)))
    for scale, expected in ((0.9, False), (10.0, True)):
        residual = error.copy()
        residual[:, 0] *= scale
        without = RowSpace(residual, weights)
        with_rows = without.added(rows)
        reduction = without.residual_norm() - with_rows.residual_norm()
        assert noise.significant(reduction, 1)  # above the noise (here none) alone
        assert noise.significant(reduction, 1, noise.errors_taken(without, with_rows, 1)) is expected
        assert noise.errors_taken(without, with_rows, 1) <= noise.error_bound()


def test_a_sample_at_rest_has_no_discretisation_error():
    """A motionless step is exact, also at the first sample: the forward change of a robot at rest until a task
    enters is the task's onset jump, not an error of the forward difference."""
    v = np.vstack([np.zeros((1, 3)), np.outer(np.exp(-np.arange(5.0)), [1.0, 2.0, 3.0])])
    delta = step_change(Motion(np.arange(6.0), np.ones(6), np.zeros((6, 3)), v, np.zeros(3), np.zeros((3, 3)), False))
    assert not delta[0].any() and delta[2] == pytest.approx(0.5 * (v[3] - v[2]))


def test_a_motion_that_starts_after_a_long_rest_keeps_its_noise_floor_and_its_tasks(pool: TaskPool):
    """Paper motion 2a after 1.4 s of exact rest (the rest is one control step of weight 1.4 s): ε stays a small
    share of the motion and the true set is found. Before, δ_0 × 1.4 s (the onset jump) made ε larger than the
    whole motion, nothing was selected, and the empty set was reported as explained (switch family, seed 1)."""
    motion = load_family("paper").build(MotionSpec("paper", "motion 2a", 0, {"scenario": "2a"}), pool)
    tr = motion.trajectory
    rest = np.arange(1, 281) * 0.005
    times = np.concatenate([tr.times_s[:1], tr.times_s[0] + rest, tr.times_s[1:] + rest[-1]])
    positions = np.vstack([np.repeat(tr.positions[:1], 281, axis=0), tr.positions[1:]])
    bases = None if tr.base_poses is None else np.vstack([np.repeat(tr.base_poses[:1], 281, axis=0), tr.base_poses[1:]])
    result = recognize(JointTrajectory(times, list(tr.joint_names), positions, bases, source="2a after rest"), pool)
    assert result.epsilon < 1e-3 * result.motion_norm
    assert sorted(result.names) == sorted(motion.truth) and result.explained


def test_quantised_encoders_add_an_error_term_that_float_encoders_do_not(pool: TaskPool):
    """Smoothed data: smoothing-bias and held-velocity-offset terms always, a quantisation term only for encoders
    on a grid."""
    quantised = _bench_motion(pool, "quantised", 9).trajectory
    motion = prepare_motion(quantised, pool.robot, pool.support.frame_id)
    assert motion.smoothed and motion.smoothing_window > 0
    error = quantisation_error(quantised, motion, pool.robot, pool.support.frame_id)
    assert error is not None and error.shape == motion.velocities.shape and np.any(error != 0.0)
    assert velocity_errors(quantised, motion, pool.robot, pool.support.frame_id).fields.shape[0] == 3
    noisy = JointTrajectory(quantised.times_s, quantised.joint_names,
                            quantised.positions + np.random.default_rng(1).normal(scale=1e-5, size=quantised.positions.shape))
    noisy_motion = prepare_motion(noisy, pool.robot, pool.support.frame_id)
    assert quantisation_error(noisy, noisy_motion, pool.robot, pool.support.frame_id) is None
    assert velocity_errors(noisy, noisy_motion, pool.robot, pool.support.frame_id).fields.shape[0] == 2


@pytest.mark.parametrize("index", [4, 41])
def test_quantised_encoders_do_not_make_the_recognizer_invent_tasks(pool: TaskPool, index: int):
    """Pink motions read through 2^17-count encoders give the true set (tuning seed 0; motion 4: right_screw for
    right_grab before the quantisation error joined ε; motion 41: +chest +com, "explained", before the
    held-velocity offset of the stiff start joined ε)."""
    motion = _bench_motion(pool, "quantised", index)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == sorted(motion.truth) and result.explained


def test_a_velocity_bound_held_for_single_steps_of_several_joints_is_found(pool: TaskPool):
    """Three joints at the same share of their URDF velocity limits, each at one sample only, are at a bound;
    free joints reaching different peak shares are not."""
    robot = pool.robot
    limits = np.asarray(robot.model.velocityLimit)
    joints = [robot.model.joints[robot.model.getJointId(n)].idx_v for n in robot.controlled_joints[:5]]
    t = np.linspace(0.0, 1.0, 201)
    v = np.zeros((201, robot.nv))
    for k, iv in enumerate(joints):
        v[:, iv] = limits[iv] * (0.05 + 0.02 * k) * np.sin(np.pi * t * (1.0 + 0.1 * k))  # free: distinct peaks
    assert not at_bounds(_motion(pool, v), robot).any()
    for k, iv in enumerate(joints[:3]):
        v[40 + 30 * k, iv] = 0.15 * limits[iv]  # a bound at 15 % of the URDF's limit, one step each
    bounded = at_bounds(_motion(pool, v), robot)
    assert sorted(zip(*np.nonzero(bounded))) == [(40 + 30 * k, iv) for k, iv in enumerate(joints[:3])]


def test_a_joint_chattering_between_its_velocity_bounds_is_bounded_between_them(pool: TaskPool):
    """A joint that no task determines, driven from one velocity bound to the other at each step, and short of
    the bound at one odd sample (pink+limits, seed 0, motion 17: arm_left_5), is at a bound at that sample too;
    the same value after the chatter has ended (no reversal from a bound) is not."""
    robot = pool.robot
    limits = np.asarray(robot.model.velocityLimit)
    iv = robot.model.joints[robot.model.getJointId(robot.controlled_joints[0])].idx_v
    v = np.zeros((40, robot.nv))
    v[:20, iv] = 0.15 * limits[iv] * (-1.0) ** np.arange(20)
    v[9, iv] = -0.1 * limits[iv]  # between +0.15 at samples 8 and 10
    v[30, iv] = -0.1 * limits[iv]  # free, after the chatter
    bounded = at_bounds(_motion(pool, v), robot)
    assert bounded[:20, iv].all() and not bounded[20:, iv].any()


def test_a_joint_short_of_its_bound_for_one_sample_between_two_at_it_is_at_it_without_a_side(pool: TaskPool):
    """In a chatter the velocity may fall short of its bound at one sample without reversing (pink+limits, seed 0,
    motion 019): that sample is at the bound, with no side; the samples at the bound have the velocity's side."""
    robot = pool.robot
    limits = np.asarray(robot.model.velocityLimit)
    iv = robot.model.joints[robot.model.getJointId(robot.controlled_joints[0])].idx_v
    v = np.zeros((20, robot.nv))
    v[:10, iv] = -0.15 * limits[iv]
    v[5, iv] = -0.12 * limits[iv]
    bounds = joint_bounds(_motion(pool, v), robot)
    assert bounds.active[:10, iv].all() and not bounds.active[10:, iv].any()
    assert bounds.side[5, iv] == 0 and set(bounds.side[[0, 1, 2, 3, 4, 6, 7, 8, 9], iv]) == {-1}


@pytest.mark.parametrize("limit_side", [1, -1])
def test_a_damped_approach_to_a_position_limit_is_at_the_limit_from_its_first_step(pool: TaskPool, limit_side: int):
    """A damped position limit (Δq ≤ γ (q_max − q), pink's ConfigurationLimit: γ = 0.5) holds a joint from several
    times POSITION_BOUND_RAD away: the distance halves at every step, to round-off (pink+limits, seed 0, motion
    009: the first such step, 3.7 mm away, was not found, and the true set could not explain the side of its
    bounds there). The steps of the approach are at the limit, with its side; the free motion before is not."""
    robot = pool.robot
    model = robot.model
    jid = model.getJointId(robot.controlled_joints[0])
    iq, iv = model.joints[jid].idx_q, model.joints[jid].idx_v
    limit = model.upperPositionLimit[iq] if limit_side > 0 else model.lowerPositionLimit[iq]
    distance = np.concatenate([0.03 - 0.001 * np.arange(20), 0.0081 * 0.5 ** np.arange(8)])  # free, then damped
    q = np.tile(robot.q_reference, (distance.size, 1))
    q[:, iq] = limit - limit_side * distance
    v = np.zeros((distance.size, robot.nv))
    v[:-1, iv] = np.diff(q[:, iq]) / 0.005
    motion = Motion(np.arange(distance.size) * 0.005, np.full(distance.size, 0.005), q, v, np.zeros(robot.nv),
                    np.zeros((robot.nv, robot.nv)), False)
    bounds = joint_bounds(motion, robot)
    assert list(np.flatnonzero(bounds.active[:, iv])) == list(range(20, distance.size))
    assert set(bounds.side[20:, iv]) == {limit_side}


def test_velocity_bounds_chattering_in_the_null_space_of_the_tasks_do_not_make_the_recognizer_invent_tasks(pool: TaskPool):
    """Tuning seed 0, pink+limits motion 17: four left-arm joints chatter between their velocity bounds; at the odd
    samples where one ended short of its bound, the true set left it unexplained, and left_screw (which moves it)
    was reported for left_grab, "explained"."""
    motion = _bench_motion(pool, "pink+limits", 17)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == sorted(motion.truth)


def test_exact_data_with_kinks_on_four_fifths_of_the_samples_are_exact():
    """A coordinate whose velocity kinks at every step for the first four fifths of the motion (a joint chattering
    between its bounds, or one whose QP active set changes at each step) and is smooth after: the data are exact
    (the quietest tenth of the residuals is at round-off), white noise of 1e-5 rad is not."""
    t = np.arange(300) * 0.005
    xi = np.stack([np.sin(t), 0.3 * t**2], axis=1)
    chatter = np.zeros(300)
    chatter[1:240] = np.cumsum(0.2 * (-1.0) ** np.arange(239)) * 0.005  # over 240 samples, then a smooth motion
    chatter[240:] = chatter[239]
    xi[:, 1] += chatter
    assert np.max(estimate_position_noise(xi).quiet_sigma) < NOISELESS_SIGMA_RAD
    noisy = xi + np.random.default_rng(0).normal(scale=1e-5, size=xi.shape)
    assert np.min(estimate_position_noise(noisy).quiet_sigma) > 10 * NOISELESS_SIGMA_RAD


def test_exact_data_with_kinks_at_every_step_along_few_directions_are_exact():
    """Kinks at every sample of every coordinate, along two directions (two joints chattering between their bounds
    and the controller's response to them): the residual of the noise fit is of rank two, the data are exact;
    white noise of 1e-5 rad on the same coordinates is not."""
    t = np.arange(300) * 0.005
    xi = np.outer(np.sin(t), np.linspace(0.1, 1.0, 8))
    first = np.cumsum(0.2 * (-1.0) ** np.arange(300)) * 0.005
    second = np.cumsum(0.1 * np.where(np.arange(300) % 3 == 0, 2.0, -1.0)) * 0.005
    xi += np.outer(first, [0.0, 1.0, 0.5, -0.2, 0.0, 0.1, 0.0, 0.3]) + np.outer(second, [1.0, 0.0, 0.0, 0.4, 0.2, 0.0, -0.3, 0.0])
    assert np.max(estimate_position_noise(xi).quiet_sigma) < NOISELESS_SIGMA_RAD
    noisy = xi + np.random.default_rng(1).normal(scale=1e-5, size=xi.shape)
    assert np.min(estimate_position_noise(noisy).quiet_sigma) > 10 * NOISELESS_SIGMA_RAD


@pytest.mark.parametrize("index", [35, 29])
def test_pink_motion_with_bounds_changing_at_most_steps_is_analysed_as_exact(pool: TaskPool, index: int):
    """Tuning seed 0, pink+limits motions 35 and 29: bounds take and release hold at most control steps (kinks on
    more than three quarters, and all but 0.3 %, of some coordinates' samples). They were read as noisy, smoothed
    — joints past their limits, speeds at twice pink's velocity bound — and not explained; as exact data
    (forward differences) no speed is above the bound."""
    from task_recognition.bench.controller_families import VELOCITY_LIMIT_SCALE

    bench = _bench_motion(pool, "pink+limits", index)
    motion = prepare_motion(bench.trajectory, pool.robot, pool.support.frame_id)
    assert not motion.smoothed
    robot = pool.robot
    limits = np.asarray(robot.model.velocityLimit)
    bounded = (robot.controlled_mask > 0) & (limits < 1e30)
    bounded[:6] = False  # the free flyer
    assert np.max(np.abs(motion.velocities[:, bounded]) / (limits[bounded] * VELOCITY_LIMIT_SCALE)) <= 1.0 + 1e-9


def test_a_minimum_jerk_gaze_is_found_as_gaze_not_as_head(pool: TaskPool):
    """Tuning seed 0, min-jerk motion 17 (chest and a gaze following a minimum-jerk reference): its image path is
    straight but not exponential; the gazed point is found on the last optical axis and the set is exact (it was
    read as head when the point came from the exponential fit alone)."""
    motion = _bench_motion(pool, "min-jerk", 17)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == ["chest", "gaze"] == sorted(motion.truth)
    gaze = next(t for t in result.tasks if t.name == "gaze")
    assert np.linalg.norm(np.asarray(gaze.gazed_point) - motion.truth_targets["gaze"][:3]) < 1e-3


def test_a_gazed_point_refined_on_the_way_is_tried_again_before_the_selection_stops(pool: TaskPool):
    """Seed 1, min-jerk motion 7 (both grabs and a gaze following a minimum-jerk reference): the exponential fit
    puts the gazed point 4.4e6 m away and its image path is straight to 3e-9, so the refinement starts far off.
    Pruning refines the point while trying head → gaze; it found the true point only on its last try (with the
    servo lag in the fit), and the selection used to stop there: head, explained. A pruning pass that refines a
    gazed point without changing the set runs again, and the substitution is made with the point it found."""
    motion = load_family("min-jerk").build(MotionSpec("min-jerk", "min-jerk 007", 1, {"index": 7}), pool)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == ["gaze", "left_grab", "right_grab"] == sorted(motion.truth)
    gaze = next(t for t in result.tasks if t.name == "gaze")
    assert np.linalg.norm(np.asarray(gaze.gazed_point) - motion.truth_targets["gaze"][:3]) < 1e-3


def test_a_gazed_point_refined_in_another_set_does_not_stand_for_the_estimate(pool: TaskPool):
    """Seed 0, pink + limits motion 0 (truth chest, com, gaze and both grabs; joints at bounds): with the servo lag
    in the fit, forward selection takes head; trying head → gaze without chest refines the gazed point to absorb
    chest's motion (to (3.7, 39.7, 11.8) m), and every later try started from there: head kept, explained. The
    refinement also starts from the first estimate, and the better point wins: the true set."""
    motion = _bench_motion(pool, "pink+limits", 0)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == ["chest", "com", "gaze", "left_grab", "right_grab"] == sorted(motion.truth)


def test_on_exact_data_the_verdict_is_epsilon_and_on_noisy_data_it_is_tighter():
    """``explains`` is ``residual <= ε`` when there is no noise (exact data: ε has no margin to tighten); with
    velocity noise, a residual below ε (twice the expected noise) but above EXPLAINED_TOLERANCE (1.15) times the
    expected noise is not explained: it is motion no task was significant on."""
    weights = np.full(100, 0.01)
    exact = NoiseFloor(weights, np.zeros((3, 3)), 0.0, 1e-9, None)
    epsilon = exact.epsilon_of_noise(0.0, 1e-4)
    assert exact.explains(epsilon, 0.0, 1e-4) and not exact.explains(1.0001 * epsilon, 0.0, 1e-4)
    noisy = NoiseFloor(weights, np.eye(3) * 1e-3, 1e-3, 1e-9, None, smoothed=True)
    expected = 1e-3 + 1e-9
    above = (EXPLAINED_TOLERANCE + 0.05) * expected
    assert noisy.explains((EXPLAINED_TOLERANCE - 0.05) * expected, 1e-3) and not noisy.explains(above, 1e-3)
    assert above < noisy.epsilon_of_noise(1e-3)  # below ε: the old verdict said "explained"
    assert NoiseFloor(weights, np.eye(3) * 1e-3, 1e-3, 1e-9, 5e-3, smoothed=True).explains(4e-3, 1e-3)  # the user's ε


def test_a_task_missed_below_the_noise_floor_of_mocap_data_is_not_reported_explained(pool: TaskPool):
    """Mocap random stack 008 (tuning seed 0, 0.5 mm / 0.25°): right_screw and two_feet each explain less than
    ε, so selection stops at {chest, gaze}; what those leave is 1.22 times the noise expected (1.35 before the
    velocity noise of the smoothing's edge rows was counted), above the verdict's tolerance, so the result
    must say the motion is not explained (it was reported explained with two tasks missing)."""
    family = load_family("mocap")
    spec = next(s for s in family.specs(9, 0) if s.name == "random 008" and s.params["level"] == [0.0005, 0.25])
    motion = family.build(spec, pool)
    result = recognize(motion.trajectory, pool)
    assert set(result.names) < set(motion.truth)
    assert not result.explained
    # below ε on every sample: not a set explained between the selection samples only (no re-selection, no such warning)
    assert result.final_residual <= result.epsilon
    assert not any("between the selection samples" in w for w in result.warnings), result.warnings


@pytest.fixture(scope="module")
def mocap_seed_1() -> dict:
    """The default-level mocap specs of the first 13 random stacks of seed 1, by name (drawing them simulates
    each stack once: ~17 s)."""
    family = load_family("mocap")
    return {s.name: s for s in family.specs(13, 1) if s.params["level"] == [0.0005, 0.25]}


def test_on_noisy_data_a_task_whose_motion_the_gazed_point_took_up_is_found(pool: TaskPool, mocap_seed_1: dict):
    """Mocap random stack 006 (seed 1): {com, gaze}. With the gazed point fitted for {gaze} alone, CoM explains
    0.9 times its significance threshold, and the selection stopped at {gaze}, 1.41 times the expected noise
    (flagged). The set's residual is above the verdict's tolerance, so the selection goes on; measured with the
    gazed point refined for {gaze, com}, as a gaze task's own gain is, CoM explains 1.4 times its threshold. The
    set was reached past one below ε that the verdict flagged, so it is not reported explained either."""
    motion = load_family("mocap").build(mocap_seed_1["random 006"], pool)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == sorted(motion.truth) == ["com", "gaze"]
    assert not result.explained
    assert any("selected past a set" in w for w in result.warnings), result.warnings


def test_on_noisy_data_a_significant_task_is_added_when_the_one_that_explains_most_is_not(pool: TaskPool, mocap_seed_1: dict):
    """Mocap random stack 012 (seed 1): six tasks, four of them small. The task of largest explained motion
    (6-dimensional) was not significant above its dimensions' noise and the data's errors, and forward selection
    stopped there, although a 3-dimensional one that explains less was significant: the selection ended in
    separation with {chest, gaze}. Trying the next tasks in turn gives five of the six (two_feet, 1.03 times its
    threshold, stayed below the noise), and all six since the velocity noise of the smoothing's edges is counted
    (significance 3 times the noise of a task's dimensions, not 4 times the centre filter's ~1.4 times less) —
    not explained (reached past a set the verdict flagged), and without a separation warning."""
    motion = load_family("mocap").build(mocap_seed_1["random 012"], pool)
    result = recognize(motion.trajectory, pool)
    assert set(motion.truth) - {"two_feet"} <= set(result.names) <= set(motion.truth)
    assert not result.explained
    assert not any("separation" in w for w in result.warnings), result.warnings


@pytest.mark.parametrize(("window", "samples"), [(7, 30), (81, 467), (81, 82), (161, 400)])
def test_filter_gains_are_the_row_norms_of_the_smoothing_filter_edges_included(window: int, samples: int):
    """filter_gains gives, at every sample, Σ_s F_ts² of scipy's Savitzky–Golay filter (mode "interp") — read here
    from the filter applied to the identity — for the first derivative, the second, and the difference of two
    windows (the smoothing-bias field); within half a window of either end these are several times the centre's."""
    wider = min(2 * window - 1, samples if samples % 2 else samples - 1)
    for terms in (((1.0, window, 1),), ((0.5, window, 2),), ((1.0, wider, 1), (-1.0, window, 1))):
        response = sum(f * savgol_filter(np.eye(samples), w, SMOOTHING_ORDER, deriv=d, axis=0, mode="interp")
                       for f, w, d in terms)
        exact = np.sum(response**2, axis=1)
        if not exact.any():  # the two windows are one (too few samples to double it)
            continue
        assert filter_gains(terms, samples) == pytest.approx(exact, rel=1e-8)
    first = filter_gains(((1.0, window, 1),), samples)
    assert first[0] > 5.0 * first[samples // 2]


def test_the_noise_floor_counts_the_velocity_noise_of_the_smoothing_edges(pool: TaskPool):
    """A joint ramp (no smoothing bias: a cubic fits it exactly) with white position noise, prepared as mocap
    data: the velocity error's energy is the complement noise of the whole tangent space within its sampling
    spread (161-sample window on 500 samples). Counted with the centre filter only it is ~1.4-1.8 times less
    (mocap seed 2, random 033: 1.42)."""
    robot = pool.robot
    names = list(robot.actuated_joints)
    rng = np.random.default_rng(0)
    n, period = 500, 0.005
    times = np.arange(n) * period
    q0 = robot.q_reference[robot.joint_q_indices(names)]
    ramp = np.zeros(len(names))
    arm = [k for k, name in enumerate(names) if name.startswith("arm_right")]
    ramp[arm] = 0.003  # rad/s: the right arm only, slow (the smoothing window is long: its edges weigh)
    clean = q0 + times[:, None] * ramp
    noisy = clean + rng.normal(scale=2e-4, size=clean.shape)
    exact = prepare_motion(JointTrajectory(times, names, clean), robot, pool.support.frame_id)
    motion = prepare_motion(JointTrajectory(times, names, noisy), robot, pool.support.frame_id)
    assert motion.smoothed and not exact.smoothed and motion.smoothing_window >= 41
    error = motion.velocities - np.vstack([exact.velocities, exact.velocities[-1:]])
    energy = float(np.sum(motion.weights_s * np.sum(error**2, axis=1)))
    floor = NoiseFloor.of(motion, None)
    assert floor.complement_noise() == pytest.approx(energy, rel=0.25)  # seeds 0-3: 0.94-1.21
    centre_only = NoiseFloor(motion.weights_s, motion.velocity_noise_cov, 0.0, 0.0, None, smoothed=True)
    assert centre_only.complement_noise() < 0.8 * energy  # seeds 0-3: 0.55-0.71


def test_on_noisy_data_a_substitution_does_not_trade_an_explained_set_for_one_above_the_noise(pool: TaskPool):
    """Mocap random stack 031 (tuning seed 0): {gaze, left_screw, right_grab}, explained (0.9 times the expected
    noise). Replacing left_screw by left_grab leaves 1.9 times the noise: below ε's margin (2), so the completed
    substitution was taken, and the answer was {gaze, left_grab, right_grab}, flagged. A substitution must pass
    the verdict when the set it replaces does."""
    family = load_family("mocap")
    spec = next(s for s in family.specs(32, 0) if s.name == "random 031" and s.params["level"] == [0.0005, 0.25])
    motion = family.build(spec, pool)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == sorted(motion.truth) == ["gaze", "left_screw", "right_grab"]
    assert result.explained


@pytest.mark.parametrize("source", ["paper 2a", "pink+limits 9"])
def test_on_exact_data_neither_the_significance_factor_nor_the_verdict_tolerance_plays_a_part(
    pool: TaskPool, monkeypatch: pytest.MonkeyPatch, source: str
):
    """Exact data have no velocity noise: a task's significance is above round-off and discretisation errors, the
    verdict is ε itself. So NOISE_SIGNIFICANCE and EXPLAINED_TOLERANCE (tuned on mocap) cannot change what exact
    families get: the same result with both set to absurd values (sot_sim paper 2a; pink+limits seed 0 #009, bounds
    and the identifiability search)."""
    from sot_sim.scenarios import load_scenarios, simulate_scenario

    from task_recognition.config import config_file
    from task_recognition.reverse_control import noise_floor

    if source == "paper 2a":
        scenarios = load_scenarios(config_file("scenarios.yaml"))
        trajectory = simulate_scenario(scenarios["2a"], pool, scenarios).trajectory(pool.robot.actuated_joints,
                                                                                    pool.robot.root_nq)
    else:
        trajectory = _bench_motion(pool, "pink+limits", 9).trajectory
    before = recognize(trajectory, pool)
    monkeypatch.setattr(noise_floor, "NOISE_SIGNIFICANCE", 1e6)
    monkeypatch.setattr(noise_floor, "EXPLAINED_TOLERANCE", 1e-6)
    after = recognize(trajectory, pool)
    assert not prepare_motion(trajectory, pool.robot, pool.support.frame_id).smoothed
    assert (after.names, after.explained, after.warnings) == (before.names, before.explained, before.warnings)
    assert (after.final_residual, after.epsilon) == (before.final_residual, before.epsilon)


def _at_position_limit_by_loop(dist: np.ndarray) -> np.ndarray:
    """The definition of bounds._at_position_limit, sample by sample from the end (the loop it replaced)."""
    from task_recognition.reverse_control.bounds import DAMPED_RATIO, POSITION_BOUND_RAD

    near = dist < POSITION_BOUND_RAD
    out = near | np.append(near[1:], near[-1])
    ratio = np.divide(dist[1:], dist[:-1], out=np.full(dist.size - 1, np.nan), where=dist[:-1] > 0.0)
    for t in range(dist.size - 3, -1, -1):
        if out[t + 1] and not out[t] and 0.0 < ratio[t] < 1.0 and abs(ratio[t] - ratio[t + 1]) <= DAMPED_RATIO * ratio[t + 1]:
            out[t] = True
    return out


def _chatter_by_loop(bounded: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The definition of bounds._chatter, sample by sample forward then backward (the loops it replaced)."""
    out = bounded.copy()
    reversed_ = v[1:] * v[:-1] < 0.0
    for t in range(1, out.shape[0]):
        out[t] |= out[t - 1] & reversed_[t - 1]
    for t in range(out.shape[0] - 2, -1, -1):
        out[t] |= out[t + 1] & reversed_[t]
    return out


@pytest.mark.parametrize("seed", range(6))
def test_position_limits_and_chatter_without_loops_are_their_sample_by_sample_definitions(seed: int):
    """bounds._at_position_limit and bounds._chatter find runs without a loop over the samples (speed): on random
    distances to a limit (damped approaches of several lengths, free steps, zero and negative distances; one joint,
    or several as columns) and random velocity signs with bounded samples, they mark exactly the samples their
    loops did."""
    from task_recognition.reverse_control.bounds import POSITION_BOUND_RAD, _at_position_limit, _chatter

    rng = np.random.default_rng(seed)
    for _ in range(20):
        pieces = []
        while sum(p.size for p in pieces) < 60:
            kind = rng.integers(4)
            if kind == 0:  # a damped approach (the same ratio at every step), ending near the limit or not
                pieces.append(rng.uniform(1, 30) * POSITION_BOUND_RAD * rng.uniform(0.3, 0.9) ** np.arange(rng.integers(1, 12)))
            elif kind == 1:
                pieces.append(rng.uniform(-0.1, 5.0, rng.integers(1, 6)) * POSITION_BOUND_RAD)
            elif kind == 2:
                pieces.append(np.zeros(rng.integers(1, 3)))
            else:
                pieces.append(rng.uniform(0.0, 0.05, rng.integers(1, 8)))
        dist = np.concatenate(pieces)[: rng.integers(3, 61)]
        assert np.array_equal(_at_position_limit(dist), _at_position_limit_by_loop(dist))
        columns = np.stack([dist, dist[::-1], rng.permutation(dist)], axis=1)  # several joints at once: each alone
        assert np.array_equal(_at_position_limit(columns), np.stack([_at_position_limit_by_loop(c) for c in columns.T], axis=1))
        v = rng.choice([-1.0, 0.0, 1.0], p=[0.45, 0.1, 0.45], size=(rng.integers(2, 50), 4)) * rng.uniform(0.1, 1.0)
        bounded = rng.random(v.shape) < rng.choice([0.02, 0.1, 0.4])
        assert np.array_equal(_chatter(bounded, v), _chatter_by_loop(bounded, v))


def _two_row_spaces_counted(monkeypatch, rng, weights: np.ndarray, nv: int, method: str):
    """Two row spaces (random rows, 2 and 3 of them, on one random motion of ``weights.size`` samples) and the list
    that NoiseFloor's ``method`` (the computation behind a memoised value) appends each row space it computes for."""
    base = RowSpace(rng.normal(size=(weights.size, nv)), weights)
    spaces = [base.added(rng.normal(size=(weights.size, 2, nv))), base.added(rng.normal(size=(weights.size, 3, nv)))]
    computed, original = [], getattr(NoiseFloor, method)
    monkeypatch.setattr(NoiseFloor, method, lambda self, space: computed.append(space) or original(self, space))
    return spaces, computed


def test_the_error_fields_outside_a_row_space_are_computed_once_per_space_and_are_the_projection(monkeypatch):
    """NoiseFloor.outside_per_sample is asked several times of the same row space by the selection (speed): it is
    computed once per row space, w_t ‖P e_t‖² of each field, whatever a caller does with the array it gets; another
    row space gets its own."""
    rng = np.random.default_rng(5)
    t, nv = 30, 7
    weights = np.full(t, 0.01)
    fields = rng.normal(size=(2, t, nv))
    noise = NoiseFloor(weights, np.zeros((nv, nv)), 0.0, 0.0, None, VelocityErrors(fields, np.zeros(2)))
    spaces, computed = _two_row_spaces_counted(monkeypatch, rng, weights, nv, "_outside_per_sample")
    for space in spaces + spaces:
        out = noise.outside_per_sample(space)
        inside = np.einsum("tnk,ftn->ftk", space.basis, fields)
        np.testing.assert_allclose(out, weights * (np.sum(fields**2, axis=2) - np.sum(inside**2, axis=2)), rtol=1e-12)
        out[:] = -1.0  # the caller's copy
    assert computed == spaces


def test_the_noise_left_in_a_row_space_complement_is_computed_once_per_space_and_is_its_definition(monkeypatch):
    """NoiseFloor.complement_noise is asked several times of the same row space by the selection (its ε, verdict
    and significance tests; mocap05 seed 0, random 000-009: 241 calls, 81 row spaces): it is computed once per row
    space, Σ_t w_t (tr Σ − tr QᵀΣQ); another row space gets its own, and no rows give the whole tangent space's."""
    rng = np.random.default_rng(6)
    t, nv = 30, 7
    weights, noise_weights = np.full(t, 0.01), rng.uniform(0.01, 0.02, t)
    root = rng.normal(size=(nv, nv))
    cov = root @ root.T * 1e-4
    noise = NoiseFloor(weights, cov, 0.0, 0.0, None, noise_weights=noise_weights)
    spaces, computed = _two_row_spaces_counted(monkeypatch, rng, weights, nv, "_complement_noise")
    for space in spaces + spaces:
        inside = np.einsum("tnk,nm,tmk->t", space.basis, cov, space.basis)
        assert noise.complement_noise(space) == pytest.approx(float(np.sum(noise_weights * (np.trace(cov) - inside))),
                                                              rel=1e-12)
    assert computed == spaces
    assert noise.complement_noise() == pytest.approx(float(np.sum(noise_weights) * np.trace(cov)), rel=1e-12)


def test_a_substitution_weighs_the_rows_a_task_adds_against_the_noise_along_them(pool: TaskPool):
    """Mocap 1 mm / 0.5°, seed 1, paper 5b: {chest, com, right_grab, two_feet}. right_screw (right_grab's rows and
    the hand's orientation) was kept over right_grab, explained: its orientation rows explained 3.5-4 times the
    noise of their dimensions counted with the mean σ² of all coordinates, while they lie along the right arm,
    whose velocity noise is 1.29 times that mean. Weighed against the noise the covariance puts along those rows,
    they are not significant, and the substitution gives right_grab."""
    family = load_family("mocap")
    spec = next(s for s in family.specs(0, 1) if s.name == "motion 5b" and s.params["level"] == [0.001, 0.5])
    motion = family.build(spec, pool)
    result = recognize(motion.trajectory, pool)
    assert sorted(result.names) == sorted(motion.truth) == ["chest", "com", "right_grab", "two_feet"]


@pytest.mark.parametrize(("amplitude_rad", "truth_found"), [(1e-4, True), (1e-3, False)])
def test_a_smooth_error_below_the_numerical_floor_but_above_round_off_is_not_reported_explained(
    pool: TaskPool, amplitude_rad: float, truth_found: bool
):
    """Motion 4b (exact, sot_sim) with a smooth bump of 0.1 / 1 mrad on an arm joint that no task of its stack
    moves: 10⁻⁷–10⁻⁶ of the motion that neither the tasks nor the data's errors (δ of forward differences: 1.8·10⁻⁸
    here) account for. The selection stops at the numerical floor (10⁻⁶) — at the true set for 0.1 mrad, with
    ``head`` added for 1 mrad —, and neither is reported explained: the verdict's floor is the round-off of exact
    data (ROUND_OFF_FLOOR). Both were ``explained: true`` before."""
    scenarios = load_scenarios(Path(__file__).resolve().parents[2] / "config" / "scenarios.yaml")
    trajectory = simulate_scenario(scenarios["4b"], pool, scenarios).trajectory(pool.robot.actuated_joints,
                                                                                 pool.robot.root_nq)
    assert recognize(trajectory, pool).explained
    t = trajectory.times_s - trajectory.times_s[0]
    positions = trajectory.positions.copy()
    positions[:, trajectory.joint_names.index("arm_left_4_joint")] += amplitude_rad * 0.5 * (1 - np.cos(2 * np.pi * t / t[-1]))
    result = recognize(replace(trajectory, positions=positions), pool)
    assert (sorted(result.names) == ["com", "left_screw", "two_feet"]) == truth_found
    assert not result.explained
    assert ROUND_OFF_FLOOR < result.unexplained_share < NUMERICAL_FLOOR
    assert result.warnings
