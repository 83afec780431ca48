"""Benchmark families of motions from more than one controller (issue 9), for ``bench accuracy --family F``.

* pink, weighted QP IK of the pool's tasks (:mod:`sot_sim.pink_motion`): ``pink`` (tasks only),
  ``pink+posture`` (a low-cost PostureTask toward the start posture, cost log-uniform in
  :data:`POSTURE_COST_RANGE`, gain in :data:`POSTURE_GAIN_RANGE`), ``pink+limits`` (ConfigurationLimit and
  VelocityLimit at :data:`VELOCITY_LIMIT_SCALE` of the URDF's velocity limits, some bound active on at least
  :data:`MIN_LIMIT_SHARE` of the samples), ``min-jerk`` (every moving task follows a minimum-jerk reference),
  ``switch`` (one task enters or leaves the stack mid-motion; truth per constant stack);
* the same pink motions through a state publisher (:mod:`sot_sim.sampling`): ``100hz`` and ``1khz``
  (published at 100 Hz / 1 kHz from the 200 Hz controller), ``quantised`` (encoders of 2¹⁷ counts/rev);
* random stacks of ``sot_sim``'s own stack of tasks (:func:`sot_sim.scenarios.random_stack`) with what real
  stacks add: ``sot_sim+posture`` (a lowest-priority posture level, gain in :data:`POSTURE_GAIN_RANGE`),
  ``sot_sim+limits`` (bounded joints locked, SoT-style, on at least :data:`MIN_LIMIT_SHARE` of the samples),
  ``sot_sim-1khz-control`` (the stack at 1 kHz, published at 200 Hz).

Motion ``k`` of seed ``s`` is drawn from ``numpy.random.default_rng([s, k])`` in every family, so that the
families start from the same draws. Truth: the identifiable tasks (:func:`sot_sim.pink_random.pink_truth`);
the posture task is regularisation, never truth; gains are scored only for moving tasks with a fixed target.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from sot_sim.pink_random import PinkMotionOptions, pink_truth, random_pink_motion
from sot_sim.sampling import Sampling, resample
from sot_sim.scenarios import random_stack
from task_recognition.stack import JointLimitMode

from ..errors import SolverError
from ..pool import TaskPool
from ..trajectory import JointTrajectory
from .families import BenchMotion, MotionSpec, infeasible_motion
from .scenario_families import identifiable_motion

POSTURE_COST_RANGE = (1e-3, 1e-1)  # QP weight of the posture task (the pool's tasks weigh 1-10)
POSTURE_GAIN_RANGE = (0.5, 2.0)  # [1/s]
VELOCITY_LIMIT_SCALE = 0.15  # share of the URDF's velocity limits (so that they bind on our motions)
MIN_LIMIT_SHARE = 0.05  # a bound is active on at least this share of the samples
ENCODER_COUNTS = 2**17  # counts per revolution
MAX_TRUTH_ATTEMPTS = 5  # sot_sim draws whose truth cannot be computed are redrawn this often


@dataclass(frozen=True)
class PinkFamily:
    """Random pink motions of the pool's tasks (``options``), published as ``sampling`` says."""

    name: str
    description: str
    options: PinkMotionOptions = field(default_factory=PinkMotionOptions)
    sampling: Sampling = field(default_factory=Sampling)
    random_posture: bool = False  # draw the posture task's cost and gain per motion

    def specs(self, count: int, seed: int) -> list[MotionSpec]:
        return [MotionSpec(self.name, f"{self.name} {k:03d}", seed, {"index": k}) for k in range(count)]

    def build(self, spec: MotionSpec, pool: TaskPool) -> BenchMotion:
        rng = np.random.default_rng([spec.seed, int(spec.params["index"])])
        options = self.options
        if self.random_posture:
            cost = float(np.exp(rng.uniform(*np.log(POSTURE_COST_RANGE))))
            options = replace(options, posture_cost=round(cost, 5), posture_gain=round(float(rng.uniform(*POSTURE_GAIN_RANGE)), 3))
        for _ in range(options.max_attempts):
            try:
                run = random_pink_motion(rng, pool, options, name=spec.name)
                truth = pink_truth(run, pool)
            except SolverError:  # no feasible draw, or pink cannot run it without one of its tasks (truth unknown)
                continue
            if not options.switch or len({tuple(sorted(s)) for s in truth.segments}) > 1:
                break  # (a switch that changes no segment's truth tests nothing)
        else:
            return infeasible_motion(spec, pool)
        trajectory = resample(run.trajectory(pool.robot.actuated_joints, pool.robot.root_nq), self.sampling,
                              seed=int(spec.params["index"]))
        return BenchMotion(
            name=spec.name,
            trajectory=trajectory,
            truth=truth.tasks,
            truth_gains=truth.gains,
            truth_targets=truth.targets,
            switch_times_s=run.motion.switch_times_s,
            truth_segments=truth.segments,
        )


