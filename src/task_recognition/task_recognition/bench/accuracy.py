"""``task-recognition bench accuracy``: exact-set accuracy, per-task precision/recall, gain and target errors.

The motions come from benchmark families (:mod:`task_recognition.bench.families`; ``--list`` shows them):
by default ``paper`` (the nine paper motions of ``config/scenarios.yaml``) and ``random`` (random stacks of
2–6 pool tasks, noiseless); ``--mocap`` is ``--family mocap``: the same motions through the simulated
motion-capture chain (eq. 10–12) at three noise levels (0.5 mm / 0.25°, 1 mm / 0.5°, 2 mm / 1°). The truth of a
motion is the set of its *identifiable* tasks. Both methods run on the same motions.

Every motion is built and recognised by one call of :func:`evaluate`, in a Dask worker (``--jobs N``: a local
cluster of N processes; ``--scheduler ADDRESS``: an existing cluster; ``--jobs 1``: in this process). The
report has one section per family (or per ``params["section"]`` of its specs): the tables below, the motions
excluded from scoring (e.g. a fall) and, for motions with stack switches, the share of true switch times that
a segment boundary of the result finds within 50 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..config import config_file
from ..errors import ConfigError
from ..parallel import default_jobs, prestart, run_all
from ..pool import TaskPool, load_pool
from ..progress import set_quiet
from ..results import Method, RecognitionResult
from ..reverse_control import RecognitionOptions, recognize
from .families import FAMILIES, SWITCH_TOLERANCE_S, BenchMotion, MotionSpec, load_family

DEFAULT_FAMILIES = ("paper", "random")


@dataclass
class Case:
    """One benchmark motion, its truth and what each method found in it (what a worker sends back)."""

    name: str
    truth: list[str]
    truth_gains: dict[str, float]  # moving tasks only
    truth_targets: dict[str, list[float]]
    found: dict[str, RecognitionResult] = field(default_factory=dict)
    family: str = ""
    section: str = ""
    excluded: str | None = None
    switch_times_s: list[float] = field(default_factory=list)
    truth_segments: list[list[str]] = field(default_factory=list)
    info: dict[str, float] = field(default_factory=dict)


def evaluate(spec: MotionSpec, methods: tuple[str, ...], pool_file: str, cache: str | None = None) -> Case:
    """Build the motion of ``spec`` (or read it from ``cache``) and recognise it with every method (runs in a
    worker).

    Each spec gets a freshly loaded pool, so no task state is carried from one motion to the next whatever the
    order in which a worker receives them. The fits kept for plots are dropped from the results sent back.
    """
    pool = load_pool(pool_file)
    family = load_family(spec.family)
    motion = cached_motion(spec, family, pool, cache)
    case = Case(motion.name, list(motion.truth), dict(motion.truth_gains), dict(motion.truth_targets),
                family=spec.family, section=spec.params.get("section", family.description), excluded=motion.excluded,
                switch_times_s=list(motion.switch_times_s), truth_segments=[list(s) for s in motion.truth_segments],
                info=dict(motion.info))
    if motion.excluded is None:
        seen_with = pool.without(motion.pool_without) if motion.pool_without else pool
        for method in methods:
            result = recognize(motion.trajectory, seen_with, RecognitionOptions(method=Method(method)))
            result.first_iteration_fits = []
            case.found[method] = result
    return case


def cached_motion(spec: MotionSpec, family, pool: TaskPool, cache: str | None) -> BenchMotion:
    """The motion of ``spec``: built, or read from the directory ``cache`` where a previous run left it (one
    pickle per family, seed and motion: the cache knows nothing of the generators' code — clear it when
    ``sot_sim`` changes)."""
    if cache is None:
        return family.build(spec, pool)
    path = cache_path(spec, cache)
    if path.exists():
        with path.open("rb") as f:
            return pickle.load(f)
    motion = family.build(spec, pool)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(f".{os.getpid()}.tmp")
    with partial.open("wb") as f:
        pickle.dump(motion, f)
    partial.replace(path)  # atomic: a parallel worker never reads half a file
    return motion


def cache_path(spec: MotionSpec, cache: str) -> Path:
    """The file of ``spec``'s motion in the directory ``cache``: its name (or the ``cache_name`` a family gives
    when names repeat across its sections) and its seed."""
    name = spec.params.get("cache_name", spec.name)
    return Path(cache) / f"{name.replace(' ', '_').replace('/', '_')}_s{spec.seed}.pkl"


def switches_found(cases: list[Case], method: str, tolerance_s: float = SWITCH_TOLERANCE_S) -> dict:
    """How many true stack switches a segment boundary of ``method``'s results finds within ``tolerance_s``."""
    true_count = found = 0
    for case in cases:
        boundaries = np.array([seg.start_s for seg in case.found[method].segments[1:]])
        for t in case.switch_times_s:
            true_count += 1
            found += bool(boundaries.size and np.min(np.abs(boundaries - t)) <= tolerance_s)
    return {"switches": true_count, "found": found, "share": found / true_count if true_count else None,
            "tolerance_s": tolerance_s}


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
    # never confidently wrong: a wrong set must come with explained = false, or ambiguous (another set explains
    # the motion as well, its alternatives listed)
    wrong = [c.found[method.value] for c in cases if sorted(c.found[method.value].names) != sorted(c.truth)]
    wrong_explained = sum(r.explained for r in wrong)
    wrong_confident = sum(r.confident for r in wrong)
    # the price of that rule: a right set that comes with explained = false
    right_flagged = sum(sorted(c.found[method.value].names) == sorted(c.truth) and not c.found[method.value].explained
                        for c in cases)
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
        "wrong_explained": wrong_explained,
        "wrong_confident": wrong_confident,
        "ambiguous": sum(c.found[method.value].ambiguous for c in cases),
        "right_flagged": right_flagged,
        "per_task": per_task,
        "gain_rel_error_pct": stats(gain_err, 100.0),
        "gains_within_2pct": (float(np.mean(np.asarray(gain_err) <= 0.02)) if gain_err else None),
        "target_position_error_mm": stats(pos_err, 1000.0),
        "target_orientation_error_deg": stats(rot_err, 180.0 / np.pi),
        "failures": [_failure(c, c.found[method.value]) for c in cases
                     if sorted(c.found[method.value].names) != sorted(c.truth)][:20],
    }


