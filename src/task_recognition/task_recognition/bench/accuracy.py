"""``task-recognition bench accuracy``: exact-set accuracy, per-task precision/recall, gain and target errors.

Motions: (a) the nine paper motions of ``config/scenarios.yaml``; (b) random stacks (2–6 pool tasks, random
feasible targets, gains 0.5–5, random priorities, seeded) from :func:`sot_sim.scenarios.random_stack`,
noiseless. The truth of a motion is the set of its *identifiable* tasks: a task whose removal from the stack
would not change the motion (:func:`sot_sim.scenarios.identifiable_tasks`) cannot be known from it and is not
counted. Both methods run on the same motions.

``--mocap`` observes every motion through the simulated motion-capture chain instead (eq. 10–12: mocap of the
simulated robot, calibration on a static recording, per-frame IK) at three noise levels
(0.5 mm / 0.25°, 1 mm / 0.5°, 2 mm / 1°, with the default occlusion rate) and reports the same figures per level.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..config import config_file
from ..pool import TaskPool, load_pool
from ..results import Method, RecognitionResult
from ..reverse_control import RecognitionOptions, recognize


@dataclass
class Case:
    """One benchmark motion and what each method found in it."""

    name: str
    truth: list[str]
    truth_gains: dict[str, float]  # moving tasks only
    truth_targets: dict[str, list[float]]
    found: dict[str, RecognitionResult] = field(default_factory=dict)


def target_errors(kind: str, truth: list[float], found: list[float]) -> tuple[float | None, float | None]:
    """(position error [m], orientation error [rad]) between two targets in ``Task.target_to_list`` form."""
    t, f = np.asarray(truth), np.asarray(found)
    if kind in ("com", "position"):
        return float(np.linalg.norm(t - f)), None
    if kind == "gaze":
        return float(np.linalg.norm(t[:3] - f[:3])), None
    if kind in ("placement", "relative_placement"):
        rel = pin.XYZQUATToSE3(t).actInv(pin.XYZQUATToSE3(f))
        return float(np.linalg.norm(t[:3] - f[:3])), float(np.linalg.norm(pin.log3(rel.rotation)))
    if kind == "orientation":
        rt = pin.Quaternion(t[3], *t[:3]).toRotationMatrix()
        rf = pin.Quaternion(f[3], *f[:3]).toRotationMatrix()
        return None, float(np.linalg.norm(pin.log3(rt.T @ rf)))
    return None, None


def summarise(cases: list[Case], method: Method, pool: TaskPool) -> dict:
    """Accuracy figures of one method over ``cases``."""
    exact = sum(sorted(c.found[method.value].names) == sorted(c.truth) for c in cases)
    per_task = {}
    for name in pool.names:
        tp = sum(name in c.truth and name in c.found[method.value].names for c in cases)
        fp = sum(name not in c.truth and name in c.found[method.value].names for c in cases)
        fn = sum(name in c.truth and name not in c.found[method.value].names for c in cases)
        per_task[name] = {
            "precision": tp / (tp + fp) if tp + fp else None,
            "recall": tp / (tp + fn) if tp + fn else None,
            "support": tp + fn,
        }
    gain_err, pos_err, rot_err = [], [], []
    for c in cases:
        for task in c.found[method.value].tasks:
            if task.name in c.truth_gains and task.gain is not None:
                gain_err.append(abs(task.gain - c.truth_gains[task.name]) / c.truth_gains[task.name])
            if task.name in c.truth_gains and task.name in c.truth_targets:
                pos, rot = target_errors(pool[task.name].kind, c.truth_targets[task.name], task.target)
                if pos is not None:
                    pos_err.append(pos)
                if rot is not None:
                    rot_err.append(rot)

    def stats(values: list[float], scale: float) -> dict:
        if not values:
            return {"n": 0}
        arr = np.asarray(values) * scale
        return {"n": int(arr.size), "median": float(np.median(arr)), "p95": float(np.percentile(arr, 95)), "max": float(arr.max())}

    return {
        "cases": len(cases),
        "exact": exact,
        "exact_rate": exact / len(cases) if cases else None,
        "per_task": per_task,
        "gain_rel_error_pct": stats(gain_err, 100.0),
        "gains_within_2pct": (float(np.mean(np.asarray(gain_err) <= 0.02)) if gain_err else None),
        "target_position_error_mm": stats(pos_err, 1000.0),
        "target_orientation_error_deg": stats(rot_err, 180.0 / np.pi),
        "failures": [
            {"case": c.name, "truth": sorted(c.truth), "found": sorted(c.found[method.value].names)}
            for c in cases
            if sorted(c.found[method.value].names) != sorted(c.truth)
        ][:20],
    }


def make_case(name: str, run, pool: TaskPool, scenarios) -> Case:
    from sot_sim.scenarios import identifiable_tasks

    identifiable = {check.task for check in identifiable_tasks(run, pool, scenarios) if check.identifiable}
    truth = [gt.name for gt in run.ground_truth if gt.name in identifiable]
    gains = {gt.name: gt.gain for gt in run.ground_truth if gt.gain is not None and gt.name in identifiable}
    targets = {gt.name: gt.target for gt in run.ground_truth}
    return Case(name, truth, gains, targets)


MOCAP_LEVELS = ((0.0005, 0.25), (0.001, 0.5), (0.002, 1.0))  # (σ_p [m], σ_o [deg]) per body and axis


def analyse(case: Case, run, pool: TaskPool, methods: list[Method], mocap: tuple[float, float] | None = None, seed: int = 0) -> None:
    if mocap is None:
        trajectory = run.trajectory(pool.robot.actuated_joints, pool.robot.root_nq)
    else:
        from sot_sim.mocap import MocapNoise, mocap_chain

        noise = MocapNoise(position_std_m=mocap[0], orientation_std_deg=mocap[1])
        trajectory = mocap_chain(run, noise=noise, seed=seed, robot=pool.robot)
    for method in methods:
        case.found[method.value] = recognize(trajectory, pool, RecognitionOptions(method=method))


def format_report(report: dict) -> str:
    lines = []
    sections = [("", report)] + [
        (f"mocap {lv['position_std_mm']:g} mm / {lv['orientation_std_deg']:g}°: ", lv) for lv in report.get("mocap", [])
    ]
    for prefix, section in sections:
        lines += _format_section(prefix, section)
    lines.append(f"elapsed {report['elapsed_s']:.0f} s")
    return "\n".join(lines)


def _format_section(prefix: str, report: dict) -> list[str]:
    lines = []
    for part in ("paper_motions", "random_stacks"):
        if part not in report:
            continue
        first = next(iter(report[part].values()))
        lines.append(f"## {prefix}{part.replace('_', ' ')} ({first['cases']} motions)")
        lines.append("| method | exact sets | gain error median / p95 / max [%] | gains within 2 % | target pos. error median / max [mm] | target orient. error median / max [deg] |")
        lines.append("|---|---|---|---|---|---|")
        for method in report[part]:
            s = report[part][method]
            if s is None:
                continue
            g, p, r = s["gain_rel_error_pct"], s["target_position_error_mm"], s["target_orientation_error_deg"]
            fmt = lambda d, k: f"{d[k]:.3g}" if d.get("n") else "–"  # noqa: E731
            within = f"{100 * s['gains_within_2pct']:.1f} %" if s["gains_within_2pct"] is not None else "–"
            lines.append(
                f"| {method} | {s['exact']}/{s['cases']} ({100 * s['exact_rate']:.1f} %) | {fmt(g, 'median')} / {fmt(g, 'p95')} / {fmt(g, 'max')} | {within} "
                f"| {fmt(p, 'median')} / {fmt(p, 'max')} | {fmt(r, 'median')} / {fmt(r, 'max')} |"
            )
        lines.append("")
        methods = list(report[part])
        lines.append("| task | " + " | ".join(f"{m} precision / recall" for m in methods) + " |")
        lines.append("|---|" + "---|" * len(methods))
        for name in first["per_task"]:
            cells = []
            for method in methods:
                pt = report[part][method]["per_task"][name]
                p = "–" if pt["precision"] is None else f"{pt['precision']:.3f}"
                r = "–" if pt["recall"] is None else f"{pt['recall']:.3f}"
                cells.append(f"{p} / {r} (n={pt['support']})")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="task-recognition bench accuracy", description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=200, help="number of random stacks (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenarios", default=None, help="scenario file (default: config/scenarios.yaml)")
    parser.add_argument("--methods", default="robust,paper", help="comma-separated (default: %(default)s)")
    parser.add_argument("--mocap", action="store_true", help="observe the motions through the simulated mocap + IK chain")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    from sot_sim.scenarios import load_scenarios, random_stack, simulate_scenario

    methods = [Method(m) for m in args.methods.split(",")]
    start = time.perf_counter()
    scenarios = load_scenarios(args.scenarios or config_file("scenarios.yaml"))
    pool = load_pool(scenarios.pool_file)
    report: dict = {}
    levels: list[tuple[float, float] | None] = list(MOCAP_LEVELS) if args.mocap else [None]
    runs = [(f"motion {sc.id}", simulate_scenario(sc, pool, scenarios), scenarios) for sc in scenarios]
    rng = np.random.default_rng(args.seed)
    random_runs = [(f"random {k:03d}", random_stack(rng, pool, scenario_id=f"r{k:03d}"), None) for k in range(args.count)]
    for level in levels:
        part: dict = {}
        for label, batch in (("paper_motions", runs), ("random_stacks", random_runs)):
            if not batch:
                continue
            cases = []
            for k, (name, run, refs) in enumerate(batch):
                case = make_case(name, run, pool, refs)
                analyse(case, run, pool, methods, level, seed=args.seed + k)
                cases.append(case)
            part[label] = {m.value: summarise(cases, m, pool) for m in methods}
        if level is None:
            report.update(part)
        else:
            report.setdefault("mocap", []).append(
                {"position_std_mm": level[0] * 1000.0, "orientation_std_deg": level[1], **part}
            )
    report["elapsed_s"] = time.perf_counter() - start
    print(json.dumps(report, indent=1) if args.json else format_report(report))
    return 0
