"""Properties of the reverse-control core: fitting (eq. 8), projection (eq. 4), selection (Alg. 1 / robust)."""

from __future__ import annotations

import numpy as np
import pytest

from sot_sim.scenarios import load_scenarios, simulate_scenario
from task_recognition.motion import estimate_position_noise, prepare_motion
from task_recognition.results import Method
from task_recognition.reverse_control import RecognitionOptions, recognize
from task_recognition.reverse_control.behaviour import fit_behaviour
from task_recognition.reverse_control.candidates import build_candidates
from task_recognition.reverse_control.gaze_point import diverged, estimate_gaze_point
from task_recognition.reverse_control.kinematics import pool_kinematics
from task_recognition.reverse_control.problem import SelectionProblem
from task_recognition.reverse_control import robust
from task_recognition.reverse_control.robust import space_with
from task_recognition.reverse_control.row_space import RowSpace


@pytest.fixture(scope="module")
def scenarios(config_dir_module):
    return load_scenarios(config_dir_module / "scenarios.yaml")


@pytest.fixture(scope="module")
def config_dir_module():
    from pathlib import Path

    return Path(__file__).resolve().parents[2] / "config"


@pytest.fixture(scope="module")
def module_pool(scenarios):
    return scenarios.load_pool()


@pytest.fixture(scope="module")
def runs(scenarios, module_pool):
    """The nine paper motions, simulated once for the module."""
    return {s.id: simulate_scenario(s, module_pool, scenarios) for s in scenarios}


def trajectory_of(run, pool):
    return run.trajectory(pool.robot.actuated_joints, pool.robot.root_nq)


def test_fit_recovers_gain_and_amplitude_of_an_exact_exponential():
    times = np.arange(400) * 0.005
    weights = np.full(times.size, 0.005)
    amplitude = np.array([0.3, -0.1, 0.05])
    edot = np.exp(-2.7 * times)[:, None] * amplitude
    fit = fit_behaviour(edot, times, weights, eta=1e-12)
    assert fit.gain == pytest.approx(2.7, rel=1e-6)
    np.testing.assert_allclose(fit.amplitude, amplitude, rtol=1e-6)
    assert fit.score < 1e-6


def test_fit_score_of_a_motionless_task_is_one_not_zero():
    """A task that does not move gives no evidence: its normalised residue is 1, not 0/0 or 0."""
    times = np.arange(200) * 0.005
    fit = fit_behaviour(np.zeros((200, 3)), times, np.full(200, 0.005), eta=1e-8)
    assert fit.score == pytest.approx(1.0)


def test_fit_score_of_a_non_exponential_motion_is_large():
    times = np.arange(400) * 0.005
    edot = np.sin(2 * np.pi * times)[:, None] * np.array([0.2, 0.1])
    fit = fit_behaviour(edot, times, np.full(400, 0.005), eta=1e-12)
    assert fit.score > 0.5


def test_position_noise_estimate_matches_white_noise_level():
    rng = np.random.default_rng(3)
    t = np.arange(1000) * 0.005
    smooth = np.stack([0.3 * (1 - np.exp(-2 * t)), 0.1 * np.sin(t)], axis=1)
    sigma = 1e-3
    estimate = estimate_position_noise(smooth + rng.normal(0, sigma, smooth.shape)).sigma
    np.testing.assert_allclose(estimate, sigma, rtol=0.15)
    assert np.all(estimate_position_noise(smooth).sigma < 1e-6)


def test_projecting_the_true_set_cancels_the_motion_and_each_projection_decreases_it(runs, module_pool):
    """q̇ lies in the row space of the active tasks (eq. 3): after projecting them all out (eq. 4) nothing is left."""
    pool = module_pool
    run = runs["1"]
    motion = prepare_motion(trajectory_of(run, pool), pool.robot, pool.support.frame_id)
    kin = pool_kinematics(motion, pool)
    truth = [gt.name for gt in run.ground_truth]
    gaze_point = np.array(next(gt.target for gt in run.ground_truth if gt.name == "gaze")[:3])
    space = RowSpace(motion.velocities, motion.weights_s).added(kin.support)
    norms = [space.residual_norm()]
    for name in truth:
        jac = kin.gaze_jacobian(name, gaze_point) if name == "gaze" else kin.jacobians[name]
        space = space.added(jac)
        norms.append(space.residual_norm())
    assert norms[-1] < 1e-12 * motion.motion_norm()
    assert all(b < a for a, b in zip(norms, norms[1:]))


