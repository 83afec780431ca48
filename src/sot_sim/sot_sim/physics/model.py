"""The MuJoCo model of the robot: the project's URDF without meshes, with the sole boxes of the contact URDF,
a free-floating base, a floor, rotor armature from the SRDF and one affine (servo) actuator per joint."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from task_recognition.errors import ConfigError
from task_recognition.robot import RobotModel, rotor_armature

from .settings import PhysicsSetup

FLOOR = "floor"  # name of the floor geom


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


def compile_model(robot: RobotModel, setup: PhysicsSetup):
    """The compiled ``mujoco.MjModel``: ``setup``'s URDF (:func:`mujoco_urdf`) with a free joint on its root
    link, a floor plane, the SRDF armature on every joint of ``robot`` and one affine actuator per joint (its
    gains are set per run), ``implicitfast`` integration at ``setup.timestep_s``."""
    import mujoco

    if not robot.free_flyer:
        msg = f"{setup.source}: the physics backend needs a free-flyer robot model"
        raise ConfigError(msg)
    spec = mujoco.MjSpec.from_string(mujoco_urdf(setup))
    spec.worldbody.first_body().add_freejoint()  # the URDF's root link: pinocchio's free-flyer body
    spec.option.timestep = setup.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    friction = [setup.friction, 0.005, 0.0001]
    spec.worldbody.add_geom(name=FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0], friction=friction)
    armature = rotor_armature(robot, setup.srdf)
    for name in robot.actuated_joints:
        joint = spec.joint(name)
        if joint is None:
            msg = f"{setup.source}: MuJoCo's model of {setup.urdf.name} has no joint {name!r}"
            raise ConfigError(msg)
        joint.armature = float(armature[robot.model.joints[robot.model.getJointId(name)].idx_v])
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    for link in setup.contact_links:
        for geom in spec.body(link).geoms:
            geom.friction = friction
    try:
        return spec.compile()
    except ValueError as err:
        msg = f"{setup.source}: MuJoCo cannot compile {setup.urdf.name}: {err}"
        raise ConfigError(msg) from err


def xyzquat_to_mujoco(pose: np.ndarray) -> np.ndarray:
    """pinocchio's ``[x, y, z, qx, qy, qz, qw]`` as MuJoCo's free-joint ``[x, y, z, qw, qx, qy, qz]``."""
    return np.concatenate([pose[:3], [pose[6]], pose[3:6]])


def mujoco_to_xyzquat(qpos7: np.ndarray) -> np.ndarray:
    """MuJoCo's free-joint ``[x, y, z, qw, qx, qy, qz]`` as pinocchio's ``[x, y, z, qx, qy, qz, qw]``."""
    return np.concatenate([qpos7[:3], qpos7[4:7], [qpos7[3]]])
