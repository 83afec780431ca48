"""Simulated mocap, calibration (eq. 12) and the mocap IK (eq. 10–11) — core library, no ROS."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from sot_sim.mocap import MocapSimulator, calibration_recording, simulator_from_setup
from sot_sim.mocap_bags import record_calibration_bag
from sot_sim.mocap_chain import mocap_chain, mocap_chain_full
from sot_sim.mocap_setup import MocapNoise, load_mocap_setup
from sot_sim.scenarios import load_scenarios, simulate_scenario
from task_recognition import calibration_cli
from task_recognition.calibration import MocapCalibration, calibrate, load_calibration
from task_recognition.cli import run as cli_run
from task_recognition.errors import ConfigError, SolverError
from task_recognition.mocap_ik import IKOptions, IKStatus, MocapIK
from task_recognition.mocap_tracking import solve_recording

CONFIG = Path(__file__).resolve().parents[2] / "config"
DURATION_S = 0.3  # [s] of motion: enough frames to exercise the warm start, cheap to solve


@pytest.fixture(scope="module")
def scenarios():
    return load_scenarios(CONFIG / "scenarios.yaml")


@pytest.fixture(scope="module")
def robot(scenarios):
    return scenarios.load_pool().robot


@pytest.fixture(scope="module")
def setup(robot):
    return load_mocap_setup(CONFIG / "mocap.yaml", robot)


@pytest.fixture(scope="module")
def run_2b(scenarios):
    return simulate_scenario(scenarios["2b"], scenarios.load_pool(), scenarios, duration_s=DURATION_S)


def controlled_q_indices(robot) -> np.ndarray:
    model = robot.model
    names = [n for n in robot.actuated_joints if robot.controlled_mask[model.joints[model.getJointId(n)].idx_v] > 0]
    return robot.joint_q_indices(names)


def angle_between(a: pin.SE3, b: pin.SE3) -> float:
    return float(np.linalg.norm(pin.log3(a.rotation.T @ b.rotation)))


def test_noiseless_mocap_ik_recovers_joints_within_005_deg(robot, setup, run_2b):
    """Calibrated from a noiseless static recording, the IK recovers every controlled joint within 0.05° RMS."""
    chain = mocap_chain_full(run_2b.result.times_s, run_2b.result.configurations, robot, setup, MocapNoise.noiseless(), 0)
    assert not chain.ik.failures
    idx = controlled_q_indices(robot)
    err = chain.ik.configurations[:, idx] - run_2b.result.configurations[:, idx]
    assert np.degrees(np.sqrt(np.mean(err**2))) < 0.05
    assert np.degrees(np.abs(err).max()) < 0.05
    base_err = np.abs(chain.ik.configurations[:, :3] - run_2b.result.configurations[:, :3]).max()
    assert base_err < 1e-6  # the free flyer too [m]


def test_noisy_mocap_ik_error_stays_at_the_noise_level(robot, setup, run_2b):
    """At the default 10-camera noise (0.7 mm, 0.5°, 1 % occlusion) the joint RMS error stays below 1°."""
    chain = mocap_chain_full(run_2b.result.times_s, run_2b.result.configurations, robot, setup, None, seed=3)
    idx = controlled_q_indices(robot)
    err = chain.ik.configurations[:, idx] - run_2b.result.configurations[chain.ik.ok_mask][:, idx]
    assert chain.recording.occluded.any(), "the default noise must occlude some bodies in 61 frames of 31 bodies"
    assert np.degrees(np.sqrt(np.mean(err**2))) < 1.0


def exact_targets(robot, setup, q):
    """Model placements of the tracked bodies at q (a perfect, calibrated mocap frame)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return [pin.SE3(data.oMf[robot.frame_id(b)]) for b in setup.bodies]


def test_ik_respects_joint_limits(robot, setup):
    """Measurements of a knee bent beyond its limit give a solution on the limit, never beyond (eq. 11)."""
    model = robot.model
    iq = int(robot.joint_q_indices(["leg_left_4_joint"])[0])
    q_true = robot.q_reference.copy()
    q_true[iq] = model.upperPositionLimit[iq] + 0.1
    ik = MocapIK(robot, setup.bodies)
    frame = ik.solve(exact_targets(robot, setup, q_true), robot.q_reference)
    assert frame.ok
    assert robot.joint_limit_violations(frame.q) == []
    assert frame.q[iq] == pytest.approx(model.upperPositionLimit[iq], abs=1e-9)


