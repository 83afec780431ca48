"""Other humanoids of example-robot-data load with only a config change, and the whole core runs on them."""

from __future__ import annotations

import numpy as np
import pytest

from task_recognition.configuration import Configuration
from task_recognition.pool import load_pool
from task_recognition.reverse_control import recognize
from task_recognition.stack import StackLevel, StackOfTasks
from task_recognition.trajectory import JointTrajectory

ROBOTS = {
    "g1": {
        "robot": "urdf: package://example-robot-data/robots/g1_description/urdf/g1_29dof_rev_1_0.urdf\nfree_flyer: true\n",
        "support": "left_ankle_roll_link",
        "right_foot": "right_ankle_roll_link",
        "right_hand": "right_rubber_hand",
        "left_hand": "left_rubber_hand",
        "chest": "torso_link",
    },
    "romeo": {
        "robot": (
            "urdf: package://example-robot-data/robots/romeo_description/urdf/romeo.urdf\n"
            "srdf: package://example-robot-data/robots/romeo_description/srdf/romeo.srdf\n"
            "reference_configuration: half_sitting\nfree_flyer: true\n"
        ),
        "support": "l_sole",
        "right_foot": "r_sole",
        "right_hand": "r_wrist",
        "left_hand": "l_wrist",
        "chest": "torso",
    },
}


def write_pool(tmp_path, spec: dict) -> str:
    (tmp_path / "robot.yaml").write_text(spec["robot"])
    (tmp_path / "pool.yaml").write_text(
        f"""robot: robot.yaml
support: {{name: support, type: placement, frame: {spec['support']}}}
tasks:
  - {{name: com, type: com}}
  - {{name: two_feet, type: relative_placement, frame: {spec['right_foot']}, reference_frame: {spec['support']}}}
  - {{name: right_grab, type: position, frame: {spec['right_hand']}}}
  - {{name: left_grab, type: position, frame: {spec['left_hand']}}}
  - {{name: right_screw, type: placement, frame: {spec['right_hand']}}}
  - {{name: chest, type: orientation, frame: {spec['chest']}}}
"""
    )
    return str(tmp_path / "pool.yaml")


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_other_humanoid_runs_the_stack_and_is_recognised(tmp_path, name):
    pool = load_pool(write_pool(tmp_path, ROBOTS[name]))
    robot = pool.robot
    q0 = robot.q_reference.copy()
    conf = Configuration(robot, q0)
    pool.support.hold(conf)
    for task in pool.tasks:
        task.hold(conf)
    hand = pool["right_grab"]
    hand.set_target(hand.current_value(conf) + np.array([0.08, -0.04, 0.06]))
    levels = [StackLevel(pool["two_feet"], 2.0), StackLevel(pool["com"], 2.0), StackLevel(hand, 2.5)]
    sim = StackOfTasks(robot, levels, pool.support).simulate(q0, 2.0, 200.0)
    assert np.linalg.norm(sim.task_errors["right_grab"][-1]) < 0.02 * np.linalg.norm(sim.task_errors["right_grab"][0])
    q = sim.configurations
    trajectory = JointTrajectory(sim.times_s, robot.actuated_joints, q[:, 7:], q[:, :7], source=name)
    result = recognize(trajectory, pool)
    assert sorted(result.names) == ["com", "right_grab", "two_feet"]
    assert next(t for t in result.tasks if t.name == "right_grab").gain == pytest.approx(2.5, rel=0.02)