def test_gazed_point_is_recovered(runs, module_pool):
    """The image-trajectory fit gives a first estimate; the row-space refinement makes it exact (noiseless)."""
    pool = module_pool
    run = runs["4a"]
    motion = prepare_motion(trajectory_of(run, pool), pool.robot, pool.support.frame_id)
    kin = pool_kinematics(motion, pool)
    truth = np.array(next(gt.target for gt in run.ground_truth if gt.name == "gaze")[:3])
    first = estimate_gaze_point(kin, "gaze", motion)
    assert np.linalg.norm(first - truth) < 0.3  # [m] depth along the optical axis is weakly observable
    result = recognize(trajectory_of(run, pool), pool)
    gaze = next(t for t in result.tasks if t.name == "gaze")
    assert np.linalg.norm(np.array(gaze.target[:3]) - truth) < 0.01


def test_a_gazed_point_that_diverged_is_refined_again_from_the_optical_axis(runs, module_pool):
    """A gazed point ten thousand kilometres away (where the image-path fit ends on pink+limits seed 1, motion 049,
    and a refinement from it stays: the residual keeps falling as the point recedes) is not a start the true set's
    point is found from: the set's refinement restarts from the last optical axis and finds the true point, the
    true set explained to its floor (paper motion 1; before, the point stayed 6·10⁶ m away, 1.8·10⁻⁴ of the motion
    unexplained)."""
    pool, run = module_pool, runs["1"]
    motion = prepare_motion(trajectory_of(run, pool), pool.robot, pool.support.frame_id).every(8)
    kin = pool_kinematics(motion, pool)
    truth = [gt.name for gt in run.ground_truth]
    point = np.array(next(gt.target for gt in run.ground_truth if gt.name == "gaze")[:3])
    far = kin.camera_positions["gaze"][-1] + 1e7 * kin.camera_rotations["gaze"][-1][:, 2]
    assert diverged(kin, "gaze", far) and not diverged(kin, "gaze", point)
    problem = SelectionProblem(motion, kin, None)
    candidates, space = space_with(problem, build_candidates(kin, motion, {"gaze": far}), truth, "gaze")
    assert np.linalg.norm(candidates.gaze_points["gaze"] - point) < 1e-4  # [m]
    assert space.residual_norm() <= problem.noise.epsilon(space)


def _gaze_set_of_4a(runs, pool):
    """Paper motion 4a on every 8th sample: its problem, candidates (gaze at its image-path estimate), true set."""
    motion = prepare_motion(trajectory_of(runs["4a"], pool), pool.robot, pool.support.frame_id).every(8)
    kin = pool_kinematics(motion, pool)
    candidates = build_candidates(kin, motion, {"gaze": estimate_gaze_point(kin, "gaze", motion)})
    return motion, kin, candidates, [gt.name for gt in runs["4a"].ground_truth]


def test_a_gazed_point_fit_is_computed_once_per_set_and_start_and_equals_one_computed_afresh(
    runs, module_pool, monkeypatch
):
    """SelectionProblem.refined_point: space_with asked again for the same set and candidates fits nothing; asked
    for candidates whose point has left its first estimate, it fits from that point only (the fit from the
    estimate, with the same rows, is the first call's); the points and residuals are those a problem without the
    memo computes, bit for bit."""
    motion, kin, candidates, truth = _gaze_set_of_4a(runs, module_pool)
    fits, original = [], robust.refine_gaze_point
    monkeypatch.setattr(robust, "refine_gaze_point", lambda *args: fits.append(1) or original(*args))
    problem = SelectionProblem(motion, kin, None)
    first, _ = space_with(problem, candidates, truth, "gaze")
    assert len(fits) == 1 and not np.array_equal(first.gaze_points["gaze"], candidates.gaze_points["gaze"])
    again = space_with(problem, candidates, truth, "gaze")
    assert len(fits) == 1
    moved = space_with(problem, first, truth, "gaze")
    assert len(fits) == 2
    for given, (points, space) in ((candidates, again), (first, moved)):
        expected, expected_space = space_with(SelectionProblem(motion, kin, None), given, truth, "gaze")
        assert np.array_equal(points.gaze_points["gaze"], expected.gaze_points["gaze"])
        assert space.residual_norm() == expected_space.residual_norm()
    assert len(fits) == 2 + 1 + 2  # afresh: every fit