def _failure(case: Case, result: RecognitionResult) -> dict:
    """What a wrong answer looked like: the spurious tasks with the share each alone explains, the missed
    tasks, the verdict and the floor (ε as a share of ∫‖q̇‖² dt)."""
    norm = result.motion_norm if result.motion_norm > 0.0 else 1.0
    return {
        "case": case.name, "truth": sorted(case.truth), "found": sorted(result.names),
        "spurious": {t.name: t.share for t in result.tasks if t.name not in case.truth},
        "missed": sorted(set(case.truth) - set(result.names)),
        "explained": result.explained, "unexplained_share": result.unexplained_share,
        "ambiguous": result.ambiguous, "alternatives": [list(names) for names in result.alternatives],
        "epsilon_share": result.epsilon / norm,
    }


def format_report(report: dict) -> str:
    lines = []
    for section in report["sections"]:
        lines += _format_section(section)
    lines.append(f"elapsed {report['elapsed_s']:.0f} s")
    return "\n".join(lines)


def _format_section(section: dict) -> list[str]:
    lines = []
    methods = section["methods"]
    scored = section["motions"] - len(section["excluded"])
    lines.append(f"## {section['section']} ({scored} motions)")
    if methods:
        lines.append("| method | exact sets | wrong but explained | wrong but confident (explained, not ambiguous) | ambiguous | right but flagged | gain error median / p95 / max [%] | gains within 2 % | target pos. error median / max [mm] | target orient. error median / max [deg] |")
        lines.append("|---|---|---|---|---|---|---|---|---|---|")
        for method, s in methods.items():
            g, p, r = s["gain_rel_error_pct"], s["target_position_error_mm"], s["target_orientation_error_deg"]
            fmt = lambda d, k: f"{d[k]:.3g}" if d.get("n") else "–"  # noqa: E731
            within = f"{100 * s['gains_within_2pct']:.1f} %" if s["gains_within_2pct"] is not None else "–"
            lines.append(
                f"| {method} | {s['exact']}/{s['cases']} ({100 * s['exact_rate']:.1f} %) | {s['wrong_explained']} | {s['wrong_confident']} | {s['ambiguous']} | {s.get('right_flagged', '–')} | {fmt(g, 'median')} / {fmt(g, 'p95')} / {fmt(g, 'max')} | {within} "
                f"| {fmt(p, 'median')} / {fmt(p, 'max')} | {fmt(r, 'median')} / {fmt(r, 'max')} |"
            )
        lines.append("")
        lines.append("| task | " + " | ".join(f"{m} precision / recall" for m in methods) + " |")
        lines.append("|---|" + "---|" * len(methods))
        for name in next(iter(methods.values()))["per_task"]:
            cells = []
            for method in methods:
                pt = methods[method]["per_task"][name]
                p = "–" if pt["precision"] is None else f"{pt['precision']:.3f}"
                r = "–" if pt["recall"] is None else f"{pt['recall']:.3f}"
                cells.append(f"{p} / {r} (n={pt['support']})")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    if section["switch_detection"]:
        lines.append(f"| method | true switches found within {1000 * SWITCH_TOLERANCE_S:.0f} ms |")
        lines.append("|---|---|")
        for method, sw in section["switch_detection"].items():
            share = "–" if sw["share"] is None else f"{100 * sw['share']:.1f} %"
            lines.append(f"| {method} | {sw['found']}/{sw['switches']} ({share}) |")
        lines.append("")
    if section.get("measurements"):
        lines.append("measured on the scored motions (median / max): "
                     + "; ".join(f"{key} {m['median']:.3g} / {m['max']:.3g}" for key, m in section["measurements"].items()))
        lines.append("")
    if section["excluded"]:
        reasons: dict[str, list[str]] = {}
        for item in section["excluded"]:
            reasons.setdefault(item["reason"], []).append(item["case"])
        lines.append(f"excluded from scoring: {len(section['excluded'])} of {section['motions']} motions ("
                     + "; ".join(f"{reason}: {', '.join(names)}" for reason, names in reasons.items()) + ")")
        lines.append("")
    return lines


