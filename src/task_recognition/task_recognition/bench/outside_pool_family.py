"""The ``outside-pool`` benchmark family: motions made with a task that the pool does not have.

Issue 9's bar: no motion made with a task outside the pool is reported with ``"explained": true``. Each motion is a
``random`` (sot_sim) or ``pink`` motion of the same ``count`` and ``seed``, recognised with a pool that lacks one
of its true tasks, drawn from the motion's name and seed, together with the pool tasks that task subsumes and the
ones that subsume it (they would explain its motion exactly: ``right_screw`` ⊃ ``right_grab``,
:meth:`~task_recognition.pool.TaskPool.subsumed_by`). No subset of that pool explains the motion: every answer
is wrong (the truth is the motion's whole set, the dropped task included, so none is exact) and a right
recognizer reports each one ``explained: false``. The report's "wrong but explained" column counts the failures.
"""

from __future__ import annotations

import zlib

import numpy as np

from ..pool import TaskPool
from .families import BenchMotion, MotionSpec, load_family

BASES = ("random", "pink")  # the families whose motions are seen through a reduced pool


def related_tasks(pool: TaskPool, name: str) -> list[str]:
    """``name``, the pool tasks it subsumes and the pool tasks that subsume it: the tasks to remove from the pool so
    that none of them can explain ``name``'s motion."""
    return sorted({name, *pool.subsumed_by(name), *(t.name for t in pool.tasks if name in pool.subsumed_by(t.name))})


class OutsidePool:
    """``random`` and ``pink`` motions recognised with one of their true tasks (and its relatives) out of the pool."""

    name = "outside-pool"
    description = "a true task missing from the pool (random stacks and pink)"

    def specs(self, count: int, seed: int) -> list[MotionSpec]:
        specs = []
        for base in BASES:
            family = load_family(base)
            for spec in family.specs(count, seed):
                params = {"base": base, "base_name": spec.name, "base_params": spec.params,
                          "section": f"outside the pool: {family.description}"}
                specs.append(MotionSpec(self.name, f"outside-pool {spec.name}", spec.seed, params))
        return specs

    def build(self, spec: MotionSpec, pool: TaskPool) -> BenchMotion:
        base = spec.params["base"]
        motion = load_family(base).build(MotionSpec(base, spec.params["base_name"], spec.seed, spec.params["base_params"]), pool)
        motion.name = spec.name
        candidates = sorted(name for name in motion.truth if name in pool.names)
        if motion.excluded is not None or not candidates:
            motion.excluded = motion.excluded or "no-task"
            return motion
        rng = np.random.default_rng([spec.seed, zlib.crc32(spec.params["base_name"].encode())])
        motion.pool_without = related_tasks(pool, candidates[int(rng.integers(len(candidates)))])
        return motion


OUTSIDE_POOL = OutsidePool()
