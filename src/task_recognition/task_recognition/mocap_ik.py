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
(:meth:`_FrameProblem.solve_lm`: Marquardt-damped Gauss–Newton steps projected on the box, variables held at a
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
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from .calibration import MocapCalibration
from .config import load_yaml, require, typed_fields
from .configuration import Configuration
from .errors import ConfigError, SolverError
from .robot import RobotModel
from .tasks import PlacementTask
from .trajectory import JointTrajectory


LM_INITIAL_DAMPING = 1e-6  # Marquardt damping μ (relative to diag(JᵀJ)) at the start of a frame
LM_MIN_DAMPING = 1e-12
LM_MAX_DAMPING = 1e8  # beyond this no descent step exists at double precision
LM_DAMPING_DECREASE = 0.1
LM_DAMPING_INCREASE = 10.0
LM_ABSOLUTE_DAMPING = 1e-12  # keeps the normal equations definite for weakly observed joints
LM_ZERO_COST = 1e-28  # a cost this small is exact to double precision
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
    """Parameters of the per-frame IK (defaults of ``config/mocap_ik.yaml``).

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

    position_weight: float = 1.0
    orientation_weight: float = 0.1
    max_iterations: int = 20
    tolerance: float = 1e-10
    min_bodies: int = 3
    max_position_residual_m: float = 0.05
    solver: str = "lm"

    @staticmethod
    def from_parameters(params: dict[str, Any], where: str) -> "IKOptions":
        """Options from a parameter mapping (e.g. ``config/mocap_ik.yaml``'s ``ros__parameters``); unknown keys ignored."""
        values = typed_fields(IKOptions, params, where, strict=False)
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
        solve_time_s: wall time of the frame (calibration + solve) when run by :func:`solve_recording` [s].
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
        self.options = options or IKOptions()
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
        weights = np.array([self.options.position_weight] * 3 + [self.options.orientation_weight] * 3)
        self._weights = weights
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
        problem = _FrameProblem(self, q0, active, cols)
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


class _FrameProblem:
    """The stacked, weighted residuals of one frame as a function of the tangent displacement ``x`` (n,) of ``q0``."""

    def __init__(self, ik: MocapIK, q0: np.ndarray, active: list[PlacementTask], cols: np.ndarray) -> None:
        self.ik, self.q0, self.active, self.cols = ik, q0, active, cols
        self.weights = np.tile(ik._weights, len(active))  # (6m,)
        self._key: bytes | None = None
        self._conf: Configuration | None = None
        self._v = np.zeros(ik.model.nv)

    def _update(self, x: np.ndarray) -> Configuration:
        key = x.tobytes()
        if key != self._key:
            self._v[self.cols] = x
            self._conf = Configuration(self.ik.robot, pin.integrate(self.ik.model, self.q0, self._v), self.ik.data)
            self._key = key
        return self._conf

    def configuration(self, x: np.ndarray) -> np.ndarray:
        return self._update(x).q.copy()

    def residual(self, x: np.ndarray) -> np.ndarray:
        """Weighted PlacementTask errors of the visible bodies (6m,): eq. (10)'s terms."""
        conf = self._update(x)
        return np.concatenate([task.compute_error(conf) for task in self.active]) * self.weights

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """∂residual/∂x (6m, n): PlacementTask Jacobians (Jlog6 · J_frame) times dIntegrate/dv."""
        conf = self._update(x)
        jac = np.vstack([task.compute_jacobian(conf) for task in self.active])  # (6m, nv)
        self._v[self.cols] = x
        d_integrate = pin.dIntegrate(self.ik.model, self.q0, self._v, pin.ArgumentPosition.ARG1)
        return (jac * self.weights[:, None]) @ d_integrate[:, self.cols]

    def solve_lm(self, lb: np.ndarray, ub: np.ndarray, options: IKOptions) -> tuple[np.ndarray, int]:
        """Bounded Levenberg–Marquardt: Marquardt-scaled damped Gauss–Newton steps, projected on the box
        ``lb ≤ x ≤ ub`` (eq. 11), with the variables held at a bound by the gradient removed from the step."""
        x = np.zeros(self.cols.size)
        r = self.residual(x)
        cost = float(r @ r)
        damping = LM_INITIAL_DAMPING
        iterations = 0
        while iterations < options.max_iterations and cost > LM_ZERO_COST:
            jac = self.jacobian(x)
            iterations += 1
            grad = jac.T @ r
            blocked = ((x <= lb) & (grad > 0.0)) | ((x >= ub) & (grad < 0.0))
            free = ~blocked
            jf = jac[:, free]
            hess = jf.T @ jf
            improved = False
            while damping <= LM_MAX_DAMPING:
                lhs = hess + np.diag(damping * np.diag(hess) + LM_ABSOLUTE_DAMPING)
                step = np.zeros_like(x)
                step[free] = -np.linalg.solve(lhs, grad[free])
                x_new = np.clip(x + step, lb, ub)
                r_new = self.residual(x_new)
                cost_new = float(r_new @ r_new)
                if cost_new < cost:
                    improved = True
                    damping = max(damping * LM_DAMPING_DECREASE, LM_MIN_DAMPING)
                    break
                damping *= LM_DAMPING_INCREASE
            if not improved:
                break  # no descent left at this precision: x is a (bounded) minimum
            moved = float(np.linalg.norm(x_new - x))
            decrease = cost - cost_new
            x, r, cost = x_new, r_new, cost_new
            if moved <= options.tolerance * (options.tolerance + float(np.linalg.norm(x))) or decrease <= options.tolerance * cost:
                break
        return x, iterations

    def solve_scipy(self, lb: np.ndarray, ub: np.ndarray, options: IKOptions) -> tuple[np.ndarray, int]:
        """``scipy.optimize.least_squares`` (trust-region reflective with bounds, analytic Jacobian)."""
        result = least_squares(
            self.residual, np.zeros(self.cols.size), jac=self.jacobian, bounds=(lb, ub), method="trf",
            ftol=options.tolerance, xtol=options.tolerance, gtol=options.tolerance, max_nfev=options.max_iterations,
        )
        if result.status < 0:
            raise SolverError(result.message)
        return result.x, int(result.njev or result.nfev)


@dataclass
class IKTrajectory:
    """IK of a whole recording.

    Attributes:
        trajectory: the solved frames as a joint trajectory with base poses (failed frames left out).
        configurations: the solved configurations (T_ok, nq).
        frames: per input frame, its :class:`IKFrame` (same order as the input).
    """

    trajectory: JointTrajectory
    configurations: np.ndarray
    frames: list[IKFrame] = field(default_factory=list)

    @property
    def failures(self) -> list[tuple[int, IKFrame]]:
        return [(k, f) for k, f in enumerate(self.frames) if not f.ok]

    @property
    def ok_mask(self) -> np.ndarray:
        return np.array([f.ok for f in self.frames], dtype=bool)


def solve_recording(
    ik: MocapIK,
    calibration: MocapCalibration,
    times_s: np.ndarray,
    poses: np.ndarray,
    q_start: np.ndarray | None = None,
    source: str = "mocap",
) -> IKTrajectory:
    """IK of every frame of a mocap recording ``poses`` (T, B, 7) [xyzquat, NaN when occluded], warm-started from
    the previous solved frame; until one is solved, frames start from :meth:`MocapIK.cold_start` of ``q_start``."""
    poses = np.asarray(poses, dtype=float)
    times_s = np.asarray(times_s, dtype=float)
    if poses.ndim != 3 or poses.shape[1:] != (len(ik.bodies), 7) or poses.shape[0] != times_s.size:
        msg = f"{source}: mocap poses have shape {poses.shape}, expected ({times_s.size}, {len(ik.bodies)}, 7)"
        raise SolverError(msg)
    q_warm = np.asarray(q_start if q_start is not None else ik.robot.q_reference, dtype=float)
    frames: list[IKFrame] = []
    solved: list[np.ndarray] = []
    for k in range(times_s.size):
        start = time.perf_counter()
        targets = calibration.apply(ik.bodies, poses[k])
        if not solved:  # until a frame is solved, start each frame afresh from its own measurement
            q_warm = ik.cold_start(targets, q_start)
        frame = ik.solve(targets, q_warm)
        frame.solve_time_s = time.perf_counter() - start
        frames.append(frame)
        if frame.ok:
            q_warm = frame.q
            solved.append(frame.q)
    if not solved:
        msg = f"{source}: no frame of {times_s.size} could be solved (first failure: {frames[0].status.value}: {frames[0].message})"
        raise SolverError(msg)
    configurations = np.array(solved)
    ok = np.array([f.ok for f in frames])
    trajectory = configurations_to_trajectory(ik.robot, times_s[ok], configurations, source)
    return IKTrajectory(trajectory, configurations, frames)


def configurations_to_trajectory(robot: RobotModel, times_s: np.ndarray, configurations: np.ndarray, source: str) -> JointTrajectory:
    """A :class:`JointTrajectory` (actuated joints + base pose) from configurations (T, nq)."""
    idx = robot.joint_q_indices(robot.actuated_joints)
    base = configurations[:, :7].copy() if robot.free_flyer else None
    return JointTrajectory(times_s, list(robot.actuated_joints), np.ascontiguousarray(configurations[:, idx]), base, source)