def test_occluded_bodies_are_skipped_and_unobserved_joints_keep_their_value(robot, setup):
    """With the right hand occluded the frame is still solved; the wrist joint it alone reveals stays at the warm
    start, every other joint is recovered."""
    q_true = robot.q_reference.copy()
    q_true[controlled_q_indices(robot)] += 0.01
    targets = exact_targets(robot, setup, q_true)
    targets[setup.bodies.index("arm_right_7_link")] = None
    ik = MocapIK(robot, setup.bodies)
    frame = ik.solve(targets, robot.q_reference)
    assert frame.ok and frame.visible_bodies == len(setup.bodies) - 1
    wrist = robot.joint_q_indices(["arm_right_7_joint"])
    np.testing.assert_allclose(frame.q[wrist], robot.q_reference[wrist], atol=1e-12)
    others = np.setdiff1d(controlled_q_indices(robot), wrist)
    np.testing.assert_allclose(frame.q[others], q_true[others], atol=1e-8)


def test_frame_without_visible_bodies_is_a_typed_failure(robot, setup):
    """A frame with every body occluded is reported (TOO_FEW_BODIES) with the warm start, not a garbage solution;
    a recording with no solvable frame raises SolverError."""
    ik = MocapIK(robot, setup.bodies)
    frame = ik.solve([None] * len(setup.bodies), robot.q_reference)
    assert frame.status is IKStatus.TOO_FEW_BODIES and not frame.ok
    np.testing.assert_array_equal(frame.q, ik.clip_to_limits(robot.q_reference))
    poses = np.full((4, len(setup.bodies), 7), np.nan)
    with pytest.raises(SolverError, match="no frame of 4 could be solved"):
        solve_recording(ik, MocapCalibration.identity(setup.bodies), np.arange(4) / 200.0, poses)


def test_recording_with_an_occluded_frame_skips_only_that_frame(robot, setup, run_2b):
    """An all-NaN frame in the middle of a recording is left out; the frames after it are still solved."""
    sim = simulator_from_setup(robot, setup, MocapNoise.noiseless(), seed=0)
    rec = sim.record(run_2b.result.times_s[:10], run_2b.result.configurations[:10])
    rec.poses[4] = np.nan
    result = solve_recording(MocapIK(robot, setup.bodies), setup.true_frames, rec.times_s, rec.poses, robot.q_reference)
    assert [k for k, _ in result.failures] == [4]
    assert result.trajectory.n_samples == 9 and 4 not in np.round(result.trajectory.times_s * 200).astype(int)


def test_frame_far_from_any_configuration_is_reported(robot, setup):
    """Measurements no configuration can reach (a hand 1 m away from the arm) fail as RESIDUAL_TOO_LARGE."""
    targets = exact_targets(robot, setup, robot.q_reference)
    k = setup.bodies.index("arm_right_7_link")
    targets[k] = pin.SE3(targets[k].rotation, targets[k].translation + np.array([0.0, -1.0, 0.0]))
    frame = MocapIK(robot, setup.bodies).solve(targets, robot.q_reference)
    assert frame.status is IKStatus.RESIDUAL_TOO_LARGE


def test_lm_and_scipy_least_squares_reach_the_same_solution(robot, setup, run_2b):
    """The bounded LM and scipy's trust-region reflective solve the same problem to the same minimum."""
    q_true = run_2b.result.configurations[-1]
    targets = exact_targets(robot, setup, q_true)
    lm = MocapIK(robot, setup.bodies, replace(IKOptions.defaults(), solver="lm")).solve(targets, robot.q_reference)
    trf = MocapIK(robot, setup.bodies, replace(IKOptions.defaults(), solver="scipy_trf")).solve(targets, robot.q_reference)
    assert lm.ok and trf.ok
    idx = controlled_q_indices(robot)
    np.testing.assert_allclose(lm.q[idx], q_true[idx], atol=1e-7)
    np.testing.assert_allclose(trf.q[idx], lm.q[idx], atol=1e-6)


