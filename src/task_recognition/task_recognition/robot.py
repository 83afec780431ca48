"""Robot model loading from a small YAML description.

The robot description file (``config/robot.yaml``) names a URDF, optionally an SRDF holding reference
configurations, the reference configuration to start from, and whether the root is a free flyer::

    urdf: package://example-robot-data/robots/talos_data/robots/talos_reduced.urdf
    srdf: package://example-robot-data/robots/talos_data/srdf/talos.srdf
    reference_configuration: half_sitting
    free_flyer: true
    locked_joints: [gripper_left_joint, gripper_right_joint]   # never moved by the stack of tasks

``package://NAME/...`` is resolved in the ``share`` directories that pip-installed packages use
(``<site-packages>/cmeel.prefix/share``, ``<prefix>/share``) and in ``AMENT_PREFIX_PATH``; plain paths are
relative to the YAML file. Any URDF that pinocchio loads works with only a config change.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .config import load_yaml, require, share_directories
from .errors import ConfigError, ModelError


def resolve_path(spec: str, base_dir: Path) -> Path:
    """Resolve ``package://pkg/rel`` or a path relative to ``base_dir`` to an existing file."""
    if spec.startswith("package://"):
        package, _, rel = spec[len("package://"):].partition("/")
        for share in share_directories():
            candidate = share / package / rel
            if candidate.exists():
                return candidate
        msg = f"cannot find {spec!r}: package {package!r} is not in any share directory ({len(share_directories())} searched)"
        raise ModelError(msg)
    path = Path(spec).expanduser()
    if not path.is_absolute():
        path = base_dir / path
    if not path.exists():
        msg = f"file {path} does not exist"
        raise ModelError(msg)
    return path


@dataclass
class RobotModel:
    """A pinocchio model with its reference configuration and actuated-joint bookkeeping.

    ``actuated_joints`` are the names of the 1-DoF joints (everything but the root), in model order; these
    are the names a ``sensor_msgs/JointState`` carries.
    """

    model: pin.Model
    q_reference: np.ndarray  # (nq,)
    free_flyer: bool
    source: str
    locked_joints: list[str] = field(default_factory=list)
    actuated_joints: list[str] = field(default_factory=list)
    controlled_mask: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (nv,) 1 where the joint is driven
    urdf_path: Path | None = None  # the URDF file (its visual meshes are drawn by the HTML report)
    srdf_path: Path | None = None  # the SRDF file (reference configurations, rotor parameters), if any

    def __post_init__(self) -> None:
        first = 2 if self.free_flyer else 1
        self.actuated_joints = [self.model.names[j] for j in range(first, self.model.njoints)]
        self.controlled_mask = np.ones(self.model.nv)
        for name in self.locked_joints:
            if not self.model.existJointName(name):
                msg = f"robot model {self.source}: locked joint {name!r} does not exist"
                raise ModelError(msg)
            self.controlled_mask[self.model.joints[self.model.getJointId(name)].idx_v] = 0.0
        for j in range(first, self.model.njoints):
            if self.model.joints[j].nq != 1:
                msg = f"{self.source}: joint {self.model.names[j]!r} has nq={self.model.joints[j].nq}; only 1-DoF joints are supported below the root"
                raise ModelError(msg)

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def root_nq(self) -> int:
        """Size of the root joint's configuration (7 for a free flyer, 0 otherwise)."""
        return 7 if self.free_flyer else 0

    @property
    def controlled_joints(self) -> list[str]:
        """Actuated joints the stack of tasks drives (all but ``locked_joints``): a recording must carry them."""
        locked = set(self.locked_joints)
        return [name for name in self.actuated_joints if name not in locked]

    def velocity_limits(self) -> dict[str, float]:
        """Velocity limit [rad/s] of every actuated joint (URDF ``<limit velocity>``; inf where unset)."""
        limits = {}
        for name in self.actuated_joints:
            value = float(self.model.velocityLimit[self.model.joints[self.model.getJointId(name)].idx_v])
            limits[name] = value if 0.0 < value < 1e30 else float("inf")
        return limits

    def frame_id(self, name: str) -> int:
        """Index of frame ``name``; a :class:`ModelError` names the model if it has no such frame."""
        if not self.model.existFrame(name):
            msg = f"robot model {self.source} has no frame {name!r}"
            raise ModelError(msg)
        return self.model.getFrameId(name)

    def joint_q_indices(self, names: list[str]) -> np.ndarray:
        """Configuration indices of the actuated joints ``names`` (unknown names raise)."""
        idx = []
        for name in names:
            if not self.model.existJointName(name):
                msg = f"robot model {self.source} has no joint {name!r}"
                raise ModelError(msg)
            idx.append(self.model.joints[self.model.getJointId(name)].idx_q)
        return np.asarray(idx, dtype=int)

    def joint_limit_violations(self, q: np.ndarray, tol: float = 1e-9) -> list[tuple[str, float, float, float]]:
        """Actuated joints out of their limits as ``(name, value, lower, upper)`` [rad]."""
        out = []
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        for name, i in zip(self.actuated_joints, self.joint_q_indices(self.actuated_joints)):
            if q[i] < lo[i] - tol or q[i] > hi[i] + tol:
                out.append((name, float(q[i]), float(lo[i]), float(hi[i])))
        return out


