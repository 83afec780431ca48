"""Settings of the physics backend: servo gains, feed-forward and torque limits (:class:`ServoSettings`), and
``config/physics.yaml`` (:class:`PhysicsSetup`: model sources, step, settling time, fall thresholds, servo
settings by name)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from task_recognition.config import config_file, load_yaml, require, typed_fields
from task_recognition.errors import ConfigError, ModelError
from task_recognition.robot import resolve_path

JOINT_GROUPS = ("leg", "torso", "arm", "gripper", "head")  # servo gain groups, by joint-name prefix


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
