"""Kinematics of the whole task pool along a motion: per-sample Jacobians, camera placements (pinocchio)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..configuration import Configuration
from ..motion import Motion
from ..pool import TaskPool
from ..robot import RobotModel
from ..tasks import ComTask, GazeTask, OrientationTask, PlacementTask, PositionTask, RelativePlacementTask, Task
from ..tasks.gaze_task import MIN_DEPTH, image_jacobian, twist_jacobian


@dataclass
class PoolKinematics:
    """Per-sample kinematics of the pool along the motion.

    ``jacobians[name]`` is (T, k, nv) with locked-joint columns zeroed. Every task's target is its value at
    the first sample, so ``jacobians[name] @ q̇`` is the velocity of e(t) = s(t) ⊖ s(0). Gaze Jacobians depend
    on the gazed point and are rebuilt by :meth:`gaze_jacobian` from the camera placements and Jacobians.
    """

    tasks: dict[str, Task]
    initial_values: dict[str, object]
    jacobians: dict[str, np.ndarray]
    camera_rotations: dict[str, np.ndarray] = field(default_factory=dict)  # (T, 3, 3)
    camera_positions: dict[str, np.ndarray] = field(default_factory=dict)  # (T, 3)
    camera_jacobians: dict[str, np.ndarray] = field(default_factory=dict)  # (T, 6, nv)
    support: np.ndarray | None = None  # (T, 6, nv)

    def every(self, step: int) -> "PoolKinematics":
        """Every ``step``-th sample (see :meth:`Motion.every`)."""
        if step <= 1:
            return self
        sub = {name: arr[::step] for name, arr in self.jacobians.items()}
        return PoolKinematics(
            self.tasks,
            self.initial_values,
            sub,
            {n: a[::step] for n, a in self.camera_rotations.items()},
            {n: a[::step] for n, a in self.camera_positions.items()},
            {n: a[::step] for n, a in self.camera_jacobians.items()},
            None if self.support is None else self.support[::step],
        )

    def camera_points(self, name: str, point: np.ndarray) -> np.ndarray:
        """The world point ``point`` (3,) in the camera frame of gaze task ``name`` at every sample (T, 3); for
        points (B, 3), each of them (B, T, 3), with the same values as one at a time."""
        rel = point[..., None, :] - self.camera_positions[name]
        return np.einsum("tji,...tj->...ti", self.camera_rotations[name], rel)

    def gaze_jacobian(self, name: str, point: np.ndarray) -> np.ndarray:
        """Jacobian (T, 2, nv) of gaze task ``name`` when it gazes at world point ``point`` (3,) [m]; for points
        (B, 3), each of theirs (B, T, 2, nv), with the same values as one at a time."""
        return image_jacobian(self._gazed(name, point), self.camera_jacobians[name])

    def gaze_twist(self, name: str, point: np.ndarray) -> np.ndarray:
        """The twist part L(p_c) [-I, [p_c]ₓ] (T, 2, 6) of :meth:`gaze_jacobian`; for points (B, 3), (B, T, 2, 6)."""
        return twist_jacobian(self._gazed(name, point))

    def _gazed(self, name: str, point: np.ndarray) -> np.ndarray:
        """:meth:`camera_points` with depths below ``MIN_DEPTH`` clamped there (what the gaze Jacobian is taken at)."""
        p_c = self.camera_points(name, point)
        p_c[..., 2] = np.maximum(p_c[..., 2], MIN_DEPTH)
        return p_c


def pool_kinematics(
    motion: Motion, pool: TaskPool, names: list[str] | None = None, data: pin.Data | None = None,
    known: tuple[PoolKinematics, int] | None = None,
) -> PoolKinematics:
    """Jacobians of the support and of the pool tasks ``names`` (default: all, in pool order) at every sample of
    ``motion``: one pinocchio pass per sample for all tasks (:func:`frame_samples`), then each task's Jacobian
    for all samples at once (:func:`stacked_jacobian`). ``data``: pinocchio work space of ``pool.robot``'s model
    to reuse (``createData`` costs as much as ~35 samples of the whole pool's pass), overwritten. ``known``: the
    (unmasked) kinematics of ``motion.every(step)`` for at least these tasks, and ``step``: those samples are
    taken from it instead of being computed again (the same values: the same pinocchio calls on the same
    configurations, each sample's Jacobian computed alone)."""
    robot = pool.robot
    data = robot.model.createData() if data is None else data
    mask = robot.controlled_mask
    wanted = pool.names if names is None else [n for n in pool.names if n in names]
    tasks = {task.name: copy.copy(task) for task in pool.tasks if task.name in wanted}
    support = copy.copy(pool.support)
    conf0 = Configuration(robot, motion.configurations[0], data)
    initial: dict[str, object] = {}
    for name, task in tasks.items():
        if not isinstance(task, GazeTask):
            task.hold(conf0)
            initial[name] = task.get_target()
    support.hold(conf0)
    count = motion.configurations.shape[0]
    computed = np.ones(count, dtype=bool) if known is None else np.arange(count) % known[1] != 0
    samples = frame_samples(robot, motion.configurations[computed], [support, *tasks.values()], data)
    jac = {name: _masked(task, samples, mask) for name, task in tasks.items() if not isinstance(task, GazeTask)}
    gaze = [name for name, task in tasks.items() if isinstance(task, GazeTask)]
    frame = {name: tasks[name].frame_id for name in gaze}
    rot = {name: samples.rotations[frame[name]] for name in gaze}
    pos = {name: samples.translations[frame[name]] for name in gaze}
    cam = {name: samples.jacobians[frame[name]] * mask for name in gaze}
    kin = PoolKinematics(tasks, initial, jac, rot, pos, cam, _masked(support, samples, mask))
    return kin if known is None else _interleaved(kin, known[0], computed)


def _masked(task: Task, samples: FrameSamples, mask: np.ndarray) -> np.ndarray:
    """``stacked_jacobian(task, samples) * mask``: in place where the stacked Jacobian is a product of its own (no
    copy), on a copy where it is an array of ``samples`` (the CoM's, which another task may read too)."""
    jacobian = stacked_jacobian(task, samples)
    if jacobian is samples.com_jacobian:
        return jacobian * mask
    jacobian *= mask
    return jacobian


def _interleaved(computed: PoolKinematics, known: PoolKinematics, at: np.ndarray) -> PoolKinematics:
    """The kinematics of every sample: those of ``computed`` where ``at`` (T,) holds, those of ``known`` (the same
    tasks, at least) elsewhere, in sample order."""

    def merged(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        out = np.empty((at.size,) + a.shape[1:])
        out[at], out[~at] = a, b
        return out

    def each(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {name: merged(arr, b[name]) for name, arr in a.items()}

    return PoolKinematics(
        computed.tasks, computed.initial_values, each(computed.jacobians, known.jacobians),
        each(computed.camera_rotations, known.camera_rotations), each(computed.camera_positions, known.camera_positions),
        each(computed.camera_jacobians, known.camera_jacobians), merged(computed.support, known.support),
    )


@dataclass
class FrameSamples:
    """What the tasks read from pinocchio, at every sample (T) of a motion.

    ``jacobians[f]`` (T, 6, nv) is frame f's body Jacobian (``LOCAL``); ``rotations[f]`` (T, 3, 3) and
    ``translations[f]`` (T, 3) its placement in the world; ``log_jacobians[name]`` (T, 6, 6) or (T, 3, 3) the
    ``Jlog6`` / ``Jlog3`` of a placement-like task's error; ``actions[name]`` (T, 6, 6) the adjoint of fMref of
    a relative-placement task; ``com_jacobian`` (T, 3, nv).
    """

    jacobians: dict[int, np.ndarray]
    rotations: dict[int, np.ndarray]
    translations: dict[int, np.ndarray]
    log_jacobians: dict[str, np.ndarray]
    actions: dict[str, np.ndarray]
    com_jacobian: np.ndarray | None


def frame_samples(robot: RobotModel, configurations: np.ndarray, tasks: list[Task], data: pin.Data | None = None) -> FrameSamples:
    """One pinocchio pass per configuration (``computeJointJacobians``, then each frame the tasks read:
    ``updateFramePlacement``, ``getFrameJacobian``; ``jacobianCenterOfMass`` from the same joint placements),
    with the per-sample pinocchio work of the tasks' Jacobians (``Jlog6``/``Jlog3`` of their errors) in the same
    pass. ``tasks`` hold their targets (:meth:`Task.hold`); ``data`` is a work space to reuse (overwritten)."""
    model = robot.model
    data = model.createData() if data is None else data
    count, nv = configurations.shape[0], model.nv
    local = pin.ReferenceFrame.LOCAL
    frames = sorted({f for task in tasks for f in _frames(task)})
    placed = sorted({task.frame_id for task in tasks if isinstance(task, (PositionTask, OrientationTask, GazeTask))})
    jacobians = {f: np.empty((count, 6, nv)) for f in frames}
    homogeneous = {f: np.empty((count, 4, 4)) for f in placed}
    log_jacobians = {t.name: np.empty((count, 3, 3) if isinstance(t, OrientationTask) else (count, 6, 6))
                     for t in tasks if isinstance(t, (PlacementTask, RelativePlacementTask, OrientationTask))}
    actions = {t.name: np.empty((count, 6, 6)) for t in tasks if isinstance(t, RelativePlacementTask)}
    # what each sample computes, resolved once: (frame, its Jacobians, its placements or None), then per task kind
    per_frame = [(f, jacobians[f], homogeneous.get(f)) for f in frames]
    orientations = [(t.target.T, t.frame_id, log_jacobians[t.name]) for t in tasks if isinstance(t, OrientationTask)]
    placements_ = [(t.target.inverse(), t.frame_id, log_jacobians[t.name]) for t in tasks if isinstance(t, PlacementTask)]
    relatives = [(t.target.inverse(), t.reference_id, t.frame_id, actions[t.name], log_jacobians[t.name])
                 for t in tasks if isinstance(t, RelativePlacementTask)]
    com = np.empty((count, 3, nv)) if any(isinstance(t, ComTask) for t in tasks) else None
    for k, q in enumerate(configurations):
        pin.computeJointJacobians(model, data, q)
        placed_k = {}
        for f, jac, hom in per_frame:
            placed_k[f] = placement = pin.updateFramePlacement(model, data, f)  # a copy
            jac[k] = pin.getFrameJacobian(model, data, f, local)
            if hom is not None:
                hom[k] = placement.homogeneous
        for target_t, f, out in orientations:
            out[k] = pin.Jlog3(target_t @ placed_k[f].rotation)
        for inverse_target, f, out in placements_:
            out[k] = pin.Jlog6(inverse_target * placed_k[f])
        for inverse_target, ref, f, action, out in relatives:
            ref_m_f = placed_k[ref].actInv(placed_k[f])
            action[k] = ref_m_f.inverse().action
            out[k] = pin.Jlog6(inverse_target * ref_m_f)
        if com is not None:
            com[k] = pin.jacobianCenterOfMass(model, data, False)  # the joint placements of this q
    rotations = {f: hom[:, :3, :3] for f, hom in homogeneous.items()}
    translations = {f: hom[:, :3, 3] for f, hom in homogeneous.items()}
    return FrameSamples(jacobians, rotations, translations, log_jacobians, actions, com)


def _frames(task: Task) -> list[int]:
    """The frames whose placement and Jacobian ``task`` reads."""
    if isinstance(task, RelativePlacementTask):
        return [task.frame_id, task.reference_id]
    return [task.frame_id] if hasattr(task, "frame_id") else []


def stacked_jacobian(task: Task, samples: FrameSamples) -> np.ndarray:
    """``task.compute_jacobian`` (T, k, nv) at every sample of ``samples``, from the same pinocchio quantities."""
    if isinstance(task, ComTask):
        return samples.com_jacobian
    jac = samples.jacobians[task.frame_id]
    if isinstance(task, PositionTask):
        return samples.rotations[task.frame_id] @ jac[:, :3]
    if isinstance(task, OrientationTask):
        return samples.log_jacobians[task.name] @ jac[:, 3:]
    if isinstance(task, RelativePlacementTask):
        jac = jac - samples.actions[task.name] @ samples.jacobians[task.reference_id]
        return samples.log_jacobians[task.name] @ jac
    if isinstance(task, PlacementTask):
        return samples.log_jacobians[task.name] @ jac
    msg = f"task {task.name}: no stacked Jacobian for {type(task).__name__}"
    raise TypeError(msg)
