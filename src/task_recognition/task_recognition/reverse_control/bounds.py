"""Joints at a position or velocity bound: their motion is the bound's, not the tasks'.

A controller that enforces joint limits — an active inequality of a QP (pink's ConfigurationLimit /
VelocityLimit), a joint clamped or locked by a stack of tasks — adds, at every sample where a bound is active,
the joint's own direction e_j to the row space in which q̇(t) lies (the bound's multiplier in the optimality
condition; for a locked joint, the column the stack removed). Adding e_j to the row space at sample t is the same
as removing coordinate j from q̇(t), from every Jacobian and from the regularisation's columns at that sample
(‖M(x − Jᵀy)‖ with M the coordinate mask), so the selection runs unchanged on masked data.

A bound is taken as active at a sample when, by the robot description's limits and the data alone:

* the joint is within :data:`POSITION_BOUND_RAD` of a position limit at the start or the end of the sample's
  step (a step that ends at the limit was shaped by it);
* or its speed is on a plateau at its own largest speed: a controller's velocity bound (the URDF's, or one
  scaled below it — unknown to the observer) flattens the speed for several samples, a free motion reaches its
  peak speed at one instant;
* or its speed, as a share of its URDF velocity limit, is the largest such share of the motion, reached (to
  round-off) by at least :data:`PLATEAU_SAMPLES` (joint, sample) pairs in all: a velocity bound at a common scale
  of the URDF's limits (pink's ``VelocityLimit``, a SoT velocity limiter, at scale 1 or below) holds several
  joints, or one joint at several instants, at the same share — also a bound that is active for a single step
  of each joint — while free joints reach their own peak shares at single, different values;
* or its velocity reverses right after a sample at a bound, or after such a reversal (:func:`_chatter`): a
  joint that no task determines (in the null space of every task's rows, where the QP's cost is its tiny
  regularisation alone) is driven from one bound to the other at each step, and at odd samples of that chatter,
  and at its end, it falls short of the bound — values that neither the tasks nor the bounds define
  (pink+limits, seed 0, motion 17: the true set's only residual, and a wrong set was reported "explained").
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..motion import Motion
from ..robot import RobotModel
from .kinematics import PoolKinematics

POSITION_BOUND_RAD = 1e-3  # a joint this close to a position limit is at it
SPEED_PLATEAU = 1e-7  # relative: a speed this close to the joint's largest speed is on its plateau (a smooth
# peak sampled at 1 kHz already differs by ~1e-6 from its neighbours; a bound holds to round-off)
PLATEAU_SAMPLES = 3  # ... over at least this many samples (a free motion peaks at one instant)


def at_bounds(motion: Motion, robot: RobotModel) -> np.ndarray:
    """(T, nv) bool: coordinate j at a position or velocity bound at sample t (controlled 1-DoF joints only)."""
    model = robot.model
    q, v = motion.configurations, motion.velocities
    out = np.zeros(v.shape, dtype=bool)
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        if joint.nq != 1 or joint.nv != 1 or robot.controlled_mask[joint.idx_v] == 0.0:
            continue
        iq, iv = joint.idx_q, joint.idx_v
        lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
            dist = np.minimum(q[:, iq] - lo, hi - q[:, iq])
            near = dist < POSITION_BOUND_RAD
            out[:, iv] |= near | np.append(near[1:], near[-1])
        speed = np.abs(v[:, iv])
        top = float(speed.max())
        if top <= 0.0:
            continue
        plateau = speed >= (1.0 - SPEED_PLATEAU) * top
        if np.count_nonzero(plateau) >= PLATEAU_SAMPLES:
            out[:, iv] |= plateau
    return _chatter(out | _at_common_speed_share(v, robot), v)


def _chatter(bounded: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``bounded`` (T, nv) extended, coordinate by coordinate, along every run of velocity reversals (sign changes
    of ``v`` from one sample to the next) that starts or ends at a bounded sample."""
    out = bounded.copy()
    reversed_ = v[1:] * v[:-1] < 0.0  # (T-1, nv): the velocity reverses from t to t+1
    for t in range(1, out.shape[0]):  # forward: a reversal after a sample at a bound or in its chatter
        out[t] |= out[t - 1] & reversed_[t - 1]
    for t in range(out.shape[0] - 2, -1, -1):  # backward: the chatter that leads to a bound
        out[t] |= out[t + 1] & reversed_[t]
    return out


def _at_common_speed_share(v: np.ndarray, robot: RobotModel) -> np.ndarray:
    """(T, nv) bool: coordinates whose speed is the motion's largest share of their URDF velocity limit, where
    that share is reached by at least :data:`PLATEAU_SAMPLES` (joint, sample) pairs (see module docstring)."""
    limits = np.asarray(robot.model.velocityLimit, dtype=float)
    usable = (robot.controlled_mask > 0.0) & (limits > 0.0) & (limits < 1e30)
    usable[: robot.model.joints[1].nv if robot.free_flyer else 0] = False  # the root has no velocity limit of its own
    share = np.zeros(v.shape)
    share[:, usable] = np.abs(v[:, usable]) / limits[usable]
    top = float(share.max()) if share.size else 0.0
    if top <= 0.0:
        return np.zeros(v.shape, dtype=bool)
    at_top = share >= (1.0 - SPEED_PLATEAU) * top
    return at_top if np.count_nonzero(at_top) >= PLATEAU_SAMPLES else np.zeros(v.shape, dtype=bool)


def masked_kinematics(kin: PoolKinematics, mask: np.ndarray) -> PoolKinematics:
    """``kin`` with coordinate j of every Jacobian zeroed at the samples where ``mask`` (T, nv) is 0."""
    rows = mask[:, None, :]
    return replace(
        kin,
        jacobians={name: jac * rows for name, jac in kin.jacobians.items()},
        camera_jacobians={name: jac * rows for name, jac in kin.camera_jacobians.items()},
        support=None if kin.support is None else kin.support * rows,
    )


def bound_warning(bounded: np.ndarray, robot: RobotModel) -> str:
    """One line: which joints were found at a bound, on what share of the samples."""
    model = robot.model
    names = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv == 1 and bounded[:, model.joints[j].idx_v].any()]
    share = float(np.mean(bounded.any(axis=1)))
    shown = ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
    return f"joint limits: {len(names)} joint(s) at a position or velocity bound ({shown}) on {share:.0%} of the samples; their motion there is left to the bounds"