def test_a_gazed_point_refined_to_the_point_it_had_leaves_the_candidates_unchanged(runs, module_pool, monkeypatch):
    """space_with returns the candidates it was given (the same object, so fixed_point does not repeat a pruning
    pass for them) when the refinement ends at the point they already look at, with the row space of the set:
    physics nominal seed 0 random 000 ran three identical pruning passes, the point refined to its own bits."""
    motion, kin, candidates, truth = _gaze_set_of_4a(runs, module_pool)
    monkeypatch.setattr(robust, "refine_gaze_point", lambda kin, name, start, others, current: start.copy())
    problem = SelectionProblem(motion, kin, None)
    out, space = space_with(problem, candidates, truth, "gaze")
    assert out is candidates
    chain = problem.space_of(candidates, [n for n in truth if n != "gaze"] + ["gaze"])
    assert space.residual_norm() == chain.residual_norm()


@pytest.mark.parametrize("scenario_id", ["1", "2a", "2b", "3a", "3b", "4a", "4b", "5a", "5b"])
def test_robust_method_finds_exactly_the_paper_set_with_gains_within_2_percent(runs, module_pool, scenario_id):
    run = runs[scenario_id]
    result = recognize(trajectory_of(run, module_pool), module_pool)
    assert sorted(result.names) == sorted(gt.name for gt in run.ground_truth)
    truth = {gt.name: gt for gt in run.ground_truth}
    for task in result.tasks:
        assert task.hold == truth[task.name].hold, task.name
        if not task.hold:
            assert task.gain == pytest.approx(truth[task.name].gain, rel=0.02), task.name
    assert result.final_residual <= result.epsilon


def test_screw_reports_the_grab_it_subsumes(runs, module_pool):
    result = recognize(trajectory_of(runs["3b"], module_pool), module_pool)
    screw = next(t for t in result.tasks if t.name == "right_screw")
    assert screw.subsumes == ["right_grab"]


def test_kinematics_reusing_the_coarse_samples_equal_those_computed_whole_bit_for_bit(runs, module_pool):
    """The full pass takes the samples of the selection's coarse pass (every step-th) from it: every Jacobian,
    camera placement and the support's are those of the pass over every sample, bit for bit (gaze task included)."""
    motion = prepare_motion(trajectory_of(runs["3b"], module_pool), module_pool.robot, module_pool.support.frame_id)
    names, step = ["gaze", "right_screw", "com", "two_feet"], 8
    whole = pool_kinematics(motion, module_pool, names)
    reusing = pool_kinematics(motion, module_pool, names, known=(pool_kinematics(motion.every(step), module_pool), step))
    assert np.array_equal(whole.support, reusing.support)
    for field in ("jacobians", "camera_rotations", "camera_positions", "camera_jacobians"):
        mine, theirs = getattr(reusing, field), getattr(whole, field)
        assert mine.keys() == theirs.keys() and all(np.array_equal(mine[n], theirs[n]) for n in theirs)
    assert "gaze" in reusing.camera_jacobians


def test_fits_of_the_tasks_not_chosen_are_made_only_when_asked_for(runs, module_pool):
    """The plot-only fits of the tasks not chosen (``candidate_fits``) add every pool task's fit in pool order and
    change nothing else in the result; by default only the chosen tasks' fits are kept."""
    trajectory = trajectory_of(runs["3b"], module_pool)
    default = recognize(trajectory, module_pool)
    asked = recognize(trajectory, module_pool, RecognitionOptions(candidate_fits=True))
    assert [f.name for f in asked.first_iteration_fits] == module_pool.names
    assert [f.name for f in default.first_iteration_fits] == [n for n in module_pool.names if n in default.names]
    assert all(f.selected == (f.name in asked.names) for f in asked.first_iteration_fits)
    assert default.to_dict() == asked.to_dict()


