"""The physics backend: Talos compiled by MuJoCo from the project's URDF tracks the stack's joint motion."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from task_recognition.errors import ConfigError

from sot_sim.physics import PhysicsSimulator, load_physics_setup, mujoco_urdf
from sot_sim.scenarios import load_scenarios, simulate_scenario


@pytest.fixture(scope="module")
def scenarios(config_dir: Path):
    return load_scenarios(config_dir / "scenarios.yaml")


@pytest.fixture(scope="module")
def pool(scenarios):
    return scenarios.load_pool()


@pytest.fixture(scope="module")
def simulator(pool, config_dir: Path) -> PhysicsSimulator:
    return PhysicsSimulator(pool.robot, load_physics_setup(config_dir / "physics.yaml"))


@pytest.fixture(scope="module")
def motion_2a(scenarios, pool):
    return simulate_scenario(scenarios["2a"], pool, scenarios)


def test_the_model_is_the_projects_urdf_with_sole_boxes_armature_and_effort_limits(simulator: PhysicsSimulator, pool) -> None:
    """MuJoCo's model has every joint of the pinocchio model with its URDF limits, a free base, the SRDF's rotor
    armature (1e-5 kg·m² × 100² = 0.1; the grippers have none), actuator force ranges equal to the URDF efforts, the same total mass, and
    only the two sole boxes and the floor as collision geometry."""
    import mujoco

    m, robot = simulator.model, pool.robot
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert m.nu == len(robot.actuated_joints) == m.njnt - 1
    for k, name in enumerate(robot.actuated_joints):
        j = m.joint(name).id
        iq = robot.joint_q_indices([name])[0]
        np.testing.assert_allclose(m.jnt_range[j], [robot.model.lowerPositionLimit[iq], robot.model.upperPositionLimit[iq]])
        np.testing.assert_allclose(m.dof_armature[m.jnt_dofadr[j]], 0.0 if name.startswith("gripper") else 0.1)
        np.testing.assert_allclose(m.jnt_actfrcrange[j], [-simulator.effort[k], simulator.effort[k]])
    assert simulator.effort.min() > 0.0
    np.testing.assert_allclose(m.body_subtreemass[1], pin.computeTotalMass(robot.model), rtol=1e-9)
    geoms = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]): m.geom_type[g] for g in range(m.ngeom)}
    assert geoms == {"world": mujoco.mjtGeom.mjGEOM_PLANE, "leg_left_6_link": mujoco.mjtGeom.mjGEOM_BOX,
                     "leg_right_6_link": mujoco.mjtGeom.mjGEOM_BOX}


def test_talos_stands_under_its_servos(simulator: PhysicsSimulator, pool) -> None:
    """Commanded to hold the half-sitting posture for 2 s, Talos stands: joints within 1 mrad RMS of the
    command, soles still (< 0.5 mm, < 0.05°), base within 5 mm of the kinematic model's."""
    robot = pool.robot
    count = 401
    q = np.tile(robot.q_reference, (count, 1))
    run = simulator.track(np.arange(count) / 200.0, q, np.zeros((count, robot.nv)), simulator.setup.servo("nominal"))
    assert not run.fell
    assert run.trajectory.n_samples == count
    assert run.tracking_rms_rad < 1e-3
    for translation, rotation in run.sole_motion.values():
        assert translation < 5e-4 and np.degrees(rotation) < 0.05
    assert np.abs(run.trajectory.base_poses[:, :3] - robot.q_reference[:3]).max() < 5e-3


def test_a_paper_motion_is_tracked_with_servo_lag_but_bounded_error(simulator: PhysicsSimulator, motion_2a) -> None:
    """Motion 2a (right hand to a target, CoM and feet held) under nominal servos: the robot does not fall, the
    measured motion has the reference's stamps and carries base poses; the servos lag (RMS > 1 mrad: not the
    kinematic motion) by less than 0.02 rad RMS; soles move < 2 mm, < 1°. Softer servos lag more, stiffer less."""
    reference = motion_2a.result
    by_servo = {name: simulator.track_run(motion_2a, name) for name in ("nominal", "soft", "stiff")}
    nominal = by_servo["nominal"]
    assert not any(run.fell for run in by_servo.values())
    np.testing.assert_array_equal(nominal.trajectory.times_s, reference.times_s)
    assert nominal.trajectory.base_poses is not None
    assert nominal.trajectory.joint_names == simulator.joint_names
    assert 1e-3 < nominal.tracking_rms_rad < 0.02
    for translation, rotation in nominal.sole_motion.values():
        assert translation < 2e-3 and np.degrees(rotation) < 1.0
    assert by_servo["stiff"].tracking_rms_rad < nominal.tracking_rms_rad < by_servo["soft"].tracking_rms_rad


def test_without_gravity_feedforward_or_torque_talos_falls_and_the_fall_is_detected(simulator: PhysicsSimulator, motion_2a) -> None:
    """The same motion without the gravity feed-forward (Talos sags), or with torques clamped at 10 % of the URDF
    efforts, falls: the run is flagged with its fall time and the recording stops there."""
    nominal = simulator.setup.servo("nominal")
    for servos in (dataclasses.replace(nominal, gravity_feedforward=False), dataclasses.replace(nominal, torque_limit_scale=0.1)):
        run = simulator.track_run(motion_2a, servos)
        assert run.fell, servos
        assert run.fall_time_s is not None and run.fall_time_s < motion_2a.result.times_s[-1]
        assert run.trajectory.n_samples < motion_2a.result.times_s.size


def test_bad_physics_settings_are_one_line_errors(tmp_path: Path, config_dir: Path) -> None:
    """A missing servo group, a non-positive gain or an unknown key is a ConfigError naming file and key."""
    text = (config_dir / "physics.yaml").read_text()
    cases = {
        "kp.head": text.replace("head: 300.0}", "head: -1.0}", 1),
        "kp must give": text.replace(", head: 300.0}", "}", 1),
        "stiffness": text.replace("damping_ratio: 1.0", "stiffness: 1.0", 1),
    }
    for needle, content in cases.items():
        path = tmp_path / "physics.yaml"
        path.write_text(content)
        with pytest.raises(ConfigError, match=needle) as info:
            load_physics_setup(path)
        assert "\n" not in str(info.value) and str(path) in str(info.value)
    setup = load_physics_setup(config_dir / "physics.yaml")
    with pytest.raises(ConfigError, match="no servo setting 'medium'"):
        setup.servo("medium")
    assert "<mesh" not in mujoco_urdf(setup)


def test_random_standing_stacks_hold_both_feet(pool) -> None:
    """Random standing stacks always stack two_feet and com, so the commanded right sole stays where it is
    (< 0.1 mm)."""
    from task_recognition.configuration import Configuration

    from sot_sim.physics import random_standing_stack

    for k in range(2):
        run = random_standing_stack(np.random.default_rng([0, k]), pool)
        assert {"two_feet", "com"} <= set(run.scenario.task_names)
        frame = pool.robot.frame_id("right_sole_link")
        first, last = (Configuration(pool.robot, run.result.configurations[i]).frame_placement(frame) for i in (0, -1))
        assert np.linalg.norm(last.translation - first.translation) < 1e-4