PINK = PinkFamily("pink", "pink weighted QP IK, the pool's tasks only, 200 Hz")
PINK_POSTURE = PinkFamily("pink+posture", "pink + low-cost PostureTask toward the start posture", random_posture=True)
PINK_LIMITS = PinkFamily(
    "pink+limits", "pink + ConfigurationLimit and VelocityLimit, a bound active",
    PinkMotionOptions(configuration_limit=True, velocity_limit_scale=VELOCITY_LIMIT_SCALE, min_limit_share=MIN_LIMIT_SHARE),
)
MIN_JERK = PinkFamily("min-jerk", "pink, minimum-jerk reference trajectories", PinkMotionOptions(min_jerk=True))
SWITCH = PinkFamily("switch", "pink, one task added or removed mid-motion", PinkMotionOptions(switch=True))
PINK_100HZ = PinkFamily("100hz", "pink at 200 Hz published at 100 Hz", sampling=Sampling(rate_hz=100.0))
PINK_1KHZ = PinkFamily("1khz", "pink at 200 Hz published at 1 kHz (linear between control samples)", sampling=Sampling(rate_hz=1000.0))
QUANTISED = PinkFamily("quantised", "pink, encoders quantised to 2^17 counts/rev", sampling=Sampling(encoder_counts=ENCODER_COUNTS))


@dataclass(frozen=True)
class SotSimFamily:
    """Random stacks of sot_sim's stack of tasks with controller options (``random_stack`` keyword arguments)."""

    name: str
    description: str
    stack_options: dict = field(default_factory=dict)
    random_posture: bool = False  # draw the posture level's gain per motion

    def specs(self, count: int, seed: int) -> list[MotionSpec]:
        return [MotionSpec(self.name, f"{self.name} {k:03d}", seed, {"index": k}) for k in range(count)]

    def build(self, spec: MotionSpec, pool: TaskPool) -> BenchMotion:
        index = int(spec.params["index"])
        rng = np.random.default_rng([spec.seed, index])
        options = dict(self.stack_options)
        if self.random_posture:
            options["posture_gain"] = round(float(rng.uniform(*POSTURE_GAIN_RANGE)), 3)
        for _ in range(MAX_TRUTH_ATTEMPTS):
            try:
                run = random_stack(rng, pool, scenario_id=f"r{index:03d}", **options)
                return identifiable_motion(spec.name, run, pool, None)
            except SolverError:  # no feasible draw, or the stack diverges without one of its tasks (truth unknown)
                continue
        return infeasible_motion(spec, pool)


SOT_POSTURE = SotSimFamily("sot_sim+posture", "sot_sim stack + lowest-priority posture level", random_posture=True)
SOT_LIMITS = SotSimFamily(
    "sot_sim+limits", "sot_sim stack, bounded joints locked (SoT-style), a bound active",
    {"joint_limits": JointLimitMode.LOCK, "min_limited_share": MIN_LIMIT_SHARE, "max_attempts": 400},
)
SOT_1KHZ_CONTROL = SotSimFamily("sot_sim-1khz-control", "sot_sim stack controlled at 1 kHz, published at 200 Hz",
                                {"control_rate_hz": 1000.0})
