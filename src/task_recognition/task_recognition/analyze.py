"""``task-recognition analyze BAG``: offline reverse control of a rosbag2 recording (mcap or sqlite3).

Prints a table like the paper's Tables II–VI (reference tasks when the bag carries ground truth, detected
tasks, ∫‖q̇‖² dt, ∫‖P q̇‖² dt), or with ``--json`` one JSON object (:meth:`RecognitionResult.to_dict`).
``--plot DIR`` writes the motion norm after each projection (Fig. 6) and the first-iteration fit of every
candidate (Fig. 7/9) as PNG files.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .bag import BASE_POSE_TOPIC, JOINT_STATES_TOPIC, read_ground_truth
from .config import config_file
from .errors import ConfigError
from .pool import TaskPool, load_pool
from .recording import analyze_recording
from .results import AT_REST_NOTE, Method, RecognitionResult
from .reverse_control import RecognitionOptions
from .segmentation import SegmentationParams


def analyze_bag(
    bag: str | Path, pool: TaskPool, options: RecognitionOptions | None = None, topic: str = JOINT_STATES_TOPIC,
    base_topic: str | None = BASE_POSE_TOPIC, salvage: bool = False,
) -> RecognitionResult:
    """Recognise the tasks of the recording ``bag`` among ``pool``: what ``task-recognition analyze`` prints.

    The bag is streamed (memory bounded whatever its length) and cut into motions by the live segmenter
    (:mod:`task_recognition.recording`): a recording of one motion gives one result, a longer one a result per
    motion in ``segments`` with their union on top. The JointState messages are read for the robot's joints
    (split messages merged by stamp, duplicates and impossible samples dropped, see
    :mod:`task_recognition.joint_samples`); what was repaired or dropped is in the result's ``warnings``. A
    damaged bag is a :class:`~task_recognition.errors.BagError` unless ``salvage``, which analyses what is
    readable and says how much. Every failure is a one-line :class:`~task_recognition.errors.TaskRecognitionError`
    (picklable: safe to call from Dask workers).
    """
    return analyze_recording(bag, pool, options, topic, base_topic, salvage).result


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="task-recognition analyze", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="rosbag2 directory (mcap or sqlite3)")
    parser.add_argument("--topic", default=JOINT_STATES_TOPIC, help="JointState topic (default: %(default)s)")
    parser.add_argument("--base-topic", default=BASE_POSE_TOPIC, help="base PoseStamped topic; absent → left-sole support (default: %(default)s)")
    parser.add_argument("--pool", type=Path, default=None, help="task pool YAML (default: config/task_pool.yaml)")
    parser.add_argument("--method", choices=[m.value for m in Method], default=Method.ROBUST.value)
    parser.add_argument("--epsilon", type=float, default=None, help="termination threshold on ∫‖Pq̇‖² dt (default: estimated noise floor)")
    parser.add_argument("--skip-ms", type=float, default=0.0, help="ignore the first milliseconds of the motion")
    parser.add_argument("--salvage", action="store_true",
                        help="analyse what is readable of a damaged bag (and say how much) instead of refusing it")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    parser.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write Fig. 6/7-style PNG plots to DIR")
    parser.add_argument("--html", type=Path, default=None, metavar="OUT", help="write a self-contained HTML report (3D replay, tasks, figures) to OUT")
    return parser


def format_report(result: RecognitionResult, truth: dict | None) -> str:
    """The table of one motion (:func:`format_table`), or for a recording cut into motions one block per motion
    (its start and end, its table, its verdict and warnings), then the union and the recording's warnings."""
    if not result.segments:
        return format_table(result, truth)
    blocks = [f"recording: {result.duration_s:.3f} s, {len(result.segments)} motions, method {result.method.value}"]
    for k, segment in enumerate(result.segments, start=1):
        blocks.append(f"\nmotion {k}: {segment.start_s:.3f}–{segment.end_s:.3f} s\n"
                      + format_table(segment.result, None))
    union = ", ".join(result.names) or "none"
    explained = sum(s.result.explained for s in result.segments)
    blocks.append(f"\nall motions: {union}; {explained} of {len(result.segments)} explained by the pool"
                  + "".join(f"\nwarning: {line}" for line in result.warnings))
    return "\n".join(blocks)


