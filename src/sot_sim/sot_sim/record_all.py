"""Record simulated scenarios to rosbag2 bags, without a ROS graph (``python -m sot_sim.record_all``).

Each scenario is simulated (:func:`sot_sim.scenarios.simulate_scenario`) and written to ``<out>/motion_<id>/``
with the topics the live ``sot_sim`` node publishes: ``/joint_states`` (32 actuated joints, position and
velocity), ``/base_pose`` and ``/ground_truth`` (JSON). Stamps start at the fixed epoch :data:`sot_sim.standing.T0_NS` and the
content is deterministic, so regenerating a bag reproduces it bit for bit.

``python -m sot_sim.record_all`` regenerates the nine paper motions in the repository's ``bags/paper``
(``make bags``); ``ros2 run sot_sim record`` is the same command with ``--out`` defaulting to ``bags/paper``
of the working directory.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from task_recognition.bag_format import STORAGES
from task_recognition.bag_writer import BagWriter
import numpy as np

from task_recognition.errors import ConfigError, SolverError, TaskRecognitionError
from task_recognition.progress import progress_bar, set_quiet

from task_recognition.config import config_file

from .scenarios import ScenarioRun, load_scenarios, simulate_scenario
from .standing import LEAD_IN_S, T0_NS, stand_before
REPO_BAGS = Path(__file__).resolve().parents[3] / "bags" / "paper"


@dataclass(frozen=True)
class RecordedBag:
    """A bag written by :func:`record`."""

    scenario: str
    path: Path
    samples: int
    size_bytes: int


def bag_directory(out: Path, scenario_id: str) -> Path:
    """``<out>/motion_<id>``."""
    return Path(out) / f"motion_{scenario_id}"


def write_run(run: ScenarioRun, path: Path, joint_names: list[str], storage: str = "mcap", t0_ns: int = T0_NS,
              lead_in_s: float = LEAD_IN_S) -> int:
    """Write one simulated motion (ground truth first, then every sample), preceded by ``lead_in_s`` of the robot
    standing still at its initial configuration (stamped before ``t0_ns``, the motion's first sample: a recording
    starts before the motion, so its onset is seen); returns the number of samples."""
    trajectory, velocities = stand_before(run.trajectory(joint_names), run.joint_velocities(), lead_in_s)
    with BagWriter(path, storage=storage, overwrite=True) as bag:
        bag.write_ground_truth(t0_ns + int(round(trajectory.times_s[0] * 1e9)), run.ground_truth_dict())
        bag.write_trajectory(trajectory, t0_ns, velocities=velocities)
    return trajectory.n_samples


def record(
    scenario_ids: list[str] | None,
    out: Path,
    storage: str = "mcap",
    duration_s: float | None = None,
    rate_hz: float | None = None,
    scenarios_file: Path | None = None,
    lead_in_s: float = LEAD_IN_S,
) -> list[RecordedBag]:
    """Simulate ``scenario_ids`` (default: every scenario of the file) and write one bag per scenario."""
    scenarios = load_scenarios(scenarios_file or config_file("scenarios.yaml"))
    ids = list(scenario_ids) if scenario_ids else scenarios.ids
    selected = [scenarios[sid] for sid in ids]  # unknown ids fail before anything is written
    pool = scenarios.load_pool()
    recorded = []
    with progress_bar(len(selected), "recording", "bag") as bar:
        for scenario in selected:
            check_discrete_gains(scenario, rate_hz or scenario.rate_hz)
            try:
                run = simulate_scenario(scenario, pool, scenarios, duration_s=duration_s, rate_hz=rate_hz)
            except (np.linalg.LinAlgError, FloatingPointError) as err:
                msg = f"scenario {scenario.id}: the simulation diverged ({err})"
                raise SolverError(msg) from err
            path = bag_directory(out, scenario.id)
            samples = write_run(run, path, pool.robot.actuated_joints, storage, lead_in_s=lead_in_s)
            size = sum(f.stat().st_size for f in path.iterdir())
            recorded.append(RecordedBag(scenario.id, path, samples, size))
            bar.update(1)
    return recorded


def check_discrete_gains(scenario, rate_hz: float) -> None:
    """Refuse gains the sampled stack cannot follow: ė = −λe integrated over Δt overshoots for λ·Δt > 1."""
    period = 1.0 / float(rate_hz)
    for spec in scenario.stack:
        if spec.gain * period > 1.0:
            msg = (f"scenario {scenario.id}: {spec.task} gain {spec.gain:g} 1/s × Δt {period:g} s = "
                   f"{spec.gain * period:g} > 1: the sampled stack of tasks diverges (lower the gain or raise --rate)")
            raise ConfigError(msg)


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def parser(prog: str, default_out: Path) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog,
        description="Simulate stack-of-tasks scenarios and write them to rosbag2 bags <out>/motion_<id>/ "
        "(topics /joint_states, /base_pose, /ground_truth). No ROS graph is needed.",
    )
    p.add_argument("scenarios", nargs="*", metavar="ID", help="scenario ids (default: all of the scenarios file)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output directory (default: {default_out}; with --mocap: bags/paper_mocap of the repository)")
    p.add_argument("--storage", choices=STORAGES, default="mcap", help="bag storage (default: mcap)")
    p.add_argument("--duration", type=_positive, default=None, help="motion duration [s] (default: the scenario's)")
    p.add_argument("--rate", type=_positive, default=None, help="sampling rate [Hz] (default: the scenario's)")
    p.add_argument("--lead-in", type=float, default=LEAD_IN_S, metavar="S",
                   help="standing still before the motion [s] (default %(default)s; 0: the bag starts moving)")
    p.add_argument("--scenarios-file", type=Path, default=None,
                   help="scenario file (default: share/sot_sim/config/scenarios.yaml or the repository's config/)")
    p.add_argument("--mocap", action="store_true",
                   help="write the motions seen through simulated mocap instead (sot_sim.mocap_bags.record_paper_mocap): "
                   "<out>/calibration (static half-sitting) and <out>/motion_<id> with /mocap/bodies, the IK output on "
                   "/joint_states + /base_pose and the ground truth (/ground_truth, /ground_truth/joint_states, "
                   "/ground_truth/base_pose)")
    p.add_argument("--seed", type=int, default=0, help="mocap noise seed (with --mocap; default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (it is drawn on stderr, on a terminal only)")
    return p


def main(argv: list[str] | None = None, prog: str = "record_all", default_out: Path = REPO_BAGS) -> int:
    """Command line entry point; returns the exit status (2 with a one-line message on bad input, as every
    command of the project)."""
    args = parser(prog, default_out).parse_args(sys.argv[1:] if argv is None else argv)
    set_quiet(args.quiet)
    if args.mocap:
        from .mocap_bags import REPO_MOCAP_BAGS, main as mocap_main

        out = args.out if args.out is not None else REPO_MOCAP_BAGS
        return mocap_main([*args.scenarios, "--out", str(out), "--seed", str(args.seed)])
    args.out = args.out if args.out is not None else default_out
    try:
        if not args.lead_in >= 0.0:
            raise ConfigError(f"--lead-in must be >= 0, got {args.lead_in}")
        recorded = record(args.scenarios, args.out, args.storage, args.duration, args.rate, args.scenarios_file,
                          args.lead_in)
    except TaskRecognitionError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    for bag in recorded:
        print(f"{bag.path}: scenario {bag.scenario}, {bag.samples} samples, {bag.size_bytes / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
