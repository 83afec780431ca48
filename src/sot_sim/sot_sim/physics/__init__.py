"""Physics backend: Talos tracks the stack of tasks' joint motion with position servos in MuJoCo.

The kinematic stack of tasks (:mod:`sot_sim.scenarios`) gives the commanded joint motion q_r(t), q̇_r(t) at
its rate (200 Hz). Here a dynamic Talos follows it, as a real robot does:

* the model is the task pool's URDF (``talos_reduced.urdf``) compiled by MuJoCo's URDF importer, with a
  free-floating base, a floor, and as its only collision geometry the sole boxes of ``talos_reduced_box.urdf``;
  the rotor armature I_rotor·N² comes from the SRDF's ``rotor_params`` (read by pinocchio); joint damping and
  dry friction are the URDF's;
* each joint is driven by a position servo, run at every physics step (1 ms) on the reference interpolated
  linearly between samples::

      τ = clamp( kp (q_r − q) − kd q̇ + τ_g(q_r),  ± torque_limit_scale · effort )

  (a position servo: the damping acts on the measured velocity, as MuJoCo's position actuators do;
  ``velocity_feedforward`` makes it kd (q̇_r − q̇)),
  with kd = 2 ζ √(kp (M_ii + armature)) (ζ the damping ratio, M_ii the joint's diagonal of the joint-space
  inertia at the reference posture) and τ_g the contact-consistent static torque of the reference posture: the
  gravity g(q) of the floating-base model less the joint torques J_cᵀ f of the least-norm sole wrenches f that
  carry the weight (``g_base = J_c,baseᵀ f``). Without it Talos sags and falls. The servo is a MuJoCo
  affine actuator (force = kp·u − kp·q − kd·q̇ with u = q_r + (kd q̇_r + τ_g)/kp), so the damping is integrated
  implicitly (``implicitfast``) and the clamp is the joint's actuator force range;
* the measured joint positions and the base pose are recorded on the reference's stamps (the stack's
  200 Hz) from the moment the motion starts, after ``settle_s`` standing still on the floor under the same
  servos;
* a motion whose base drops by ``base_drop_m`` or tilts by ``base_tilt_deg`` has fallen: the run stops there
  and is flagged (a stack that does not balance is excluded from recognition benchmarks, and counted).

Every quantity reported about the motion (tracking error, sole motion, gravity torques, inertias) is
computed with pinocchio on the project's model; MuJoCo only integrates the dynamics.

Modules: :mod:`.settings` (servo settings, ``config/physics.yaml``), :mod:`.model` (the MuJoCo model from the
URDFs and the SRDF), :mod:`.simulator` (servos, feed-forward, the loop, recording, falls, figures of a run).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from task_recognition.config import config_file
from task_recognition.robot import RobotModel

from .model import compile_model, mujoco_urdf, rotor_armature
from .settings import JOINT_GROUPS, PhysicsSetup, ServoSettings, joint_group, load_physics_setup
from .simulator import PhysicsRun, PhysicsSimulator

if TYPE_CHECKING:
    from ..scenarios import ScenarioRun

__all__ = ["JOINT_GROUPS", "STANDING_TASKS", "PhysicsRun", "PhysicsSetup", "PhysicsSimulator", "ServoSettings",
           "compile_model", "joint_group", "load_physics_setup", "mujoco_urdf", "physics_simulator",
           "random_standing_stack", "rotor_armature", "track_scenario"]

_SIMULATORS: dict[tuple, PhysicsSimulator] = {}
_SIMULATORS_KEPT = 4


def physics_simulator(robot: RobotModel, setup_path: str | Path | None = None) -> PhysicsSimulator:
    """A :class:`PhysicsSimulator` for ``robot``, compiled once per process for each robot description (URDF,
    reference posture, locked joints) and setup file: robots loaded again from the same files share it."""
    path = str(setup_path if setup_path is not None else config_file("physics.yaml", "sot_sim"))
    key = (path, robot.source, tuple(robot.actuated_joints), robot.q_reference.tobytes(), tuple(robot.locked_joints))
    if key not in _SIMULATORS:
        if len(_SIMULATORS) >= _SIMULATORS_KEPT:
            del _SIMULATORS[next(iter(_SIMULATORS))]
        _SIMULATORS[key] = PhysicsSimulator(robot, load_physics_setup(path))
    return _SIMULATORS[key]


STANDING_TASKS = ("two_feet", "com")  # what a standing robot's controller always runs (as every paper motion)


def random_standing_stack(rng: np.random.Generator, pool, scenario_id: str = "random", **kwargs: Any) -> "ScenarioRun":
    """A random stack of :func:`sot_sim.scenarios.random_stack` (``kwargs`` passed on) that a robot standing on
    the floor can execute: draws without :data:`STANDING_TASKS` are redrawn. Without ``two_feet`` the kinematic
    stack moves the right foot freely (up to 30 cm); without ``com`` nothing keeps the CoM over the feet: of
    such stacks about a third fall under nominal servos and the others rock on their soles by up to ~1 cm."""
    from ..scenarios import random_stack

    return random_stack(rng, pool, scenario_id=scenario_id, required_tasks=STANDING_TASKS, **kwargs)


def track_scenario(run: "ScenarioRun", robot: RobotModel, servos: ServoSettings | str = "nominal",
                   setup_path: str | Path | None = None) -> PhysicsRun:
    """Track a simulated scenario's joint motion with the dynamic Talos (servo setting by name or object)."""
    return physics_simulator(robot, setup_path).track_run(run, servos)