def test_calibration_recovers_the_simulated_unknown_frames(robot, setup):
    """From a static half-sitting recording, ^W R_{W_C} and every ^{M_i}R_{q_i} are recovered: exactly without
    noise, within the averaged noise (< 0.5 mm, < 0.1°) at the default noise."""
    true = setup.true_frames
    for noise, tol_m, tol_rad in ((MocapNoise.noiseless(), 1e-9, 1e-9), (None, 5e-4, np.radians(0.1))):
        static = calibration_recording(simulator_from_setup(robot, setup, noise, seed=1), robot.q_reference, 2.0, 200.0)
        result = calibrate(robot, robot.q_reference, setup.bodies, static.poses)
        est = result.calibration
        assert np.linalg.norm(est.world_from_mocap.translation - true.world_from_mocap.translation) < tol_m
        assert angle_between(est.world_from_mocap, true.world_from_mocap) < tol_rad
        for name in setup.bodies:
            assert angle_between(est.body_offsets[name], true.body_offsets[name]) < tol_rad, name
            assert result.position_residual_m[name] < max(tol_m, 1e-9) * 2, name


def test_calibrate_command_writes_a_calibration_from_a_bag(robot, setup, tmp_path):
    """`task-recognition calibrate BAG --out FILE` reads /mocap/bodies, writes a loadable calibration that matches
    the simulated frames, and prints the residual of every body."""
    bag = tmp_path / "calibration"
    record_calibration_bag(bag, robot, setup, seed=2, duration_s=1.0)
    out = tmp_path / "mocap_calibration.yaml"
    assert calibration_cli.main([str(bag), "--out", str(out)]) == 0
    est = load_calibration(out)
    assert angle_between(est.world_from_mocap, setup.true_frames.world_from_mocap) < np.radians(0.2)
    doc = yaml.safe_load(out.read_text())
    assert set(doc["position_residual_m"]) == set(setup.bodies)


