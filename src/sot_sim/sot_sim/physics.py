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
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from task_recognition.config import config_file, load_yaml, require, typed_fields
from task_recognition.errors import ConfigError, ModelError
from task_recognition.robot import RobotModel, resolve_path
from task_recognition.trajectory import JointTrajectory

if TYPE_CHECKING:
    import mujoco

    from .scenarios import ScenarioRun

JOINT_GROUPS = ("leg", "torso", "arm", "gripper", "head")  # servo gain groups, by joint-name prefix
SERVO_VARIANTS = ("nominal", "soft", "stiff")  # the servo settings of config/physics.yaml


def joint_group(name: str) -> str:
    """The servo gain group of joint ``name`` (its name's prefix: ``leg_left_4_joint`` → ``leg``)."""
    for group in JOINT_GROUPS:
        if name.startswith(group):
            return group
    msg = f"joint {name!r} belongs to no servo group (known prefixes: {', '.join(JOINT_GROUPS)})"
    raise ConfigError(msg)


@dataclass(frozen=True)
class ServoSettings:
    """Gains, feed-forward and torque limits of the joint position servos.

    Attributes:
        kp: proportional gain per joint group [N·m/rad] (keys: :data:`JOINT_GROUPS`).
        damping_ratio: ζ of each joint's servo on its own reflected inertia.
        gravity_feedforward: add the contact-consistent gravity torque of the reference posture.
        velocity_feedforward: damp the velocity error q̇_r − q̇ (else −q̇: a pure position servo).
        torque_limit_scale: torques are clamped to this × the URDF effort limits.
        name: the setting's name (``nominal``, ``soft``, ``stiff`` or user-given).
    """

    kp: dict[str, float] = field(default_factory=lambda: {"leg": 1000.0, "torso": 1000.0, "arm": 500.0, "gripper": 500.0, "head": 300.0})
    damping_ratio: float = 1.0
    gravity_feedforward: bool = True
    velocity_feedforward: bool = False
    torque_limit_scale: float = 1.0
    name: str = "nominal"

    def validate(self, where: str) -> None:
        missing = [g for g in JOINT_GROUPS if g not in self.kp]
        unknown = sorted(set(self.kp) - set(JOINT_GROUPS))
        if missing or unknown:
            msg = f"{where}: kp must give exactly the groups {', '.join(JOINT_GROUPS)} (missing {missing}, unknown {unknown})"
            raise ConfigError(msg)
        for group, value in self.kp.items():
            if not (np.isfinite(value) and value > 0.0):
                msg = f"{where}: kp.{group} must be > 0, got {value}"
                raise ConfigError(msg)
        if not (np.isfinite(self.damping_ratio) and self.damping_ratio >= 0.0):
            msg = f"{where}: damping_ratio must be >= 0, got {self.damping_ratio}"
            raise ConfigError(msg)
        if not (np.isfinite(self.torque_limit_scale) and self.torque_limit_scale > 0.0):
            msg = f"{where}: torque_limit_scale must be > 0, got {self.torque_limit_scale}"
            raise ConfigError(msg)

    @staticmethod
    def from_dict(doc: Any, where: str, name: str) -> "ServoSettings":
        if not isinstance(doc, dict):
            msg = f"{where}: must be a mapping"
            raise ConfigError(msg)
        rest = {k: v for k, v in doc.items() if k not in ("kp", "name")}
        values = typed_fields(ServoSettings, rest, where)
        kp_doc = doc.get("kp", ServoSettings().kp)
        if not isinstance(kp_doc, dict):
            msg = f"{where}: kp must be a mapping of joint group -> gain"
            raise ConfigError(msg)
        try:
            kp = {str(k): float(v) for k, v in kp_doc.items()}
        except (TypeError, ValueError) as err:
            msg = f"{where}: kp values must be numbers ({kp_doc!r})"
            raise ConfigError(msg) from err
        values.update(kp=kp, name=name)
        settings = ServoSettings(**values)
        settings.validate(where)
        return settings


@dataclass(frozen=True)
class PhysicsSetup:
    """Contents of ``config/physics.yaml``: model sources, step, recording rate, fall thresholds, servo settings."""

    urdf: Path
    contact_urdf: Path
    contact_links: tuple[str, ...]
    srdf: Path | None
    timestep_s: float = 0.001
    settle_s: float = 0.5
    friction: float = 1.0
    base_drop_m: float = 0.15
    base_tilt_deg: float = 30.0
    servos: dict[str, ServoSettings] = field(default_factory=dict)
    source: str = "physics.yaml"

    def servo(self, name: str) -> ServoSettings:
        """The servo setting ``name`` of the file; an unknown name is a :class:`ConfigError` listing them."""
        if name not in self.servos:
            msg = f"{self.source}: no servo setting {name!r} (has: {', '.join(self.servos)})"
            raise ConfigError(msg)
        return self.servos[name]