def format_table(result: RecognitionResult, truth: dict | None) -> str:
    """The paper's Tables II–VI layout: reference | detected | ∫‖q̇‖² | ∫‖Pq̇‖²."""
    reference = [t["name"] for t in sorted(truth.get("tasks", []), key=lambda t: t.get("order", 0))] if truth else []
    detected = []
    for task in result.tasks:
        label = task.name + (" (hold)" if task.hold else f" (λ={task.gain:.3f})")
        if task.subsumes:
            label += f" ⊃ {','.join(task.subsumes)}"
        detected.append(label)
    rows = max(len(reference), len(detected), 1)
    width_ref = max([len("Reference")] + [len(r) for r in reference])
    width_det = max([len("Detected")] + [len(d) for d in detected])
    lines = [f"{'Reference':<{width_ref}}  {'Detected':<{width_det}}  {'∫‖q̇‖²dt':>10}  {'∫‖Pq̇‖²dt':>10}"]
    lines.append("-" * len(lines[0]))
    for k in range(rows):
        ref = reference[k] if k < len(reference) else ""
        det = detected[k] if k < len(detected) else ""
        norms = f"{result.motion_norm:>10.6g}  {result.final_residual:>10.3g}" if k == 0 else ""
        lines.append(f"{ref:<{width_ref}}  {det:<{width_det}}  {norms}".rstrip())
    verdict = ""
    if truth:
        same = sorted(reference) == sorted(result.names)
        verdict = f"\nset {'matches' if same else 'DIFFERS from'} the reference"
    header = (
        f"method {result.method.value}: {result.samples} samples, {result.duration_s:.3f} s, "
        f"ε = {result.epsilon:.3g}, residual after each projection: "
        + ", ".join(f"{r:.3g}" for r in result.residual_norms)
    )
    if result.at_rest:
        verdict += f"\n{AT_REST_NOTE}"
    elif not result.explained:
        verdict += f"\nmotion not explained by the pool ({result.unexplained_share:.1%} left)"
    if result.alternatives:
        verdict += "\nambiguous: as well explained by " + "; ".join("{" + ", ".join(a) + "}" for a in result.alternatives)
    notes = "".join(f"\nwarning: {line}" for line in result.warnings)
    return header + "\n" + "\n".join(lines) + verdict + notes


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    if args.epsilon is not None and not args.epsilon > 0.0:
        msg = f"--epsilon must be > 0, got {args.epsilon}"
        raise ConfigError(msg)
    if args.skip_ms < 0.0:
        msg = f"--skip-ms must be >= 0, got {args.skip_ms}"
        raise ConfigError(msg)
    pool = load_pool(args.pool if args.pool is not None else config_file("task_pool.yaml"))
    options = RecognitionOptions(Method(args.method), args.epsilon, args.skip_ms,
                                 candidate_fits=args.plot is not None or args.html is not None)  # for the figures
    analysis = analyze_recording(args.bag, pool, options, topic=args.topic, base_topic=args.base_topic,
                                 salvage=args.salvage)
    result, trajectory = analysis.result, analysis.trajectory
    truth = read_ground_truth(args.bag, salvage=args.salvage)
    if args.plot is not None:
        from .plots import write_plots

        written = write_plots(result, args.plot, pool.names)
        if not args.json:
            print(f"plots: {', '.join(str(p) for p in written)}")
    if args.html is not None:
        from .html_report import write_report

        if trajectory is None:
            msg = (f"--html: bag {args.bag} is too long for one page ({result.samples} samples analysed, at most "
                   f"{SegmentationParams().max_buffer_samples} are kept); the JSON and the table have every motion")
            raise ConfigError(msg)
        size = write_report(args.html, trajectory, result, pool, truth, title=str(args.bag))
        if not args.json:
            print(f"report: {args.html} ({size / 1e6:.2f} MB)")
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        print(format_report(result, truth))
    return 0