def load_robot(path: str | Path) -> RobotModel:
    """Load the robot described by the YAML file ``path`` (see module docstring)."""
    path = Path(path)
    doc = load_yaml(path)
    where = str(path)
    urdf = resolve_path(str(require(doc, "urdf", where)), path.parent)
    free_flyer = bool(doc.get("free_flyer", True))
    try:
        if free_flyer:
            model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
        else:
            model = pin.buildModelFromUrdf(str(urdf))
    except Exception as err:  # pinocchio raises bare RuntimeError/ValueError
        msg = f"{where}: cannot load URDF {urdf}: {err}"
        raise ModelError(msg) from err
    q_ref = pin.neutral(model)
    ref_name = doc.get("reference_configuration")
    srdf = None
    if doc.get("srdf"):
        srdf = resolve_path(str(doc["srdf"]), path.parent)
        try:
            pin.loadReferenceConfigurations(model, str(srdf), False)
        except Exception as err:
            msg = f"{where}: cannot load SRDF {srdf}: {err}"
            raise ModelError(msg) from err
    if ref_name:
        names = [entry.key() for entry in model.referenceConfigurations]
        if ref_name not in names:
            msg = f"{where}: reference_configuration {ref_name!r} not in the SRDF (has {names})"
            raise ConfigError(msg)
        q_ref = np.array(model.referenceConfigurations[ref_name])
    locked = doc.get("locked_joints", []) or []
    if not isinstance(locked, list):
        msg = f"{where}: locked_joints must be a list of joint names"
        raise ConfigError(msg)
    return RobotModel(
        model=model, q_reference=q_ref, free_flyer=free_flyer, source=str(urdf.name), locked_joints=[str(n) for n in locked],
        urdf_path=urdf, srdf_path=srdf,
    )


def rotor_armature(robot: RobotModel, srdf: Path | None) -> np.ndarray:
    """Reflected rotor inertia I_rotor · N² per velocity index (nv,) from the SRDF's ``rotor_params`` (zeros
    without an SRDF)."""
    model = robot.model.copy()
    if srdf is None:
        return np.zeros(model.nv)
    try:
        pin.loadRotorParameters(model, str(srdf), False)
    except Exception as err:  # pinocchio raises bare RuntimeError / ValueError
        msg = f"cannot read rotor parameters from {srdf}: {err}"
        raise ConfigError(msg) from err
    return np.asarray(model.rotorInertia) * np.asarray(model.rotorGearRatio) ** 2


def reflected_inertia(robot: RobotModel, srdf: Path | None) -> np.ndarray:
    """Each joint's reflected inertia (nv,): the joint-space inertia's diagonal at the reference configuration
    (pinocchio CRBA) plus the rotor armature of ``srdf`` (:func:`rotor_armature`)."""
    model = robot.model
    return np.diag(pin.crba(model, model.createData(), robot.q_reference)) + rotor_armature(robot, srdf)