def _positive(doc: dict, key: str, default: float, where: str, allow_zero: bool = False) -> float:
    try:
        value = float(doc.get(key, default))
    except (TypeError, ValueError):
        value = float("nan")
    if not (np.isfinite(value) and (value > 0.0 or allow_zero and value == 0.0)):
        msg = f"{where}: {key} must be a {'non-negative' if allow_zero else 'positive'} number, got {doc.get(key)!r}"
        raise ConfigError(msg)
    return value


def _expect(value: Any, kind: type, message: str) -> Any:
    """``value`` if it is a non-empty ``kind``, else a :class:`ConfigError` with ``message``."""
    if not isinstance(value, kind) or not value:
        raise ConfigError(message)
    return value


def load_physics_setup(path: str | Path | None = None) -> PhysicsSetup:
    """Load and validate ``config/physics.yaml`` (default: the installed or source-tree copy)."""
    path = Path(path) if path is not None else config_file("physics.yaml", "sot_sim")
    doc = load_yaml(path)
    where = str(path)
    try:
        urdf = resolve_path(str(require(doc, "urdf", where)), path.parent)
        contact_urdf = resolve_path(str(require(doc, "contact_urdf", where)), path.parent)
        srdf = resolve_path(str(doc["srdf"]), path.parent) if doc.get("srdf") else None
    except ModelError as err:
        raise ConfigError(f"{where}: {err}") from err
    links = _expect(require(doc, "contact_links", where), list, f"{where}: contact_links must be a non-empty list of link names")
    fall = _expect(doc.get("fall", {"base_drop_m": 0.15}), dict, f"{where}: fall must be a mapping")
    servo_docs = _expect(require(doc, "servos", where), dict, f"{where}: servos must be a non-empty mapping of name -> settings")
    servos = {str(n): ServoSettings.from_dict(d, f"{where} servos.{n}", str(n)) for n, d in servo_docs.items()}
    return PhysicsSetup(
        urdf=urdf,
        contact_urdf=contact_urdf,
        contact_links=tuple(str(n) for n in links),
        srdf=srdf,
        timestep_s=_positive(doc, "timestep_s", 0.001, where),
        settle_s=_positive(doc, "settle_s", 0.5, where, allow_zero=True),
        friction=_positive(doc, "friction", 1.0, where),
        base_drop_m=_positive(fall, "base_drop_m", 0.15, f"{where} fall"),
        base_tilt_deg=_positive(fall, "base_tilt_deg", 30.0, f"{where} fall"),
        servos=servos,
        source=where,
    )


# ------------------------------------------------------------------------------------------ the model


def mujoco_urdf(setup: PhysicsSetup) -> str:
    """The URDF text MuJoCo compiles: links and joints of ``setup.urdf`` without meshes, the contact links'
    box collisions of ``setup.contact_urdf``, and the importer options (no static-body fusion, so that every
    URDF link keeps its body and frame)."""
    try:
        root = ET.parse(setup.urdf).getroot()
        boxes_root = ET.parse(setup.contact_urdf).getroot()
    except (ET.ParseError, OSError) as err:
        msg = f"{setup.source}: cannot read the URDFs: {err}"
        raise ConfigError(msg) from err
    boxes = {}
    for link in boxes_root.findall("link"):
        if link.get("name") in setup.contact_links:
            boxes[link.get("name")] = [c for c in link.findall("collision") if c.find("geometry/box") is not None]
    missing = [name for name in setup.contact_links if not boxes.get(name)]
    if missing:
        msg = f"{setup.source}: {setup.contact_urdf.name} has no box collision on link {missing[0]!r}"
        raise ConfigError(msg)
    for child in list(root):
        if child.tag not in ("link", "joint"):  # transmissions, gazebo tags, former <mujoco> options
            root.remove(child)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
        for collision in boxes.get(link.get("name"), []):
            link.append(collision)
    options = ET.SubElement(root, "mujoco")
    ET.SubElement(options, "compiler", {"fusestatic": "false", "discardvisual": "true", "balanceinertia": "true"})
    return ET.tostring(root, encoding="unicode")


