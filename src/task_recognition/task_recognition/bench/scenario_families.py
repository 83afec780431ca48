"""The benchmark families of the ``sot_sim`` simulator: ``paper``, ``random`` and ``mocap``.

* ``paper``: the nine motions of the paper's Table I (``config/scenarios.yaml``; ``count`` is ignored).
* ``random``: random stacks (2–6 pool tasks, random feasible targets, gains 0.5–5, random priorities) of
  :func:`sot_sim.scenarios.random_stack`, noiseless. The stacks are drawn in sequence from one generator seeded
  with ``seed`` (a rejected draw moves the generator on), so ``specs`` draws them in the driver — one
  simulation per draw — and each spec carries the generator state of its accepted draw: the worker re-draws and
  simulates exactly that stack. The motions are those of every earlier version of this benchmark.
* ``mocap``: the paper motions and ``count`` random stacks observed through the simulated motion-capture chain
  (eq. 10–12: mocap of the simulated robot, calibration on a static recording, per-frame IK) at three noise
  levels (:data:`MOCAP_LEVELS`), one report section per level and source; the mocap noise seed of the k-th
  motion of a source is ``seed + k``.

Truth is the set of *identifiable* tasks (:func:`sot_sim.scenarios.identifiable_tasks`): a task whose removal
leaves the motion unchanged cannot be known from it and is not counted.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from ..config import config_file
from ..errors import SolverError
from ..pool import TaskPool, load_pool
from .families import BenchMotion, MotionSpec

MOCAP_LEVELS = ((0.0005, 0.25), (0.001, 0.5), (0.002, 1.0))  # (σ_p [m], σ_o [deg]) per body and axis
RANDOM_MAX_ATTEMPTS = 50  # draws per random stack before giving up (as random_stack's default)


@lru_cache(maxsize=1)
def _scenarios():
    """``config/scenarios.yaml``, once per process (it caches the runs that ``final_of`` targets refer to)."""
    from sot_sim.scenarios import load_scenarios

    return load_scenarios(config_file("scenarios.yaml"))


def identifiable_motion(name: str, run, pool: TaskPool, scenarios) -> BenchMotion:
    """The noiseless trajectory of ``run`` with its identifiable truth."""
    from sot_sim.scenarios import identifiable_tasks

    identifiable = {check.task for check in identifiable_tasks(run, pool, scenarios) if check.identifiable}
    return BenchMotion(
        name=name,
        trajectory=run.trajectory(pool.robot.actuated_joints, pool.robot.root_nq),
        truth=[gt.name for gt in run.ground_truth if gt.name in identifiable],
        truth_gains={gt.name: gt.gain for gt in run.ground_truth if gt.gain is not None and gt.name in identifiable},
        truth_targets={gt.name: gt.target for gt in run.ground_truth},
    )


class _SimulatedMotions:
    """A family of simulated stack-of-tasks runs: :meth:`simulate` gives the run with its motion (the mocap family
    sees the run through the mocap chain), :meth:`build` the motion."""

    def run(self, spec: MotionSpec, pool: TaskPool) -> tuple[Any, Any]:
        """The simulated run of ``spec`` and the scenario set it comes from (None: none)."""
        raise NotImplementedError

    def simulate(self, spec: MotionSpec, pool: TaskPool) -> tuple[Any, BenchMotion]:
        run, scenarios = self.run(spec, pool)
        return run, identifiable_motion(spec.name, run, pool, scenarios)

    def build(self, spec: MotionSpec, pool: TaskPool) -> BenchMotion:
        return self.simulate(spec, pool)[1]


class PaperMotions(_SimulatedMotions):
    """The paper's Table I motions, noiseless."""

    name = "paper"
    description = "paper motions"

    def specs(self, count: int, seed: int) -> list[MotionSpec]:
        return [MotionSpec(self.name, f"motion {sc.id}", seed, {"scenario": sc.id}) for sc in _scenarios()]

    def run(self, spec: MotionSpec, pool: TaskPool) -> tuple[Any, Any]:
        from sot_sim.scenarios import simulate_scenario

        scenarios = _scenarios()
        return simulate_scenario(scenarios[spec.params["scenario"]], pool, scenarios), scenarios


class RandomStacks(_SimulatedMotions):
    """Random feasible stacks of 2–6 pool tasks, noiseless."""

    name = "random"
    description = "random stacks"

    def specs(self, count: int, seed: int) -> list[MotionSpec]:
        """Draw the ``count`` stacks in sequence (this simulates each draw once; see the module docstring)."""
        from sot_sim.scenarios import random_stack

        from ..progress import progress_bar

        pool = load_pool(_scenarios().pool_file)
        rng = np.random.default_rng(seed)
        specs = []
        with progress_bar(count, "drawing random stacks", "stack") as bar:
            for k in range(count):
                for _ in range(RANDOM_MAX_ATTEMPTS):
                    state = rng.bit_generator.state
                    try:
                        random_stack(rng, pool, scenario_id=f"r{k:03d}", max_attempts=1)
                    except SolverError:
                        continue
                    break
                else:
                    msg = f"random_stack: no feasible stack found in {RANDOM_MAX_ATTEMPTS} attempts"
                    raise SolverError(msg)
                specs.append(MotionSpec(self.name, f"random {k:03d}", seed, {"index": k, "rng_state": state}))
                bar.update(1)
        return specs

    def run(self, spec: MotionSpec, pool: TaskPool) -> tuple[Any, Any]:
        from sot_sim.scenarios import random_stack

        rng = np.random.default_rng()
        rng.bit_generator.state = spec.params["rng_state"]
        return random_stack(rng, pool, scenario_id=f"r{spec.params['index']:03d}", max_attempts=1), None


class MocapMotions:
    """The paper motions and random stacks seen through the simulated mocap + IK chain, at three noise levels."""

    name = "mocap"
    description = "paper motions and random stacks through simulated mocap + IK, 3 noise levels"
    sources = {"paper": PaperMotions(), "random": RandomStacks()}

    def specs(self, count: int, seed: int) -> list[MotionSpec]:
        by_source = {"paper": self.sources["paper"].specs(count, seed),
                     "random": self.sources["random"].specs(count, seed) if count > 0 else []}
        specs = []
        for position_std_m, orientation_std_deg in MOCAP_LEVELS:
            level = f"mocap {position_std_m * 1000.0:g} mm / {orientation_std_deg:g}°"
            for source, source_specs in by_source.items():
                for k, base in enumerate(source_specs):
                    params = {**base.params, "source": source, "level": [position_std_m, orientation_std_deg],
                              "section": f"{level}: {self.sources[source].description}",
                              # the three levels share names and seeds, and the names are the paper / random
                              # families' own: the cache needs the family and the level in its file name
                              "cache_name": f"mocap {position_std_m * 1000.0:g}mm {orientation_std_deg:g}deg "
                                            f"{base.name}"}
                    specs.append(MotionSpec(self.name, base.name, seed + k, params))
        return specs

    def build(self, spec: MotionSpec, pool: TaskPool) -> BenchMotion:
        from sot_sim.mocap_chain import mocap_chain
        from sot_sim.mocap_setup import MocapNoise

        run, motion = self.sources[spec.params["source"]].simulate(spec, pool)
        position_std_m, orientation_std_deg = spec.params["level"]
        noise = MocapNoise(position_std_m=position_std_m, orientation_std_deg=orientation_std_deg)
        motion.trajectory = mocap_chain(run, noise=noise, seed=spec.seed, robot=pool.robot)
        return motion


PAPER = PaperMotions()
RANDOM = RandomStacks()
MOCAP = MocapMotions()
