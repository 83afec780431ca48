"""The start-up transient of a servo-tracked motion: each joint left out until its servo has caught up.

A stack of tasks commands its reference at full speed from the first sample (an exponential task is fastest at
t = 0); the servoed robot starts from rest. Until a joint's servo has caught up with its reference, the measured
q̇_j is not the commanded q̇_r,j delayed by the lag :mod:`.servo_lag` models (q̇_r ≈ q̇ + τ q̈, a first-order
expansion that holds once the servo tracks): a critically damped servo answers a step of reference velocity v
with a velocity error v (1 + ωt) e^(−ωt) (ω = 2/τ), whose first-order expansion misses the whole reference
velocity at t = 0, and a joint held by dry friction (Talos' URDF: 1 N·m on the upper body) creeps at a few
mrad/s until its servo's error overcomes it — the longer, the softer the servo and the slower the joint's
reference. Measured on the physics family (seed 0, the tuning seed; true task sets and gazed points): with soft
servos 50–90 % of what the true sets leave lies in the first 0.2–0.4 s, most of it on the arms. Modelling it did
not help: a second-order term (τ²/4) q⃛ per servo group, the joint-space inertia coupling (d/dt of M q̈ / k), or
τ_max raised to 0.25 s each remove ≤ 10 % of it; even the simulator's true time constants joint by joint, against
the true reference, leave two thirds of the first-order error (friction and coupling).

So the transient is left out, joint by joint, as a joint at a bound is (:mod:`.bounds`): joint j's coordinate
is removed from q̇, from every Jacobian and from the regularisation's columns at the samples before its speed
|q̇_j| first stops rising — from there on its servo tracks a reference that no longer runs away from it — and
never past :data:`CATCH_UP_TIME_CONSTANTS` × τ_max (the pool's bound of the slowest servo's time constant; after
3 τ a critically damped servo's velocity error is below 2 % of the step). A joint that starts at its largest
speed loses nothing, and a motion that does not start from rest (its first sample faster than half its peak
speed) nothing at all: its servos are already tracking (kinematic motions published at 100 Hz from a 200 Hz
controller fit a significant lag of 1–4 ms, the forward difference's averaging, but start at their peak speed).
On the true sets this removes 30–80 % of what they leave while masking 3–6 % of the servoed joints' samples
(soft, seed 0). Joint by joint rather than a global skip of the start: skipping the first 0.1 s or 0.3 s of every
joint gave back the same number of exact sets on seed 0 (as many lost as fixed; presumably because the fastest
part of every task's motion goes with it, while joint by joint the stiff legs, which carry the hold tasks ``com``
and ``two_feet``, catch up within a few samples). Joint by joint, seed 0: soft 27 → 28/38 exact (4 fixed, 3
lost), nominal 34 → 35/38 (3 fixed, 2 lost): the selection of :mod:`.separation` stays on a knife's edge there.

It applies to servo-tracked motions only: when the pool declares a servo lag, the data are exact (no lag is fitted
on smoothed data, :func:`.regularisation.regularisation_columns`), the analysis of the whole motion found the lag
significant (``regularisation.servo_lag`` of its result), the motion starts from rest and it starts with servos
catching up (:func:`catches_up`); then the motion is analysed again with the mask (1.5–2.5× the CPU of one
analysis). Kinematic motions fit no significant lag (τ < 10⁻⁴ s) or do not start from rest (kinematic seed 1: none
of 615 motions of 13 families has both), and are analysed as before, bit for bit. The result says what was left
out (a warning and ``regularisation.servo_lag.catch_up_s``).

A significant lag and a start from rest do not make a servo transient. A motion *commanded* to start smoothly
from rest — the min-jerk returns to the rest posture of ``bench latency``'s stream (kinematic sot_sim, not stacks
of tasks: the pool cannot explain them and the bounded lag columns absorb part of what is left, up to τ_max) —
accelerates every joint until the middle of the motion (0.57–0.72 s there). Its reference's velocity rises from 0,
so a servo tracking it has a velocity error τ q̈ from the first sample: the first-order expansion holds throughout,
there is no transient to leave out. And the mask degenerates there: every joint is still accelerating at the
horizon, so every joint is cut at 3 τ_max — the global skip of the start that was tried and not kept (above). A
servo that starts from rest behind a reference already at full speed catches up within a few τ (below 2 % of the
velocity error after 3 τ), and its joint's speed stops rising there: so the motion starts with servos catching
up when most of its servoed joints that move stop accelerating before :data:`CATCH_UP_TIME_CONSTANTS` × τ_max
(:data:`CAUGHT_UP_SHARE`). Measured (nothing tuned: the share is a majority, the horizon the mask's own): physics
seed 0, nominal and soft (76 motions), 0.77–1 of the moving servoed joints stop rising within 0.3 s; the 10 live
returns, none of 30 (8 of them took the second analysis before: 6 fit a significant lag, 2 in their first segment).
"""

