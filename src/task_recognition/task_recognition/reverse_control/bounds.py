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
* or its step shrinks its distance to the limit by the same factor as the next step, which is at the limit (a
  damped position limit, Δq ≤ γ (q_max − q) with a constant γ — pink's ``ConfigurationLimit``, γ = 0.5; Kanoun
  2012 — holds the joint from several times :data:`POSITION_BOUND_RAD` away: the distance shrinks by 1 − γ at
  every step, to round-off, which a free motion does not do twice in a row);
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
  (pink+limits, seed 0, motion 17: the true set's only residual, and a wrong set was reported "explained");
* or it is a single sample between two at a bound: in such a chatter the velocity may also fall short of the
  bound without reversing (pink+limits, seed 0, motion 019: two such samples, where pink's own active set is
  the neighbours' less that joint, left 9·10⁻⁴ of the motion unexplained by the true set).

Every bound but a chatter's also has a *side* (:attr:`JointBounds.side`): the upper position limit or a positive
velocity at its bound (+1), the lower or a negative one (−1). A bound can only hold a joint back: its multiplier
has a sign, which :mod:`.identifiability` uses as evidence.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..motion import Motion
from ..robot import RobotModel
from .kinematics import PoolKinematics

POSITION_BOUND_RAD = 1e-3  # a joint this close to a position limit is at it
SPEED_PLATEAU = 1e-7  # relative: a speed this close to the joint's largest speed is on its plateau (a smooth
# peak sampled at 1 kHz already differs by ~1e-6 from its neighbours; a bound holds to round-off)
PLATEAU_SAMPLES = 3  # ... over at least this many samples (a free motion peaks at one instant)
DAMPED_RATIO = 1e-6  # relative: two steps that shrink the distance to a limit by factors this close shrink it alike


@dataclass(frozen=True)
class JointBounds:
    """Where joints are at a bound along a motion, and on which side (see the module docstring)."""

    active: np.ndarray  # (T, nv) bool: coordinate j at a position or velocity bound at sample t
    side: np.ndarray  # (T, nv) +1: held back from increasing (upper limit, positive speed bound), −1: from
    # decreasing, 0: not at a bound, or no side known (a chatter's samples, or evidence of both sides)


def at_bounds(motion: Motion, robot: RobotModel) -> np.ndarray:
    """(T, nv) bool: coordinate j at a position or velocity bound at sample t (controlled 1-DoF joints only)."""
    return joint_bounds(motion, robot).active


def joint_bounds(motion: Motion, robot: RobotModel) -> JointBounds:
    """The bounds active along ``motion`` and their sides (controlled 1-DoF joints only)."""
    model = robot.model
    q, v = motion.configurations, motion.velocities
    iq, iv, limited = _bounded_joints(robot)
    position = np.zeros(v.shape)  # the side of a position limit the joint is at (+1 upper, −1 lower)
    lo, hi = model.lowerPositionLimit[iq[limited]], model.upperPositionLimit[iq[limited]]
    upper = _at_position_limit(hi - q[:, iq[limited]])  # (T, joints with limits), each column alone
    lower = _at_position_limit(q[:, iq[limited]] - lo)
    position[:, iv[limited]] = np.where(lower, -1.0, np.where(upper, 1.0, 0.0))  # the lower limit's side wins
    speed = np.zeros(v.shape, dtype=bool)  # at a velocity bound (its side: the velocity's sign)
    speeds = np.abs(v[:, iv])
    top = speeds.max(axis=0)  # each joint's largest speed
    plateau = speeds >= (1.0 - SPEED_PLATEAU) * top
    kept = (top > 0.0) & (np.count_nonzero(plateau, axis=0) >= PLATEAU_SAMPLES)
    speed[:, iv[kept]] = plateau[:, kept]
    speed |= _at_common_speed_share(v, robot)
    held = (position != 0.0) | speed
    side = np.where(speed, np.sign(v), position)
    side[speed & (position != 0.0) & (np.sign(v) != position)] = 0.0  # evidence of both sides: none
    bridged = held.copy()
    bridged[1:-1] |= held[:-2] & held[2:]
    active = _chatter(bridged, v)
    reverses = np.zeros(v.shape, dtype=bool)  # the velocity reverses into or out of the sample: a chatter's, no side
    reverses[1:] |= v[1:] * v[:-1] < 0.0
    reverses[:-1] |= v[1:] * v[:-1] < 0.0
    return JointBounds(active, np.where(active & ~reverses, side, 0.0).astype(np.int8))


def _bounded_joints(robot: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The controlled 1-DoF joints: their configuration and velocity indices, and whether each has finite
    position limits (upper above lower)."""
    model = robot.model
    joints = [model.joints[j] for j in range(1, model.njoints)]
    joints = [j for j in joints if j.nq == 1 and j.nv == 1 and robot.controlled_mask[j.idx_v] != 0.0]
    iq = np.array([j.idx_q for j in joints], dtype=int)
    iv = np.array([j.idx_v for j in joints], dtype=int)
    lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
    return iq, iv, np.isfinite(lo) & np.isfinite(hi) & (hi > lo)


def _at_position_limit(dist: np.ndarray) -> np.ndarray:
    """(T, ...) bool: samples of a joint held by a limit at distance ``dist`` (T, ...; each column a joint of its
    own): within :data:`POSITION_BOUND_RAD` at the start or the end of the step, or on a damped approach to such a
    step (see the module docstring): a run of steps t that each shrink the distance by the factor of the next
    one, up to a step held by the limit."""
    near = dist < POSITION_BOUND_RAD
    held = near | np.concatenate([near[1:], near[-1:]])
    ratio = np.divide(dist[1:], dist[:-1], out=np.full(dist[1:].shape, np.nan), where=dist[:-1] > 0.0)  # step t
    damped = np.zeros(dist.shape, dtype=bool)  # step t shrinks the distance as step t+1 does (t ≤ T-3)
    damped[:-2] = (0.0 < ratio[:-1]) & (ratio[:-1] < 1.0) & (np.abs(ratio[:-1] - ratio[1:]) <= DAMPED_RATIO * ratio[1:])
    return _runs_into(held, damped)


def _runs_into(held: np.ndarray, link: np.ndarray) -> np.ndarray:
    """(T, ...) bool: ``held``, and every sample t from which a run of ``link`` samples t, t+1, …, s−1 reaches a
    sample s that is ``held`` (along the first axis; each column alone) — the fixed point of ``out[t] |= link[t]
    & out[t+1]`` taken from the last sample back, without the loop: the first held sample at or after t comes
    no later than the first sample that is not a link (the last sample is none)."""
    count = held.shape[0]
    index = np.arange(count).reshape((count,) + (1,) * (held.ndim - 1))
    never = np.full(held.shape, count)
    first_held = np.minimum.accumulate(np.where(held, index, never)[::-1], axis=0)[::-1]
    breaks = ~link
    breaks[-1] = True  # the last sample links to none
    first_break = np.minimum.accumulate(np.where(breaks, index, never)[::-1], axis=0)[::-1]
    return first_held <= first_break


def _chatter(bounded: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``bounded`` (T, nv) extended, coordinate by coordinate, along every run of velocity reversals (sign changes
    of ``v`` from one sample to the next) that starts or ends at a bounded sample: forward, a sample reached from a
    bounded one by reversals at every step (``out[t] |= out[t-1] & reversed[t-1]``), then backward, a sample from
    which reversals at every step reach one of those (``out[t] |= out[t+1] & reversed[t]``)."""
    reversed_ = np.zeros(bounded.shape, dtype=bool)
    reversed_[:-1] = v[1:] * v[:-1] < 0.0  # (T, nv): the velocity reverses from t to t+1 (none after the last)
    forward = _runs_into(bounded[::-1], np.roll(reversed_, 1, axis=0)[::-1])[::-1]  # reversed[t-1] links t to t-1
    return _runs_into(forward, reversed_)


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
