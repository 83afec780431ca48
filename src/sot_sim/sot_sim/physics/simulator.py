"""The dynamic robot tracking a commanded motion: servo gains, the gravity feed-forward, the 1 ms loop, the
recording, fall detection and the figures of a run (all kinematic quantities by pinocchio)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from task_recognition.errors import ConfigError
from task_recognition.robot import RobotModel, reflected_inertia
from task_recognition.trajectory import JointTrajectory

from .model import FLOOR, compile_model, mujoco_to_xyzquat, xyzquat_to_mujoco
from .settings import PhysicsSetup, ServoSettings, joint_group

if TYPE_CHECKING:
    from ..scenarios import ScenarioRun


@dataclass
class PhysicsRun:
    """A stack's motion as tracked by the dynamic robot.

    Attributes:
        trajectory: measured joint positions and base poses on the reference's stamps (what the recognizer
            sees); shorter than the reference when the robot fell.
        velocities: measured joint velocities (T, n) [rad/s] on the same samples.
        reference: the commanded (kinematic) motion on the same stamps.
        servos: the servo settings used.
        fell: the base dropped or tilted beyond the fall thresholds; ``fall_time_s`` from the motion start.
        tracking_rms_rad: RMS of measured − commanded over the driven joints and samples.
        tracking_max_rad: largest |measured − commanded|.
        sole_motion: per sole frame, (largest translation [m], largest rotation [rad]) from its placement at the
            first sample.
        saturation_share: share of (sample, joint) pairs whose servo torque was at its limit.
    """

    trajectory: JointTrajectory
    velocities: np.ndarray
    reference: JointTrajectory
    servos: ServoSettings
    fell: bool
    fall_time_s: float | None
    tracking_rms_rad: float
    tracking_max_rad: float
    sole_motion: dict[str, tuple[float, float]]
    saturation_share: float


@dataclass
class _Recording:
    """What the loop measured, sample by sample, until the end or the fall."""

    positions: np.ndarray  # (T, n)
    velocities: np.ndarray  # (T, n)
    bases: np.ndarray  # (T, 7) pinocchio XYZQUAT
    saturated: int  # (sample, joint) pairs at the torque limit
    fell_at: int | None  # sample of the fall


class PhysicsSimulator:
    """The MuJoCo robot and its servos, for a pinocchio :class:`RobotModel` of the same URDF.

    One instance compiles the model once and tracks any number of motions (:meth:`track`), each from a fresh
    state.
    """

    SOLE_FRAMES = ("left_sole_link", "right_sole_link")  # pinocchio frames of the soles (support wrenches)

    def __init__(self, robot: RobotModel, setup: PhysicsSetup) -> None:
        import mujoco

        self.mujoco, self.robot, self.setup = mujoco, robot, setup
        self.model = m = compile_model(robot, setup)
        self.data = mujoco.MjData(m)
        joints = self.joint_names = list(robot.actuated_joints)
        self.qpos_index = np.array([m.jnt_qposadr[m.joint(n).id] for n in joints])
        self.dof_index = np.array([m.jnt_dofadr[m.joint(n).id] for n in joints])
        self.actuator_index = np.array([m.actuator(n).id for n in joints])
        self.joint_index = np.array([m.joint(n).id for n in joints])
        self.pin_q_index = robot.joint_q_indices(joints)
        self.pin_v_index = np.array([robot.model.joints[robot.model.getJointId(n)].idx_v for n in joints])
        self.effort = np.array(robot.model.effortLimit)[self.pin_v_index]
        self.groups = [joint_group(n) for n in joints]
        self.driven = robot.controlled_mask[self.pin_v_index] > 0.0
        self.contact_geoms = [g for link in setup.contact_links for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(link).id]
        self.floor_geom = m.geom(FLOOR).id
        self.sole_frame_ids = [robot.frame_id(f) for f in self.SOLE_FRAMES]
        self._pdata = robot.model.createData()
        # reflected inertia of each joint at the reference posture: M_ii (pinocchio CRBA) + rotor armature
        self.reflected_inertia = reflected_inertia(robot, setup.srdf)[self.pin_v_index]

    # ------------------------------------------------------------------------------------------- servos

    def servo_gains(self, servos: ServoSettings) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) per actuated joint: kd = 2 ζ √(kp · reflected inertia)."""
        kp = np.array([servos.kp[g] for g in self.groups])
        kd = 2.0 * servos.damping_ratio * np.sqrt(kp * self.reflected_inertia)
        return kp, kd

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """Contact-consistent static joint torques at configuration ``q`` (pinocchio), per actuated joint.

        τ = g_a(q) − J_c,aᵀ f, with f the least-norm sole wrenches (LOCAL frames) such that g_b(q) = J_c,bᵀ f.
        """
        model, data = self.robot.model, self._pdata
        gravity = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        jac = np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL) for f in self.sole_frame_ids])
        wrenches = np.linalg.lstsq(jac[:, :6].T, gravity[:6], rcond=None)[0]
        return (gravity - jac.T @ wrenches)[self.pin_v_index]

    def _commands(self, q_ref: np.ndarray, v_ref: np.ndarray, servos: ServoSettings) -> tuple[np.ndarray, ...]:
        """Set the actuators for ``servos``; the commanded joints (T, n), the actuator inputs u (T, n) such that
        force = kp·u − kp·q − kd·q̇ = kp (q_r − q) + kd (q̇_r − q̇) + τ_g (q̇_r = 0 without velocity feed-forward),
        and the input (n,) that holds the first commanded posture at rest."""
        m = self.model
        kp, kd = self.servo_gains(servos)
        m.actuator_gainprm[self.actuator_index] = 0.0
        m.actuator_biasprm[self.actuator_index] = 0.0
        m.actuator_gainprm[self.actuator_index, 0] = kp
        m.actuator_biasprm[self.actuator_index, 1] = -kp
        m.actuator_biasprm[self.actuator_index, 2] = -kd
        m.jnt_actfrclimited[self.joint_index] = 1
        limit = servos.torque_limit_scale * self.effort
        m.jnt_actfrcrange[self.joint_index] = np.column_stack([-limit, limit])
        joints_ref = q_ref[:, self.pin_q_index]
        vel_ref = v_ref[:, self.pin_v_index] if servos.velocity_feedforward else np.zeros_like(joints_ref)
        torque_ref = (np.array([self.gravity_torques(q) for q in q_ref]) if servos.gravity_feedforward
                      else np.zeros_like(joints_ref))
        return joints_ref, joints_ref + (kd * vel_ref + torque_ref) / kp, joints_ref[0] + torque_ref[0] / kp

    # ------------------------------------------------------------------------------------------- state

    def _set_state(self, q: np.ndarray) -> None:
        d = self.data
        self.mujoco.mj_resetData(self.model, d)
        d.qpos[:7] = xyzquat_to_mujoco(q[:7])
        d.qpos[self.qpos_index] = q[self.pin_q_index]

    def _place_floor(self, q0: np.ndarray) -> None:
        """Put the floor under the lowest sole-box corner at ``q0`` (pinocchio configuration)."""
        m, d = self.model, self.data
        self._set_state(q0)
        self.mujoco.mj_kinematics(m, d)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        lowest = min(float((d.geom_xpos[g] + (signs * m.geom_size[g]) @ d.geom_xmat[g].reshape(3, 3).T)[:, 2].min())
                     for g in self.contact_geoms)
        m.geom_pos[self.floor_geom] = [0.0, 0.0, lowest]

    def _fallen(self, base0: pin.SE3, base: pin.SE3) -> bool:
        tilt = float(np.arccos(np.clip(base.rotation[2, 2], -1.0, 1.0)))
        drop = base0.translation[2] - base.translation[2]
        return drop > self.setup.base_drop_m or tilt > np.radians(self.setup.base_tilt_deg) or not np.all(np.isfinite(self.data.qpos))

    # ------------------------------------------------------------------------------------------ tracking

    def _record(self, command: np.ndarray, substeps: int, limit: np.ndarray) -> _Recording:
        """Step the servos on ``command`` (linear between samples, ``substeps`` physics steps per sample) and
        sample the state every ``substeps`` steps until the end or the fall."""
        mujoco, m, d = self.mujoco, self.model, self.data
        n = command.shape[0]
        out = _Recording(np.zeros((n, len(self.joint_names))), np.zeros((n, len(self.joint_names))), np.zeros((n, 7)), 0, None)
        base0 = pin.XYZQUATToSE3(mujoco_to_xyzquat(d.qpos[:7]))
        for k in range(n):
            out.positions[k], out.velocities[k] = d.qpos[self.qpos_index], d.qvel[self.dof_index]
            out.bases[k] = mujoco_to_xyzquat(d.qpos[:7])
            out.saturated += int(np.sum(np.abs(d.qfrc_actuator[self.dof_index]) >= limit * (1.0 - 1e-9)))
            if self._fallen(base0, pin.XYZQUATToSE3(out.bases[k])):
                out.fell_at = k
                break
            for s in range(substeps if k < n - 1 else 0):
                w = s / substeps
                d.ctrl[:] = (1.0 - w) * command[k] + w * command[k + 1]
                mujoco.mj_step(m, d)
        count = n if out.fell_at is None else out.fell_at + 1
        out.positions, out.velocities, out.bases = out.positions[:count], out.velocities[:count], out.bases[:count]
        return out

    def track(self, times_s: np.ndarray, q_ref: np.ndarray, v_ref: np.ndarray, servos: ServoSettings,
              source: str = "physics") -> PhysicsRun:
        """Track the commanded motion ``q_ref`` (T, nq), ``v_ref`` (T, nv) sampled at ``times_s`` (uniform).

        The robot starts at rest in ``q_ref[0]`` on a floor under its soles, stands for ``settle_s`` holding
        it, then follows the reference; measured samples are taken on the reference's stamps while it has not
        fallen.
        """
        times_s = np.asarray(times_s, dtype=float)
        step = self.setup.timestep_s
        sample_dt = float(times_s[1] - times_s[0])
        substeps = int(round(sample_dt / step))
        if substeps < 1 or abs(substeps * step - sample_dt) > 1e-9 * max(sample_dt, 1.0):
            msg = f"{source}: sample period {sample_dt} s is not a multiple of the physics step {step} s"
            raise ConfigError(msg)
        joints_ref, command, hold = self._commands(q_ref, v_ref, servos)
        self._place_floor(q_ref[0])
        self._set_state(q_ref[0])
        self.mujoco.mj_forward(self.model, self.data)
        for _ in range(int(round(self.setup.settle_s / step))):
            self.data.ctrl[:] = hold
            self.mujoco.mj_step(self.model, self.data)
        rec = self._record(command, substeps, servos.torque_limit_scale * self.effort)
        stamps = times_s[: rec.positions.shape[0]].copy()
        trajectory = JointTrajectory(stamps, list(self.joint_names), rec.positions, rec.bases, source=f"{source} ({servos.name} servos)")
        reference = JointTrajectory(stamps.copy(), list(self.joint_names), joints_ref[: stamps.size].copy(),
                                    q_ref[: stamps.size, :7].copy(), source=f"{source} (reference)")
        error = (rec.positions - reference.positions)[:, self.driven]
        return PhysicsRun(
            trajectory=trajectory, velocities=rec.velocities, reference=reference, servos=servos,
            fell=rec.fell_at is not None,
            fall_time_s=None if rec.fell_at is None else float(stamps[rec.fell_at] - stamps[0]),
            tracking_rms_rad=float(np.sqrt(np.mean(error**2))),
            tracking_max_rad=float(np.abs(error).max()),
            sole_motion=self.sole_motion(trajectory),
            saturation_share=rec.saturated / float(stamps.size * len(self.joint_names)),
        )

    def sole_motion(self, trajectory: JointTrajectory) -> dict[str, tuple[float, float]]:
        """Per sole frame: largest translation [m] and rotation [rad] from its placement at the first sample."""
        model, data = self.robot.model, self._pdata
        q = np.tile(self.robot.q_reference, (trajectory.n_samples, 1))
        q[:, :7] = trajectory.base_poses
        q[:, self.pin_q_index] = trajectory.positions
        placements: dict[str, list[pin.SE3]] = {f: [] for f in self.SOLE_FRAMES}
        for qk in q:
            pin.framesForwardKinematics(model, data, qk)
            for name, fid in zip(self.SOLE_FRAMES, self.sole_frame_ids):
                placements[name].append(pin.SE3(data.oMf[fid]))
        return {name: (max(float(np.linalg.norm(p.translation - seq[0].translation)) for p in seq),
                       max(float(np.linalg.norm(pin.log3(seq[0].actInv(p).rotation))) for p in seq))
                for name, seq in placements.items()}

    def track_run(self, run: "ScenarioRun", servos: ServoSettings | str = "nominal") -> PhysicsRun:
        """Track a simulated scenario (:func:`sot_sim.scenarios.simulate_scenario`) with ``servos`` (a setting
        or the name of one of ``config/physics.yaml``)."""
        if isinstance(servos, str):
            servos = self.setup.servo(servos)
        result = run.result
        return self.track(result.times_s, result.configurations, result.velocities, servos,
                          source=f"physics scenario {run.scenario.id}")
