"""Joint angles from motion capture, eq. (10)–(11), frame by frame.

    q̂(t) = argmin_q Σ_i ‖ ^W R̂_i(t) ⊖ ^W R_i(q) ‖²    s.t.  q_min ≤ q ≤ q_max        (10)–(11)

with ``^W R̂_i(t)`` the calibrated measurement of eq. (12) (:mod:`task_recognition.calibration`) and ``⊖`` the
SE(3) distance ``log6(^W R̂_i⁻¹ · ^W R_i(q))`` weighted ``[w_p · v; w_o · ω]``. The residual of body i is exactly
the error of a :class:`~task_recognition.tasks.PlacementTask` on that link whose target is ``^W R̂_i(t)``, and
its Jacobian is the task's ``Jlog6 · J_frame``: the IK reuses the task interface (one
:class:`~task_recognition.configuration.Configuration` per evaluation serves every body).

The unknowns are the free flyer and every controlled joint (locked joints — the grippers — keep their value);
they are parametrised as a tangent displacement ``x`` of the warm start ``q₀`` (the previous frame):
``q = integrate(q₀, x)``, so the actuated bounds are boxes ``q_min − q₀ ≤ x ≤ q_max − q₀`` and the Jacobian
is ``J(q) · dIntegrate/dv``. The bounded nonlinear least squares is solved by a bounded Levenberg–Marquardt
(:meth:`~task_recognition.mocap_ik_problem.FrameProblem.solve_lm`: Marquardt-damped Gauss–Newton steps projected on the box, variables held at a
bound removed from the step); a few iterations suffice from the warm start. ``solver: scipy_trf`` runs
``scipy.optimize.least_squares`` (trust-region reflective, analytic Jacobian) on the same residuals instead:
it reaches the same minimum, but its per-iteration overhead (SVD of the scaled Jacobian, reflective step
search) makes it about twice as slow per Talos frame as the LM and slower than pink, while the LM is faster
than pink at the same accuracy — ``task-recognition bench ik`` measures all three.

Occluded bodies (None) are left out of that frame's sum; joints that no visible body depends on (e.g. the
wrist when the hand is occluded) are unobservable in that frame and keep their warm-start value. A frame is
*not* solved — and reported with an :class:`IKStatus` saying why — when fewer than ``min_bodies`` bodies are
visible, when the solver fails, or when the fit leaves a body farther than ``max_position_residual_m`` from its
measurement.
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .config import config_file, load_yaml, require
from .configuration import Configuration
from .errors import ConfigError, SolverError
from .mocap_ik_problem import FrameProblem
from .robot import RobotModel
from .tasks import PlacementTask

SOLVERS = ("lm", "scipy_trf")


def load_tracked_bodies(path: str | Path, robot: RobotModel | None = None) -> list[str]:
    """The tracked-body names of ``config/mocap.yaml`` (key ``bodies``), in mocap order; checked on ``robot``."""
    path = Path(path)
    doc = load_yaml(path)
    return check_bodies(require(doc, "bodies", str(path)), robot, f"{path} bodies")


def check_bodies(bodies: Any, robot: RobotModel | None, where: str) -> list[str]:
    """Validate a tracked-body list: non-empty, unique names, frames of ``robot`` (if given)."""
    if not isinstance(bodies, (list, tuple)) or not bodies or not all(isinstance(b, str) and b for b in bodies):
        msg = f"{where}: expected a non-empty list of link names, got {bodies!r}"
        raise ConfigError(msg)
    duplicates = sorted({b for b in bodies if list(bodies).count(b) > 1})
    if duplicates:
        msg = f"{where}: duplicate bodies {duplicates}"
        raise ConfigError(msg)
    if robot is not None:
        missing = [b for b in bodies if not robot.model.existFrame(b)]
        if missing:
            msg = f"{where}: robot model {robot.source} has no frame {missing[0]!r}"
            raise ConfigError(msg)
    return [str(b) for b in bodies]


@dataclass
class IKOptions:
    """Parameters of the per-frame IK. Their defaults have one home, ``config/mocap_ik.yaml`` (the ``mocap_ik``
    node's parameters): :meth:`defaults` reads them; the node, the benchmarks and the library solve the same
    problem.

    Attributes:
        position_weight: weight w_p of the translational part of the SE(3) error [1/m].
        orientation_weight: weight w_o of the rotational part [1/rad]; w_p/w_o ≈ σ_o/σ_p balances the noise.
        max_iterations: at most this many Jacobian evaluations per frame.
        tolerance: relative cost / step tolerance of the solver.
        min_bodies: fewer visible bodies than this and the frame is not solved.
        max_position_residual_m: a solved body farther than this from its measurement fails the frame [m].
        solver: ``lm`` (the bounded Levenberg–Marquardt of this module) or ``scipy_trf``
            (``scipy.optimize.least_squares``); both solve the same problem, ``lm`` is faster (``bench ik``).
    """

    position_weight: float
    orientation_weight: float
    max_iterations: int
    tolerance: float
    min_bodies: int
    max_position_residual_m: float
    solver: str

    @staticmethod
    def defaults() -> "IKOptions":
        """The options of the installed ``config/mocap_ik.yaml`` (a copy: read once per process)."""
        return replace(_default_options())

    @staticmethod
    def from_parameters(params: dict[str, Any], where: str) -> "IKOptions":
        """Options from a parameter mapping (e.g. ``config/mocap_ik.yaml``'s ``ros__parameters``); every field is
        required (unknown keys are ignored: the node's other parameters)."""
        values: dict[str, Any] = {}
        for item in fields(IKOptions):
            if item.name not in params:
                msg = f"{where}: no IK option {item.name!r}"
                raise ConfigError(msg)
            kind = {"float": float, "int": int, "str": str}[str(item.type)]
            try:
                values[item.name] = kind(params[item.name])
            except (TypeError, ValueError) as err:
                msg = f"{where}: {item.name} has an invalid value {params[item.name]!r}"
                raise ConfigError(msg) from err
        options = IKOptions(**values)
        options.validate(where)
        return options

    def validate(self, where: str) -> None:
        for key in ("position_weight", "orientation_weight", "tolerance", "max_position_residual_m"):
            if not getattr(self, key) > 0.0:
                msg = f"{where}: {key} must be > 0, got {getattr(self, key)}"
                raise ConfigError(msg)
        if self.solver not in SOLVERS:
            msg = f"{where}: solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}"
            raise ConfigError(msg)
        if self.max_iterations < 1 or self.min_bodies < 1:
            msg = f"{where}: max_iterations and min_bodies must be >= 1"
            raise ConfigError(msg)


@functools.lru_cache(maxsize=1)
def _default_options() -> IKOptions:
    return load_ik_options(config_file("mocap_ik.yaml"))


def load_ik_options(path: str | Path, node: str = "mocap_ik") -> IKOptions:
    """IK options from a ``/<node>: ros__parameters:`` file."""
    path = Path(path)
    doc = load_yaml(path)
    section = doc.get(f"/{node}", doc.get(node, {}))
    params = section.get("ros__parameters", {}) if isinstance(section, dict) else {}
    return IKOptions.from_parameters(params, str(path))


class IKStatus(enum.Enum):
    """Outcome of one frame."""

    OK = "ok"
    TOO_FEW_BODIES = "too_few_bodies"
    SOLVER_FAILED = "solver_failed"
    RESIDUAL_TOO_LARGE = "residual_too_large"


@dataclass
class IKFrame:
    """Result of one frame of eq. (10)–(11).

    Attributes:
        status: OK, or why the frame was not solved (then ``q`` is the warm start, not an estimate).
        q: configuration (nq,) — the estimate when ``status`` is OK.
        visible_bodies: how many bodies entered the sum.
        max_position_residual_m: largest body position error after the fit [m] (nan if not solved).
        iterations: Jacobian evaluations used.
        message: human-readable detail for a failure.
        solve_time_s: wall time of the frame (calibration + solve) when run by a :class:`MocapTracker` [s].
    """

    status: IKStatus
    q: np.ndarray
    visible_bodies: int
    max_position_residual_m: float = float("nan")
    iterations: int = 0
    message: str = ""
    solve_time_s: float = float("nan")

    @property
    def ok(self) -> bool:
        return self.status is IKStatus.OK


class MocapIK:
    """Per-frame solver of eq. (10)–(11) for ``robot`` tracking ``bodies`` (model link names, mocap order)."""

    def __init__(self, robot: RobotModel, bodies: list[str], options: IKOptions | None = None) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self.bodies = check_bodies(bodies, robot, "tracked bodies")
        self.options = options or IKOptions.defaults()
        self.options.validate("IK options")
        self.tasks = [PlacementTask(f"mocap_{name}", robot, name) for name in self.bodies]
        self.columns = np.flatnonzero(robot.controlled_mask > 0)  # (n,) tangent indices solved for
        lower = np.full(self.model.nv, -np.inf)
        upper = np.full(self.model.nv, np.inf)
        first = 2 if robot.free_flyer else 1
        for j in range(first, self.model.njoints):
            iq, iv = self.model.joints[j].idx_q, self.model.joints[j].idx_v
            lower[iv], upper[iv] = self.model.lowerPositionLimit[iq], self.model.upperPositionLimit[iq]
        self._lower_v, self._upper_v = lower, upper  # (nv,) limits of the 1-DoF joints, in tangent indexing
        self._q_index = np.array(
            [self.model.joints[j].idx_q for j in range(first, self.model.njoints)], dtype=int
        )
        self._v_index = np.array(
            [self.model.joints[j].idx_v for j in range(first, self.model.njoints)], dtype=int
        )
        # [w_p · v; w_o · ω] weights of one body's SE(3) error (6,)
        self.body_weights = np.array([self.options.position_weight] * 3 + [self.options.orientation_weight] * 3)
        # moves[b, v]: tangent direction v moves body b (v belongs to a joint supporting the body's link)
        self._moves = np.zeros((len(self.bodies), self.model.nv), dtype=bool)
        for b, task in enumerate(self.tasks):
            for j in self.model.supports[self.model.frames[task.frame_id].parentJoint]:
                if j > 0:
                    joint = self.model.joints[j]
                    self._moves[b, joint.idx_v : joint.idx_v + joint.nv] = True

    # -- one frame ---------------------------------------------------------------------------------------------
    def clip_to_limits(self, q: np.ndarray) -> np.ndarray:
        """``q`` with the 1-DoF joints clipped into their limits (eq. 11)."""
        q = np.array(q, dtype=float)
        lo = self.model.lowerPositionLimit[self._q_index]
        hi = self.model.upperPositionLimit[self._q_index]
        q[self._q_index] = np.clip(q[self._q_index], lo, hi)
        if self.robot.free_flyer:
            q[3:7] /= np.linalg.norm(q[3:7])
        return q

    def cold_start(self, targets: list[pin.SE3 | None], q_guess: np.ndarray | None = None) -> np.ndarray:
        """A first warm start: ``q_guess`` (default the reference configuration) with the free flyer moved so
        that the first visible body sits on its measurement."""
        q = np.array(self.robot.q_reference if q_guess is None else q_guess, dtype=float)
        if not self.robot.free_flyer:
            return q
        for task, target in zip(self.tasks, targets):
            if target is None:
                continue
            pin.framesForwardKinematics(self.model, self.data, q)
            current = pin.SE3(self.data.oMf[task.frame_id])
            base = pin.XYZQUATToSE3(q[:7])
            q[:7] = pin.SE3ToXYZQUAT(target * current.inverse() * base)
            break
        return q

    def solve(self, targets: list[pin.SE3 | None], q_warm: np.ndarray) -> IKFrame:
        """Solve one frame from the warm start ``q_warm`` (nq,); ``targets[i]`` is ``^W R̂_i`` or None (occluded)."""
        if len(targets) != len(self.tasks):
            msg = f"IK: {len(targets)} body placements for {len(self.tasks)} tracked bodies"
            raise SolverError(msg)
        q0 = self.clip_to_limits(q_warm)
        active = [task for task, target in zip(self.tasks, targets) if target is not None]
        for task, target in zip(self.tasks, targets):
            if target is not None:
                task.set_target(target)
        if len(active) < self.options.min_bodies:
            return IKFrame(
                IKStatus.TOO_FEW_BODIES, q0, len(active), message=f"{len(active)} visible bodies, at least {self.options.min_bodies} needed"
            )
        visible = np.array([target is not None for target in targets])
        observed = self._moves[visible].any(axis=0)
        cols = self.columns[observed[self.columns]]  # joints with no visible body downstream keep their value
        lb = np.where(np.isfinite(self._lower_v), self._lower_v - self._v_of(q0), -np.inf)[cols]
        ub = np.where(np.isfinite(self._upper_v), self._upper_v - self._v_of(q0), np.inf)[cols]
        lb, ub = np.minimum(lb, 0.0), np.maximum(ub, 0.0)  # q0 is clipped: 0 is feasible
        problem = FrameProblem(self, q0, active, cols)
        try:
            if self.options.solver == "scipy_trf":
                x, iterations = problem.solve_scipy(lb, ub, self.options)
            else:
                x, iterations = problem.solve_lm(lb, ub, self.options)
        except (ValueError, np.linalg.LinAlgError, SolverError) as err:
            return IKFrame(IKStatus.SOLVER_FAILED, q0, len(active), message=str(err))
        q = problem.configuration(x)
        if not np.all(np.isfinite(q)):
            return IKFrame(IKStatus.SOLVER_FAILED, q0, len(active), message="non-finite configuration")
        q = self.clip_to_limits(q)  # both solvers keep x inside the box; this only removes round-off
        conf = Configuration(self.robot, q, self.data)
        worst = max(
            float(np.linalg.norm(conf.frame_placement(task.frame_id).translation - task.target.translation)) for task in active
        )
        frame = IKFrame(IKStatus.OK, q, len(active), worst, iterations)
        if worst > self.options.max_position_residual_m:
            frame.status = IKStatus.RESIDUAL_TOO_LARGE
            frame.q = q0
            frame.message = f"a body is {worst * 1000:.1f} mm from its measurement after the fit (max {self.options.max_position_residual_m * 1000:.1f} mm)"
        return frame

    def _v_of(self, q: np.ndarray) -> np.ndarray:
        """Positions of the 1-DoF joints scattered into tangent indexing (nv,)."""
        out = np.zeros(self.model.nv)
        out[self._v_index] = q[self._q_index]
        return out