def test_paper_method_runs_alg1_and_stops_at_the_threshold(runs, module_pool):
    """Alg. 1 selects by normalised residue until ∫‖Pq̇‖² ≤ ε; its residual norms decrease."""
    result = recognize(trajectory_of(runs["2a"], module_pool), module_pool, RecognitionOptions(method=Method.PAPER))
    assert result.method is Method.PAPER
    assert result.final_residual <= result.epsilon
    assert all(b <= a * (1 + 1e-9) for a, b in zip(result.residual_norms, result.residual_norms[1:]))
    assert "right_grab" in result.names


def test_skipping_the_start_keeps_the_recognised_set(runs, module_pool):
    result = recognize(trajectory_of(runs["2b"], module_pool), module_pool, RecognitionOptions(skip_ms=100.0))
    assert sorted(result.names) == sorted(gt.name for gt in runs["2b"].ground_truth)
    assert result.duration_s < runs["2b"].result.times_s[-1] - 0.09


def test_base_is_reconstructed_from_the_support_foot_when_absent(runs, module_pool):
    traj = trajectory_of(runs["2a"], module_pool)
    traj.base_poses = None
    result = recognize(traj, module_pool)
    assert sorted(result.names) == sorted(gt.name for gt in runs["2a"].ground_truth)


def test_one_factorisation_report_equals_row_spaces_built_block_by_block(runs, module_pool):
    """The report's quantities from one Cholesky factorisation per sample (``SelectionProblem.stack_fit``,
    ``sample_contributions``) equal those of row spaces built block by block (eq. 4): the residual after each
    prefix, the regularisation's moments, the discretisation error outside the rows, each task's unique share,
    and the per-sample motion only one task explains — with the posture regressors, on a wrong (incomplete) set."""
    from task_recognition.reverse_control.candidates import build_candidates
    from task_recognition.reverse_control.discretisation import VelocityErrors, step_change
    from task_recognition.reverse_control.problem import SelectionProblem
    from task_recognition.reverse_control.regularisation import regularisation_columns

    pool = module_pool
    motion = prepare_motion(trajectory_of(runs["2b"], pool), pool.robot, pool.support.frame_id)
    names = ["right_grab", "com", "chest"]  # the truth lacks chest and has left_grab, two_feet: a residual is left
    kin = pool_kinematics(motion, pool, names)
    candidates = build_candidates(kin, motion, {})
    reg = regularisation_columns(motion, pool)
    problem = SelectionProblem(motion, kin, None, reg, VelocityErrors(step_change(motion)[None], np.zeros(1)))
    fit = problem.stack_fit(candidates, names)
    spaces = [problem.space_of(candidates, names[:k]) for k in range(len(names) + 1)]
    scale = motion.motion_norm()
    assert spaces[-1].residual_norm() > 1e-3 * scale
    np.testing.assert_allclose(fit.residual_norms, [s.residual_norm() for s in spaces], rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(fit.moments, spaces[-1].moments, rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(fit.outside, problem.noise.outside(spaces[-1]), rtol=1e-9, atol=1e-14 * scale)
    for name, share in zip(names, fit.unique):
        without = problem.space_of(candidates, [n for n in names if n != name]).residual_norm()
        np.testing.assert_allclose(share, without - spaces[-1].residual_norm(), rtol=1e-8, atol=1e-12 * scale)
    local = SelectionProblem(motion, kin, None)
    per_sample = local.sample_contributions(candidates, names)
    full = np.sum(local.space_of(candidates, names).residual ** 2, axis=1)
    for name in names:
        rest = np.sum(local.space_of(candidates, [n for n in names if n != name]).residual ** 2, axis=1)
        np.testing.assert_allclose(per_sample[name], rest - full, rtol=1e-8, atol=1e-12 * np.max(full + rest))
