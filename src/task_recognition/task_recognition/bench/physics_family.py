"""Benchmark families of issue 13: stacks of the pool tracked by Talos in MuJoCo (:mod:`sot_sim.physics`).

Each motion is a stack of tasks of the paper (the nine Table I motions of ``config/scenarios.yaml``) or a random
standing stack (:func:`sot_sim.physics.random_standing_stack`; motion ``k`` of seed ``s`` drawn from
``default_rng([s, k])``, so every motion is built on its own; both feet and the CoM are always in the stack), simulated kinematically, then tracked by the
dynamic robot with a servo setting of ``config/physics.yaml``: ``nominal`` (kp 1000 legs and torso, 500 arms,
300 head), ``soft`` (upper body kp / 4), ``stiff`` (every kp × 4). The recognizer sees the measured joints and
base pose. Family ``physics`` has one report section per setting; ``physics-nominal`` / ``-soft`` / ``-stiff``
one setting each.

The truth is the set of identifiable tasks of the kinematic stack (a task whose removal would not change the
commanded motion cannot be known from it); a motion in which the robot fell is excluded (``"fell"``) and
counted. ``info`` of each motion: ``tracking_rms_rad`` (measured − commanded driven joints),
``left_sole_mm`` / ``left_sole_deg`` (largest motion of the support sole from its first placement),
``torque_saturation_share`` (share of joint-samples at the torque limit).
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np

from ..config import config_file
from ..pool import TaskPool
from ..errors import SolverError
from .families import BenchMotion, MotionSpec, infeasible_motion

SERVO_SECTIONS = {"nominal": "physics, nominal servos", "soft": "physics, soft servos (upper body kp / 4)",
                  "stiff": "physics, stiff servos (kp × 4)"}


class PhysicsMotions:
    """The paper motions and ``count`` random standing stacks, tracked with each of ``servos`` (one report
    section per setting)."""

    def __init__(self, name: str, servos: tuple[str, ...]) -> None:
        self.name, self.servos = name, servos
        self.description = SERVO_SECTIONS[servos[0]] if len(servos) == 1 else "physics (MuJoCo), " + " / ".join(servos) + " servos"

    def specs(self, count: int, seed: int) -> list[MotionSpec]:
        from .scenario_families import PAPER

        paper = [(spec.name, {"scenario": spec.params["scenario"]}) for spec in PAPER.specs(count, seed)]
        random = [(f"random {k:03d}", {"index": k}) for k in range(count)]
        # the settings of one motion are consecutive specs: a worker often gets them in turn (kinematic cache)
        return [MotionSpec(self.name, f"{servos} {name}", seed, {**params, "servos": servos, "section": section})
                for name, params in paper + random for servos, section in SERVO_SECTIONS.items() if servos in self.servos]

    def build(self, spec: MotionSpec, pool: TaskPool) -> BenchMotion:
        from sot_sim.physics import track_scenario

        key = json.dumps({k: v for k, v in spec.params.items() if k not in ("servos", "section")}, sort_keys=True)
        try:
            run, kinematic = _cached_kinematic_motion(spec.seed, key, pool)
        except SolverError:  # no feasible standing stack in the generator's attempts: counted, not scored
            return infeasible_motion(spec, pool)
        tracked = track_scenario(run, pool.robot, str(spec.params["servos"]))
        translation, rotation = tracked.sole_motion["left_sole_link"]
        info = {"tracking_rms_rad": tracked.tracking_rms_rad, "left_sole_mm": 1e3 * translation,
                "left_sole_deg": float(np.degrees(rotation)), "torque_saturation_share": tracked.saturation_share}
        return replace(kinematic, name=spec.name, trajectory=tracked.trajectory,
                       excluded="fell" if tracked.fell else None, info=info)


_KINEMATIC_CACHE: dict[tuple[int, str], tuple] = {}


def _cached_kinematic_motion(seed: int, key: str, pool: TaskPool):
    """:func:`kinematic_motion` of the motion ``key`` (its params without the servo setting), kept for the few
    last motions of this process: the servo settings of one motion share its kinematic run and truth."""
    if (seed, key) not in _KINEMATIC_CACHE:
        if len(_KINEMATIC_CACHE) >= 3:
            del _KINEMATIC_CACHE[next(iter(_KINEMATIC_CACHE))]
        params = json.loads(key)
        name = f"motion {params['scenario']}" if "scenario" in params else f"random {params['index']:03d}"
        _KINEMATIC_CACHE[(seed, key)] = kinematic_motion(MotionSpec("physics", name, seed, params), pool)
    return _KINEMATIC_CACHE[(seed, key)]


def kinematic_motion(spec: MotionSpec, pool: TaskPool):
    """The commanded (kinematic) run of ``spec`` and its benchmark motion with the identifiable truth."""
    from sot_sim.physics import random_standing_stack

    from .scenario_families import PAPER, identifiable_motion

    if "scenario" in spec.params:
        return PAPER.simulate(spec, pool)
    index = int(spec.params["index"])
    run = random_standing_stack(np.random.default_rng([spec.seed, index]), pool, scenario_id=f"r{index:03d}")
    return run, identifiable_motion(spec.name, run, pool, None)


PHYSICS = PhysicsMotions("physics", tuple(SERVO_SECTIONS))
PHYSICS_NOMINAL = PhysicsMotions("physics-nominal", ("nominal",))
PHYSICS_SOFT = PhysicsMotions("physics-soft", ("soft",))
PHYSICS_STIFF = PhysicsMotions("physics-stiff", ("stiff",))


# ------------------------------------------------------------------------------------------- the figure


def residual_after(trajectory, pool: TaskPool, truth: list[str], targets: dict[str, list[float]]):
    """(times [s], ‖q̇(t)‖², ‖P_truth q̇(t)‖²): the motion and what the true tasks (with their true gazed points)
    leave of it at every sample (eq. 4), as the recognizer computes them."""
    from ..motion import prepare_motion
    from ..reverse_control.candidates import build_candidates
    from ..reverse_control.kinematics import pool_kinematics
    from ..reverse_control.problem import SelectionProblem
    from ..tasks import GazeTask

    motion = prepare_motion(trajectory, pool.robot, pool.support.frame_id)
    kin = pool_kinematics(motion, pool)
    gaze = {n: np.asarray(targets[n][:3]) for n, t in kin.tasks.items() if isinstance(t, GazeTask) and n in truth}
    gaze.update({n: np.zeros(3) + [2.0, 0.0, 1.0] for n, t in kin.tasks.items() if isinstance(t, GazeTask) and n not in gaze})
    candidates = build_candidates(kin, motion, gaze)
    space = SelectionProblem(motion, kin, None).space_of(candidates, truth)
    return motion.times_s, np.sum(motion.velocities**2, axis=1), np.sum(space.residual**2, axis=1)


def write_figure(path, scenario_id: str = "2b") -> dict:
    """PNG of paper motion ``scenario_id``: (left) joint tracking error RMS over the driven joints per servo
    setting; (right) ‖q̇‖² and what the true tasks leave of it, kinematic vs tracked. Returns the shares."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sot_sim.physics import physics_simulator

    from ..pool import load_pool

    pool = load_pool(config_file("task_pool.yaml"))
    run, case = kinematic_motion(MotionSpec(PHYSICS.name, f"motion {scenario_id}", 0, {"scenario": scenario_id}), pool)
    simulator = physics_simulator(pool.robot)
    driven = simulator.driven
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.6))
    times, motion, residual = residual_after(run.trajectory(pool.robot.actuated_joints), pool, case.truth, case.truth_targets)
    right.semilogy(times, motion, color="black", lw=1.0, label="‖q̇‖² (kinematic)")
    right.semilogy(times, np.maximum(residual, 1e-8), color="grey", lw=1.0, ls=":", label="left by the true tasks: kinematic (< 1e-8)")
    shares = {"kinematic": float(np.sum(residual) / np.sum(motion))}
    for servos, colour in (("stiff", "tab:green"), ("nominal", "tab:blue"), ("soft", "tab:red")):
        tracked = simulator.track_run(run, servos)
        error = (tracked.trajectory.positions - tracked.reference.positions)[:, driven]
        left.plot(tracked.trajectory.times_s, 1e3 * np.sqrt(np.mean(error**2, axis=1)), color=colour, label=servos)
        times, motion, residual = residual_after(tracked.trajectory, pool, case.truth, case.truth_targets)
        right.semilogy(times, np.maximum(residual, 1e-8), color=colour, lw=1.0, label=f"left by the true tasks: {servos}")
        shares[servos] = float(np.sum(residual) / np.sum(motion))
    left.set_xlabel("t [s]")
    left.set_ylabel("joint tracking error RMS [mrad]")
    left.set_title(f"motion {scenario_id}: measured − commanded joints")
    left.legend()
    right.set_xlabel("t [s]")
    right.set_ylabel("[rad²/s²]")
    right.set_ylim(5e-9, None)
    right.set_title(f"‖P q̇‖² left by the true tasks ({', '.join(case.truth)})", fontsize=9)
    right.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return shares


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m task_recognition.bench.physics_family",
                                     description="figure of the physics motions (README)")
    parser.add_argument("--figure", required=True, help="PNG to write")
    parser.add_argument("--scenario", default="2b", help="paper motion (default: %(default)s)")
    args = parser.parse_args(argv)
    shares = write_figure(args.figure, args.scenario)
    print(", ".join(f"{k}: {v:.2e} of ∫‖q̇‖² left by the true tasks" for k, v in shares.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