from __future__ import annotations

import numpy as np

from ..motion import Motion
from ..pool import TaskPool
from ..results import RecognitionResult

CATCH_UP_TIME_CONSTANTS = 3.0  # a joint is left out for at most this many τ_max from the start
FROM_REST = 0.5  # a motion starts from rest when its first sample's speed ‖q̇‖ is below this share of its peak
CAUGHT_UP_SHARE = 0.5  # ... and with servos catching up when more of its moving servoed joints than this share stop
# accelerating within the horizon (a majority: physics seed 0 ≥ 0.77, the live stream's min-jerk returns 0)


def lagged(result: RecognitionResult, pool: TaskPool) -> bool:
    """Whether ``result`` (of a whole motion, not cut into segments) found the pool's servo lag significant."""
    return pool.servo_lag is not None and not result.segments and "servo_lag" in (result.regularisation or {})


def catch_up_mask(motion: Motion, pool: TaskPool) -> np.ndarray | None:
    """(T, nv) with 0 where a servoed joint has not yet caught up with its reference (before its speed first
    stops rising, within :data:`CATCH_UP_TIME_CONSTANTS` × τ_max of the start), 1 elsewhere; None if no sample of
    any joint is left out, the motion does not start from rest, does not start with servos catching up
    (:func:`catches_up`) or the pool has no servo lag."""
    if pool.servo_lag is None or motion.n_samples < 2 or not starts_from_rest(motion):
        return None
    servoed, first, horizon = _speed_rise(motion, pool)
    if not catches_up(first, horizon, motion.velocities[:, servoed]):
        return None
    first = np.minimum(first, horizon)
    if not first.any():
        return None
    mask = np.ones_like(motion.velocities)
    mask[:, servoed] = (np.arange(motion.n_samples)[:, None] >= first[None, :]).astype(float)
    return mask


def _speed_rise(motion: Motion, pool: TaskPool) -> tuple[np.ndarray, np.ndarray, int]:
    """The servoed joints' coordinates (n,), the sample after which each one's speed |q̇_j| first drops
    (n,; ``motion.n_samples`` if it never does), and the samples before :data:`CATCH_UP_TIME_CONSTANTS` × τ_max."""
    servoed = np.flatnonzero(np.any(pool.servo_lag.profiles > 0.0, axis=0))
    speed = np.abs(motion.velocities[:, servoed])  # (T, n)
    horizon_s = CATCH_UP_TIME_CONSTANTS * pool.servo_lag.max_time_constant_s
    horizon = int(np.count_nonzero(motion.times_s - motion.times_s[0] < horizon_s - 1e-9))  # the samples before it
    falling = speed[1:] < speed[:-1]  # (T-1, n): the speed drops after sample k
    return servoed, np.where(falling.any(axis=0), np.argmax(falling, axis=0), motion.n_samples), horizon


def catches_up(first: np.ndarray, horizon: int, velocities: np.ndarray) -> bool:
    """Whether a motion from rest starts with servos catching up with a reference already at full speed: more
    than :data:`CAUGHT_UP_SHARE` of the servoed joints that move (``velocities`` (T, n)) stop accelerating
    (``first`` (n,), the sample after which each one's speed first drops) before the ``horizon``'s sample; not a
    motion commanded to accelerate from rest (see the module docstring)."""
    moving = np.any(velocities != 0.0, axis=0)
    return bool(np.count_nonzero(moving & (first < horizon)) > CAUGHT_UP_SHARE * np.count_nonzero(moving))


def starts_from_rest(motion: Motion) -> bool:
    """Whether the robot starts from rest, accelerating into its motion: its first sample's speed is below
    :data:`FROM_REST` × its peak speed (physics family, seed 0: at most 0.068 of it; the kinematic motions of seed
    1 that fit a significant lag start at 0.83–1 of it)."""
    speed = np.linalg.norm(motion.velocities, axis=1)
    return bool(speed[0] < FROM_REST * np.max(speed))


def catch_up_s(mask: np.ndarray, motion: Motion) -> float:
    """How long [s] from the start the slowest joint was left out (0 if none)."""
    rows = np.flatnonzero((mask == 0.0).any(axis=1))
    return float(motion.times_s[rows[-1]] + motion.weights_s[rows[-1]] - motion.times_s[0]) if rows.size else 0.0


def catch_up_warning(mask: np.ndarray, motion: Motion) -> str:
    """One line: how many joints were left out at the start, the slowest for how long."""
    joints = int(np.count_nonzero((mask == 0.0).any(axis=0)))
    return (f"start-up transient (servo lag significant): {joints} joint(s) left out until their servos caught up "
            f"with the reference, the slowest for the first {1000 * catch_up_s(mask, motion):.0f} ms")