def rotor_armature(robot: RobotModel, srdf: Path | None) -> np.ndarray:
    """Reflected rotor inertia I_rotor · N² per velocity index (nv,) from the SRDF's ``rotor_params``."""
    model = robot.model.copy()
    if srdf is None:
        return np.zeros(model.nv)
    try:
        pin.loadRotorParameters(model, str(srdf), False)
    except Exception as err:  # pinocchio raises bare RuntimeError
        msg = f"cannot read rotor parameters from {srdf}: {err}"
        raise ConfigError(msg) from err
    return np.asarray(model.rotorInertia) * np.asarray(model.rotorGearRatio) ** 2


def _xyzquat_to_mujoco(pose: np.ndarray) -> np.ndarray:
    return np.concatenate([pose[:3], [pose[6]], pose[3:6]])


def _mujoco_to_xyzquat(qpos7: np.ndarray) -> np.ndarray:
    return np.concatenate([qpos7[:3], qpos7[4:7], [qpos7[3]]])


@dataclass
class PhysicsRun:
    """A stack's motion as tracked by the dynamic robot.

    Attributes:
        trajectory: measured joint positions and base poses at the recording rate (what the recognizer sees);
            shorter than the reference when the robot fell.
        velocities: measured joint velocities (T, n) [rad/s] on the same samples.
        reference: the commanded (kinematic) motion on the same stamps.
        servos: the servo settings used.
        fell: the base dropped or tilted beyond the fall thresholds; ``fall_time_s`` from the motion start.
        tracking_rms_rad: RMS of measured − commanded over the driven joints and samples.
        tracking_max_rad: largest |measured − commanded|.
        sole_motion: per contact sole frame, (largest translation [m], largest rotation [rad]) from its
            placement at the first sample.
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

    def summary(self) -> dict[str, Any]:
        """JSON-able figures of the run."""
        return {
            "servos": self.servos.name,
            "fell": self.fell,
            "fall_time_s": self.fall_time_s,
            "tracking_rms_rad": self.tracking_rms_rad,
            "tracking_max_rad": self.tracking_max_rad,
            "sole_motion": {k: {"translation_mm": t * 1e3, "rotation_deg": np.degrees(r)} for k, (t, r) in self.sole_motion.items()},
            "saturation_share": self.saturation_share,
        }


class PhysicsSimulator:
    """The MuJoCo Talos and its servos, for a pinocchio :class:`RobotModel` of the same URDF.

    One instance compiles the model once and tracks any number of motions (:meth:`track`), each from a fresh
    state.
    """

    SOLE_FRAMES = ("left_sole_link", "right_sole_link")  # pinocchio frames of the soles (support wrenches)

    def __init__(self, robot: RobotModel, setup: PhysicsSetup) -> None:
        import mujoco

        self.mujoco = mujoco
        self.robot = robot
        self.setup = setup
        spec = mujoco.MjSpec.from_string(mujoco_urdf(setup))
        if not robot.free_flyer:
            msg = f"{setup.source}: the physics backend needs a free-flyer robot model"
            raise ConfigError(msg)
        spec.worldbody.first_body().add_freejoint()  # the URDF's root link: pinocchio's free-flyer body
        spec.option.timestep = setup.timestep_s
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        self.floor_name = "floor"
        spec.worldbody.add_geom(name=self.floor_name, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0],
                                friction=[setup.friction, 0.005, 0.0001])
        armature = rotor_armature(robot, setup.srdf)
        joints = robot.actuated_joints
        v_index = [robot.model.joints[robot.model.getJointId(n)].idx_v for n in joints]
        for name, iv in zip(joints, v_index):
            joint = spec.joint(name)
            if joint is None:
                msg = f"{setup.source}: MuJoCo's model of {setup.urdf.name} has no joint {name!r}"
                raise ConfigError(msg)
            joint.armature = float(armature[iv])
            actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        for link in setup.contact_links:
            body = spec.body(link)
            for geom in body.geoms:
                geom.friction = [setup.friction, 0.005, 0.0001]
        try:
            self.model = spec.compile()
        except ValueError as err:
            msg = f"{setup.source}: MuJoCo cannot compile {setup.urdf.name}: {err}"
            raise ConfigError(msg) from err
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.joint_names = list(joints)
        self.qpos_index = np.array([m.jnt_qposadr[m.joint(n).id] for n in joints])
        self.dof_index = np.array([m.jnt_dofadr[m.joint(n).id] for n in joints])
        self.pin_q_index = robot.joint_q_indices(joints)
        self.pin_v_index = np.array(v_index)
        self.effort = np.array(robot.model.effortLimit)[self.pin_v_index]
        self.groups = [joint_group(n) for n in joints]
        self.driven = robot.controlled_mask[self.pin_v_index] > 0.0
        self.contact_geoms = [g for link in setup.contact_links for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(link).id]
        self.floor_geom = m.geom(self.floor_name).id
        self.sole_frame_ids = [robot.frame_id(f) for f in self.SOLE_FRAMES]
        # reflected inertia of each joint at the reference posture: M_ii (pinocchio CRBA) + armature
        pdata = robot.model.createData()
        mass = pin.crba(robot.model, pdata, robot.q_reference)
        self.reflected_inertia = np.diag(mass)[self.pin_v_index] + armature[self.pin_v_index]
        self._pdata = pdata

    # ------------------------------------------------------------------------------------ servo helpers

    def servo_gains(self, servos: ServoSettings) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) per actuated joint."""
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
        torque = gravity - jac.T @ wrenches
        return torque[self.pin_v_index]

    def _configure(self, servos: ServoSettings) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        kp, kd = self.servo_gains(servos)
        for k, name in enumerate(self.joint_names):
            a = m.actuator(name).id
            m.actuator_gainprm[a, :] = 0.0
            m.actuator_biasprm[a, :] = 0.0
            m.actuator_gainprm[a, 0] = kp[k]
            m.actuator_biasprm[a, 1] = -kp[k]
            m.actuator_biasprm[a, 2] = -kd[k]
            j = m.joint(name).id
            m.jnt_actfrclimited[j] = 1
            m.jnt_actfrcrange[j] = [-servos.torque_limit_scale * self.effort[k], servos.torque_limit_scale * self.effort[k]]
        return kp, kd

    def _place_floor(self, q0: np.ndarray) -> float:
        """Put the floor under the lowest sole-box corner at ``q0`` (pinocchio configuration); returns its z."""
        mujoco, m, d = self.mujoco, self.model, self.data
        self._set_state(q0)
        mujoco.mj_kinematics(m, d)
        lowest = np.inf
        for g in self.contact_geoms:
            half = m.geom_size[g]
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
            world = d.geom_xpos[g] + corners @ d.geom_xmat[g].reshape(3, 3).T
            lowest = min(lowest, float(world[:, 2].min()))
        m.geom_pos[self.floor_geom] = [0.0, 0.0, lowest]
        return lowest

    def _set_state(self, q: np.ndarray) -> None:
        d = self.data
        self.mujoco.mj_resetData(self.model, d)
        d.qpos[:7] = _xyzquat_to_mujoco(q[:7])
        d.qpos[self.qpos_index] = q[self.pin_q_index]
        d.qvel[:] = 0.0

    def _configuration(self) -> np.ndarray:
        """The current MuJoCo state as a pinocchio configuration (nq,)."""
        q = self.robot.q_reference.copy()
        q[:7] = _mujoco_to_xyzquat(self.data.qpos[:7])
        q[self.pin_q_index] = self.data.qpos[self.qpos_index]
        return q

    # ----------------------------------------------------------------------------------------- tracking

    def track(self, times_s: np.ndarray, q_ref: np.ndarray, v_ref: np.ndarray, servos: ServoSettings,
              source: str = "physics") -> PhysicsRun:
        """Track the commanded motion ``q_ref`` (T, nq), ``v_ref`` (T, nv) sampled at ``times_s`` (uniform).

        The robot starts at rest in ``q_ref[0]`` on a floor under its soles, stands for ``settle_s`` holding
        it, then follows the reference; measured samples are taken on the reference's stamps while it has not
        fallen.
        """
        mujoco, m, d, setup = self.mujoco, self.model, self.data, self.setup
        times_s = np.asarray(times_s, dtype=float)
        sample_dt = float(times_s[1] - times_s[0])
        substeps = int(round(sample_dt / setup.timestep_s))
        if substeps < 1 or abs(substeps * setup.timestep_s - sample_dt) > 1e-9 * max(sample_dt, 1.0):
            msg = f"{source}: sample period {sample_dt} s is not a multiple of the physics step {setup.timestep_s} s"
            raise ConfigError(msg)
        kp, kd = self._configure(servos)
        joints_ref = q_ref[:, self.pin_q_index]
        vel_ref = v_ref[:, self.pin_v_index] if servos.velocity_feedforward else np.zeros_like(joints_ref)
        torque_ref = (np.array([self.gravity_torques(q) for q in q_ref]) if servos.gravity_feedforward
                      else np.zeros_like(joints_ref))
        command = joints_ref + (kd * vel_ref + torque_ref) / kp  # u of force = kp·u − kp·q − kd·q̇

        self._place_floor(q_ref[0])
        self._set_state(q_ref[0])
        mujoco.mj_forward(m, d)
        hold = joints_ref[0] + torque_ref[0] / kp
        for _ in range(int(round(setup.settle_s / setup.timestep_s))):
            d.ctrl[:] = hold
            mujoco.mj_step(m, d)

        n = times_s.size
        measured = np.zeros((n, len(self.joint_names)))
        speeds = np.zeros_like(measured)
        bases = np.zeros((n, 7))
        saturated = 0
        limit = servos.torque_limit_scale * self.effort
        base0 = pin.XYZQUATToSE3(_mujoco_to_xyzquat(d.qpos[:7]).copy())
        tilt_max = np.radians(setup.base_tilt_deg)
        fell_at: int | None = None
        recorded = 0
        for k in range(n):
            measured[k] = d.qpos[self.qpos_index]
            speeds[k] = d.qvel[self.dof_index]
            bases[k] = _mujoco_to_xyzquat(d.qpos[:7])
            recorded = k + 1
            force = d.qfrc_actuator[self.dof_index]
            saturated += int(np.sum(np.abs(force) >= limit * (1.0 - 1e-9)))
            base = pin.XYZQUATToSE3(bases[k])
            tilt = float(np.arccos(np.clip(base.rotation[2, 2], -1.0, 1.0)))
            if base0.translation[2] - base.translation[2] > setup.base_drop_m or tilt > tilt_max or not np.all(np.isfinite(d.qpos)):
                fell_at = k
                break
            if k == n - 1:
                break
            for s in range(substeps):
                w = s / substeps
                d.ctrl[:] = (1.0 - w) * command[k] + w * command[k + 1]
                mujoco.mj_step(m, d)
        measured, bases, stamps = measured[:recorded], bases[:recorded], times_s[:recorded]
        trajectory = JointTrajectory(stamps.copy(), list(self.joint_names), measured, bases, source=f"{source} ({servos.name} servos)")
        reference = JointTrajectory(stamps.copy(), list(self.joint_names), joints_ref[:recorded].copy(),
                                    q_ref[:recorded, :7].copy(), source=f"{source} (reference)")
        error = (measured - joints_ref[:recorded])[:, self.driven]
        return PhysicsRun(
            trajectory=trajectory,
            velocities=speeds[:recorded],
            reference=reference,
            servos=servos,
            fell=fell_at is not None,
            fall_time_s=None if fell_at is None else float(stamps[fell_at] - stamps[0]),
            tracking_rms_rad=float(np.sqrt(np.mean(error**2))),
            tracking_max_rad=float(np.abs(error).max()),
            sole_motion=self.sole_motion(trajectory),
            saturation_share=saturated / float(recorded * len(self.joint_names)),
        )

    def sole_motion(self, trajectory: JointTrajectory) -> dict[str, tuple[float, float]]:
        """Per sole frame: largest translation [m] and rotation [rad] from its placement at the first sample."""
        model, data = self.robot.model, self._pdata
        q = np.tile(self.robot.q_reference, (trajectory.n_samples, 1))
        q[:, :7] = trajectory.base_poses
        q[:, self.pin_q_index] = trajectory.positions
        out = {}
        placements = {f: [] for f in self.SOLE_FRAMES}
        for qk in q:
            pin.framesForwardKinematics(model, data, qk)
            for name, fid in zip(self.SOLE_FRAMES, self.sole_frame_ids):
                placements[name].append(pin.SE3(data.oMf[fid]))
        for name, seq in placements.items():
            first = seq[0]
            moves = [first.actInv(p) for p in seq]
            out[name] = (max(float(np.linalg.norm(p.translation - first.translation)) for p in seq),
                         max(float(np.linalg.norm(pin.log3(mv.rotation))) for mv in moves))
        return out

    def track_run(self, run: "ScenarioRun", servos: ServoSettings | str = "nominal") -> PhysicsRun:
        """Track a simulated scenario (:func:`sot_sim.scenarios.simulate_scenario`) with ``servos`` (a setting
        or the name of one of ``config/physics.yaml``)."""
        if isinstance(servos, str):
            servos = self.setup.servo(servos)
        result = run.result
        return self.track(result.times_s, result.configurations, result.velocities, servos,
                          source=f"physics scenario {run.scenario.id}")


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
    from .scenarios import random_stack

    return random_stack(rng, pool, scenario_id=scenario_id, required_tasks=STANDING_TASKS, **kwargs)


def track_scenario(run: "ScenarioRun", robot: RobotModel, servos: ServoSettings | str = "nominal",
                   setup_path: str | Path | None = None) -> PhysicsRun:
    """Track a simulated scenario's joint motion with the dynamic Talos (servo setting by name or object)."""
    return physics_simulator(robot, setup_path).track_run(run, servos)
