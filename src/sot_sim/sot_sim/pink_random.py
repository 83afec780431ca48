"""Random motions of the pool's tasks by pink (:mod:`sot_sim.pink_motion`), and their truth.

Truth is, as for the stack of tasks, the identifiable set: :func:`pink_truth` re-simulates the motion without
each task (every resolved target unchanged) and keeps the tasks whose removal moves a joint by more than
:data:`sot_sim.scenarios.IDENTIFIABILITY_TOLERANCE_RAD`; the posture task is regularisation, never truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from task_recognition.errors import ConfigError, SolverError
from task_recognition.pool import TaskPool

from .pink_motion import DEFAULT_POSTURE_GAIN, PinkMotion, PinkRun, PinkTaskSpec, simulate_pink
from .scenarios import DEFAULT_RATE_HZ, IDENTIFIABILITY_TOLERANCE_RAD, IdentifiabilityCheck, random_task_specs

COST_RANGE = (1.0, 10.0)  # QP weights of the random tasks


@dataclass
class PinkTruth:
    """Identifiable tasks of a pink motion, overall and per constant stack (between switches)."""

    tasks: list[str]
    gains: dict[str, float]  # moving tasks with a fixed target (exponential behaviour) only
    targets: dict[str, list[float]]
    segments: list[list[str]] = field(default_factory=list)  # one per constant stack when there are switches
    checks: list[IdentifiabilityCheck] = field(default_factory=list)


def pink_truth(run: PinkRun, pool: TaskPool, tolerance_rad: float = IDENTIFIABILITY_TOLERANCE_RAD) -> PinkTruth:
    """The identifiable set of ``run``: re-simulate without each task (every other resolved target unchanged)
    and keep the tasks whose removal moves an actuated joint by ``tolerance_rad``; per segment, the active
    identifiable tasks whose removal changes the motion inside that segment by ``tolerance_rad``."""
    root = pool.robot.root_nq
    motion = run.motion
    dt = 1.0 / motion.rate_hz
    bounds = [0.0, *motion.switch_times_s, float("inf")]
    changes: dict[str, np.ndarray] = {}
    checks = []
    for name in motion.task_names:
        other = simulate_pink(motion.without(name), pool, run.configurations[0], run.resolved, check_limits=False)
        changes[name] = np.max(np.abs(other.configurations[:, root:] - run.configurations[:, root:]), axis=1)
        change = float(changes[name].max())
        checks.append(IdentifiabilityCheck(name, change, change >= tolerance_rad))
    tasks = [c.task for c in checks if c.identifiable]
    segments = []
    if len(bounds) > 2:
        for start, stop in zip(bounds[:-1], bounds[1:]):
            inside = (run.times_s >= start - 1e-9) & (run.times_s < stop - 1e-9)
            segment = []
            for spec in motion.tasks:
                alive = any(spec.active(t, dt) for t in run.times_s[inside])
                if alive and spec.name in tasks and changes[spec.name][inside].max(initial=0.0) >= tolerance_rad:
                    segment.append(spec.name)
            segments.append(segment)
    gains = {s.name: s.spec.gain for s in motion.tasks if s.name in tasks and not s.spec.hold and s.min_jerk_s is None}
    targets = {name: list(r.target) for name, r in run.resolved.items()}
    return PinkTruth(tasks, gains, targets, segments, checks)


@dataclass(frozen=True)
class PinkMotionOptions:
    """What random pink motions look like (every field is a JSON-able benchmark parameter)."""

    posture_cost: float | None = None
    posture_gain: float = DEFAULT_POSTURE_GAIN
    configuration_limit: bool = False
    velocity_limit_scale: float | None = None
    min_limit_share: float = 0.0  # redraw until a bound is active on at least this share of the samples
    min_jerk: bool = False  # every moving task follows a min-jerk reference
    switch: bool = False  # one task enters or leaves the stack mid-motion
    rate_hz: float = DEFAULT_RATE_HZ
    min_tasks: int = 2
    max_tasks: int = 5
    hold_probability: float = 0.3
    convergence: float = 0.05
    max_attempts: int = 50


def _draw_motion(rng: np.random.Generator, pool: TaskPool, options: PinkMotionOptions, name: str) -> PinkMotion:
    specs = random_task_specs(rng, pool, options.min_tasks, options.max_tasks, options.hold_probability)
    costs = rng.uniform(*COST_RANGE, size=len(specs))
    moving = [s.gain for s in specs if not s.hold] or [min(s.gain for s in specs)]  # all-hold draws are redrawn
    settle = float(np.clip(3.5 / min(moving), 2.0, 7.0))  # ~97 % convergence of the slowest task
    tasks = []
    mj_durations = rng.uniform(0.8, 2.0, size=len(specs))
    for spec, cost, mj in zip(specs, costs, mj_durations):
        min_jerk_s = round(float(mj), 3) if options.min_jerk and not spec.hold else None
        tasks.append(PinkTaskSpec(spec, round(float(cost), 3), min_jerk_s=min_jerk_s))
    duration = settle + (max(t.min_jerk_s or 0.0 for t in tasks) if options.min_jerk else 0.0)
    if options.switch:
        switch_at = round(float(rng.uniform(0.8, 1.5)), 3)
        k = int(rng.integers(len(tasks)))
        if bool(rng.random() < 0.5) or tasks[k].spec.hold:  # enters mid-motion, the stack settles before
            tasks[k] = replace(tasks[k], start_s=switch_at)
            duration = switch_at + settle + (tasks[k].min_jerk_s or 0.0)
        else:  # leaves mid-motion, while the others still move
            tasks[k] = replace(tasks[k], stop_s=switch_at)
            duration = max(duration, switch_at + 1.0)
    return PinkMotion(
        tasks=tuple(tasks),
        duration_s=round(duration, 3),
        rate_hz=options.rate_hz,
        posture_cost=options.posture_cost,
        posture_gain=options.posture_gain,
        configuration_limit=options.configuration_limit,
        velocity_limit_scale=options.velocity_limit_scale,
        name=name,
    )


def random_pink_motion(rng: np.random.Generator, pool: TaskPool, options: PinkMotionOptions = PinkMotionOptions(),
                       name: str = "pink") -> PinkRun:
    """A random pink motion of the pool's tasks (drawn as :func:`sot_sim.scenarios.random_task_specs`, QP
    weights uniform in :data:`COST_RANGE`), simulated. Draws that pink cannot solve, that leave the joint
    limits (when not enforced), whose moving tasks do not converge, or on which a bound is active on fewer
    than ``min_limit_share`` of the samples are redrawn."""
    for _ in range(options.max_attempts):
        motion = _draw_motion(rng, pool, options, name)
        if all(t.spec.hold for t in motion.tasks):
            continue
        try:
            run = simulate_pink(motion, pool)
        except (SolverError, ConfigError):
            continue
        if run.limit_samples < options.min_limit_share * run.times_s.size:
            continue
        if run.converged(options.convergence):
            return run
    msg = f"random_pink_motion: no feasible motion found in {options.max_attempts} attempts"
    raise SolverError(msg)