def test_calibrate_command_on_a_missing_bag_is_one_line(tmp_path, capsys):
    """A bag that does not exist gives exit code 2 and one line naming it, no traceback."""
    assert cli_run("calibrate", [str(tmp_path / "nope"), "--out", str(tmp_path / "c.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nope" in err


def test_shipped_calibration_matches_the_simulated_mocap(setup):
    """config/mocap_calibration.yaml (written by `calibrate` on bags/paper_mocap/calibration) recovers the
    simulated frames of config/mocap.yaml within the noise (< 0.1°, < 0.5 mm)."""
    est = load_calibration(CONFIG / "mocap_calibration.yaml")
    true = setup.true_frames
    assert angle_between(est.world_from_mocap, true.world_from_mocap) < np.radians(0.1)
    assert np.linalg.norm(est.world_from_mocap.translation - true.world_from_mocap.translation) < 5e-4
    for name in setup.bodies:
        assert angle_between(est.body_offsets[name], true.body_offsets[name]) < np.radians(0.1), name


def test_mocap_chain_gives_a_joint_trajectory_of_the_robot_joints(robot, run_2b):
    """mocap_chain(run, noise, seed) — the lead's entry point — returns the robot's actuated joints + base poses."""
    trajectory = mocap_chain(run_2b, MocapNoise.noiseless(), 0, robot)
    assert trajectory.joint_names == robot.actuated_joints
    assert trajectory.n_samples == run_2b.result.times_s.size and trajectory.base_poses is not None


def test_simulated_mocap_sees_the_unknown_frames_and_occludes(robot, setup):
    """A noiseless frame is eq. (12) inverted: the true calibration maps it back onto the model placements; with
    occlusion probability p about p of the bodies are NaN."""
    sim = MocapSimulator(robot, setup.bodies, setup.true_frames, MocapNoise.noiseless())
    frame = sim.frame(robot.q_reference)
    for got, want in zip(setup.true_frames.apply(setup.bodies, frame), exact_targets(robot, setup, robot.q_reference)):
        assert np.allclose(got.homogeneous, want.homogeneous, atol=1e-12)
    occluding = MocapSimulator(robot, setup.bodies, setup.true_frames, MocapNoise(0.0, 0.0, 0.2), seed=0)
    rec = occluding.record(np.arange(100) / 200.0, np.tile(robot.q_reference, (100, 1)))
    assert 0.15 < rec.occluded.mean() < 0.25


def test_flexibility_artefact_rocks_the_robot_then_decays(robot, setup):
    """With the start-up flexibility on, body positions oscillate at the start and settle after ~5 decay times."""
    noise = MocapNoise(0.0, 0.0, 0.0, flexibility_amplitude_deg=1.0)
    sim = MocapSimulator(robot, setup.bodies, setup.true_frames, noise)
    times = np.arange(80) / 200.0
    rec = sim.record(times, np.tile(robot.q_reference, (80, 1)))
    head = setup.bodies.index("head_2_link")
    still = MocapSimulator(robot, setup.bodies, setup.true_frames, MocapNoise.noiseless()).frame(robot.q_reference)
    shift = np.linalg.norm(rec.poses[:, head, :3] - still[head, :3], axis=1)
    assert shift[:20].max() > 5e-3 and shift[-1] < 1e-4


def test_mocap_config_naming_an_unknown_link_is_one_line(robot, tmp_path):
    """A tracked body that is not a frame of the robot is a ConfigError naming the file and the body."""
    doc = yaml.safe_load((CONFIG / "mocap.yaml").read_text())
    doc["bodies"] = doc["bodies"] + ["no_such_link"]
    bad = tmp_path / "mocap.yaml"
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match="no_such_link"):
        load_mocap_setup(bad, robot)


def test_paper_mocap_bags_hold_mocap_ik_output_and_ground_truth(robot, setup):
    """bags/paper_mocap/motion_2a holds the mocap stream (17 poses a frame), the IK output on /joint_states within
    1° RMS of the ground truth on /ground_truth/joint_states, and the task-set ground truth."""
    from task_recognition.bag import list_topics, read_ground_truth, read_trajectory

    bag = CONFIG.parent / "bags" / "paper_mocap" / "motion_2a"
    topics = {t.name: t for t in list_topics(bag)}
    assert topics["/mocap/bodies"].msgtype == "geometry_msgs/msg/PoseArray"
    times, poses = calibration_cli.read_mocap_bag(bag, len(setup.bodies))
    assert poses.shape[1:] == (len(setup.bodies), 7) and topics["/joint_states"].count == poses.shape[0]
    ik = read_trajectory(bag)
    truth = read_trajectory(bag, "/ground_truth/joint_states", "/ground_truth/base_pose")
    assert ik.joint_names == truth.joint_names == robot.actuated_joints
    locked = [ik.joint_names.index(n) for n in robot.locked_joints]
    err = np.delete(ik.positions - truth.positions, locked, axis=1)
    assert np.degrees(np.sqrt(np.mean(err**2))) < 1.0
    assert {t["name"] for t in read_ground_truth(bag)["tasks"]} == {"right_grab", "com", "two_feet"}


def test_ik_option_defaults_have_one_home_config_mocap_ik_yaml(tmp_path, robot, setup):
    """The IK options have no defaults of their own: ``MocapIK`` without options uses the installed
    ``config/mocap_ik.yaml``'s (as the node and the benchmarks), and a file lacking an option is refused naming it."""
    from dataclasses import MISSING, asdict, fields

    from task_recognition.config import config_file
    from task_recognition.mocap_ik import load_ik_options

    assert all(f.default is MISSING and f.default_factory is MISSING for f in fields(IKOptions))
    used = MocapIK(robot, setup.bodies).options
    assert asdict(used) == asdict(load_ik_options(config_file("mocap_ik.yaml")))
    lacking = tmp_path / "mocap_ik.yaml"
    lacking.write_text(config_file("mocap_ik.yaml").read_text().replace("    tolerance:", "    # tolerance:"))
    with pytest.raises(ConfigError, match="no IK option 'tolerance'"):
        load_ik_options(lacking)