def report_sections(cases: list[Case], methods: list[str], pool: TaskPool) -> list[dict]:
    """One section per ``case.section`` (in order of first appearance): scores, exclusions, switches."""
    order: dict[str, list[Case]] = {}
    for case in cases:
        order.setdefault(case.section, []).append(case)
    sections = []
    for name, members in order.items():
        scored = [c for c in members if c.excluded is None]
        with_switches = [c for c in scored if c.switch_times_s]
        sections.append({
            "section": name,
            "family": members[0].family,
            "motions": len(members),
            "excluded": [{"case": c.name, "reason": c.excluded} for c in members if c.excluded is not None],
            "methods": {m: summarise(scored, Method(m), pool) for m in methods} if scored else {},
            "switch_detection": {m: switches_found(with_switches, m) for m in methods} if with_switches else None,
            "measurements": {key: {"median": float(np.median([c.info[key] for c in scored])),
                                   "max": float(np.max([c.info[key] for c in scored]))}
                             for key in (scored[0].info if scored else {}) if all(key in c.info for c in scored)},
        })
    return sections


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="task-recognition bench accuracy", description=__doc__.splitlines()[0])
    parser.add_argument("--family", default=None,
                        help=f"comma-separated benchmark families (default: {','.join(DEFAULT_FAMILIES)}; --list shows them)")
    parser.add_argument("--mocap", action="store_true", help="same as --family mocap")
    parser.add_argument("--list", action="store_true", help="list the benchmark families and exit")
    parser.add_argument("--count", type=int, default=200, help="motions per generated family (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--methods", default="robust,paper", help="comma-separated (default: %(default)s)")
    parser.add_argument("--jobs", type=int, default=None, help="Dask worker processes (default: the CPU cores; 1: in this process)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on an existing Dask cluster (e.g. tcp://host:8786)")
    parser.add_argument("--cache", default=None, metavar="DIR",
                        help="keep the generated motions in DIR and reuse them in later runs (clear it when sot_sim changes)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true")
    return parser


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        for name in FAMILIES:
            print(f"{name:<28} {load_family(name).description}")
        return 0
    if args.count < 0:
        raise ConfigError(f"--count must be >= 0, got {args.count}")
    if args.mocap and args.family:
        raise ConfigError("--mocap is --family mocap: give one of them")
    names = ["mocap"] if args.mocap else (args.family.split(",") if args.family else list(DEFAULT_FAMILIES))
    families = [load_family(name.strip()) for name in names]
    try:
        methods = [Method(m).value for m in args.methods.split(",")]
    except ValueError as err:
        raise ConfigError(f"--methods: {err}") from None
    set_quiet(args.quiet)
    start = time.perf_counter()
    pool_file = str(config_file("task_pool.yaml"))
    jobs = args.jobs or default_jobs()
    prestart(evaluate, jobs, args.scheduler)  # the workers' imports overlap the drawing of the random stacks
    specs = [spec for family in families for spec in family.specs(args.count, args.seed)]
    cases = list(run_all(evaluate, specs, tuple(methods), pool_file, args.cache, jobs=jobs,
                         scheduler=args.scheduler, desc="bench accuracy"))
    report = {"families": names, "sections": report_sections(cases, methods, load_pool(pool_file)),
              "elapsed_s": time.perf_counter() - start}
    print(json.dumps(report, indent=1) if args.json else format_report(report))
    return 0
