"""``task-recognition batch BAG_OR_DIR...``: analyse many recordings on Dask, one CSV row per motion.

Every bag under the given paths (rosbag2 directories, bare ``.mcap`` / ``.db3`` files, ROS 1 ``.bag`` files) is
analysed as ``task-recognition analyze`` does (:func:`task_recognition.analyze.analyze_bag`), each in a Dask
worker: ``--jobs N`` worker processes of a local cluster (default: the CPU cores; ``--jobs 1`` runs in this
process), or the workers of an existing cluster with ``--scheduler tcp://host:8786`` (they need this package
installed and the bags at the same paths).

Output: one row per motion of a bag (one per segment when the recording holds several motions) in ``--out``
(CSV, written as the bags complete, in input order), and with ``--json`` the same rows as JSON lines on stdout.
A bag that cannot be analysed is one row with status ``error`` and its one-line error; the batch goes on.
Bags already in the output file (whatever their status) are skipped unless ``--force``. Exit status 0 when
every bag was analysed, 1 when some failed, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import ConfigError, TaskRecognitionError
from .methods import Method
from .parallel import default_jobs, prestart, run_all

if TYPE_CHECKING:
    from .results import RecognitionResult

# This module imports nothing heavy (no numpy, yaml or tqdm): main() starts the local cluster's forkserver, whose
# imports are the cluster's critical path, before its own imports (config, progress: ~0.17 CPU-s).

BAG_SUFFIXES = (".mcap", ".db3", ".bag")
# what analyse() imports, the ROS 2 Jazzy type store included (its first use imports the store modules of every
# distribution before it: 0.1 CPU-s that each worker paid on its first bag)
WORKER_MODULES = ("task_recognition.analyze", "rosbags.highlevel", "rosbags.typesys", "rosbags.typesys.stores.ros2_jazzy")
# bags of one Dask task at most (parallel.task_items): a paper-motion bag is ~0.3 CPU-s, a task's overhead ~12 ms
BAGS_PER_TASK = 8
COLUMNS = ("bag", "motion", "start_s", "end_s", "status", "tasks", "gains", "explained", "unexplained_share",
           "warnings", "error")


@dataclass(frozen=True)
class Settings:
    """What every worker needs besides the bag (picklable)."""

    pool_file: str
    method: str = Method.ROBUST.value
    topic: str = "/joint_states"
    base_topic: str | None = "/base_pose"
    salvage: bool = False


def find_bags(paths: list[Path]) -> list[Path]:
    """Every bag at or under ``paths`` (absolute, sorted per argument, each once).

    A directory with a ``metadata.yaml`` is one rosbag2 bag; a file ending in .mcap/.db3/.bag outside such a
    directory is one bare bag; other directories are searched recursively.
    """
    found: list[Path] = []
    for path in paths:
        path = Path(path).absolute()
        if not path.exists():
            msg = f"{path}: no such file or directory"
            raise ConfigError(msg)
        if path.is_file():
            if path.suffix not in BAG_SUFFIXES:
                msg = f"{path}: not a bag (expected a rosbag2 directory or a {'/'.join(BAG_SUFFIXES)} file)"
                raise ConfigError(msg)
            here = [path]
        elif (path / "metadata.yaml").is_file():
            here = [path]
        else:
            here = []
            for root, dirs, files in os.walk(path):
                if "metadata.yaml" in files:
                    here.append(Path(root))
                    dirs.clear()
                    continue
                dirs.sort()
                here += [Path(root) / f for f in sorted(files) if Path(f).suffix in BAG_SUFFIXES]
            if not here:
                msg = f"{path}: no bags found (rosbag2 directories or {'/'.join(BAG_SUFFIXES)} files)"
                raise ConfigError(msg)
        found += [p for p in sorted(here) if p not in found]
    return found


def bag_bytes(bag: str) -> int:
    """Size of a bag on disk (all the files of a rosbag2 directory): the batch's estimate of its analysis time."""
    path = Path(bag)
    try:
        if path.is_dir():
            return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
        return path.stat().st_size
    except OSError:  # gone or unreadable: its analysis will say so, quickly
        return 0


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__


def error_row(bag: str, message: str) -> dict[str, Any]:
    return {"bag": bag, "motion": None, "start_s": None, "end_s": None, "status": "error", "tasks": [], "gains": {},
            "explained": None, "unexplained_share": None, "warnings": [], "error": message}


def motion_rows(bag: str, result: RecognitionResult) -> list[dict[str, Any]]:
    """One row per motion of ``result``: its segments if it has some, else the whole recording."""
    parts = [(s.start_s, s.end_s, s.result) for s in result.segments] or [(0.0, result.duration_s, result)]
    rows = []
    for k, (start_s, end_s, part) in enumerate(parts):
        warnings = list(part.warnings) if part is result else [*result.warnings, *part.warnings]
        rows.append({
            "bag": bag, "motion": k, "start_s": round(float(start_s), 6), "end_s": round(float(end_s), 6),
            "status": "ok", "tasks": part.names,
            "gains": {t.name: (None if t.gain is None else round(float(t.gain), 6)) for t in part.tasks},
            "explained": bool(part.explained), "unexplained_share": round(float(part.unexplained_share), 6),
            "warnings": warnings, "error": "",
        })
    return rows


def analyse(bag: str, settings: Settings) -> list[dict[str, Any]]:
    """The rows of one bag (runs in a worker); any failure is the bag's one error row."""
    from .analyze import analyze_bag
    from .pool import load_pool
    from .reverse_control import RecognitionOptions

    try:
        pool = load_pool(settings.pool_file)
        result = analyze_bag(bag, pool, RecognitionOptions(Method(settings.method)), settings.topic, settings.base_topic,
                             salvage=settings.salvage)
    except TaskRecognitionError as err:
        return [error_row(bag, _one_line(err))]
    except Exception as err:  # a bug or a library failure on strange input: still one row, the batch goes on
        return [error_row(bag, f"internal error: {type(err).__name__}: {_one_line(err)}")]
    return motion_rows(bag, result)


def to_csv(row: dict[str, Any]) -> dict[str, str]:
    """A row as CSV cells: tasks ``a;b``, gains ``a=1.5;b=hold``, warnings joined by `` | ``."""
    cells = {}
    for key in COLUMNS:
        value = row[key]
        if key == "tasks":
            value = ";".join(value)
        elif key == "gains":
            value = ";".join(f"{k}={'hold' if g is None else g}" for k, g in value.items())
        elif key == "warnings":
            value = " | ".join(value)
        cells[key] = "" if value is None else str(value)
    return cells


def read_output(path: Path) -> list[dict[str, str]]:
    """The rows of an existing output file (none if it does not exist)."""
    if not path.exists():
        return []
    try:
        with path.open(newline="") as stream:
            reader = csv.DictReader(stream)
            if reader.fieldnames is None:
                return []
            if tuple(reader.fieldnames) != COLUMNS:
                msg = f"{path}: not a batch output (columns {', '.join(reader.fieldnames)}; expected {', '.join(COLUMNS)})"
                raise ConfigError(msg)
            return list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        msg = f"{path}: cannot read ({_one_line(err)})"
        raise ConfigError(msg) from err


def open_output(path: Path, previous: list[dict[str, str]], redo: set[str]):
    """``path`` open for appending rows, after the rows of ``previous`` whose bags are not in ``redo``: the file
    is (re)written when it is new or loses rows (``--force``)."""
    keep = [row for row in previous if row["bag"] not in redo]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if len(keep) != len(previous) or not previous:
            with path.open("w", newline="") as stream:
                writer = csv.DictWriter(stream, COLUMNS)
                writer.writeheader()
                writer.writerows(keep)
        return path.open("a", newline="")
    except OSError as err:
        msg = f"{path}: cannot write ({err.strerror or err})"
        raise ConfigError(msg) from err


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="task-recognition batch", description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", type=Path, metavar="BAG_OR_DIR",
                        help="bags (rosbag2 directories, .mcap/.db3/.bag files) or directories to search")
    parser.add_argument("--jobs", type=int, default=None, help="Dask worker processes (default: the CPU cores; 1: in this process)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on an existing Dask cluster (e.g. tcp://host:8786)")
    parser.add_argument("--out", type=Path, default=Path("results.csv"), help="CSV output, appended to (default: %(default)s)")
    parser.add_argument("--json", action="store_true", help="also print every row as one JSON line on stdout")
    parser.add_argument("--force", action="store_true", help="re-analyse bags already in the output (their rows are replaced)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--pool", type=Path, default=None, help="task pool YAML (default: config/task_pool.yaml)")
    parser.add_argument("--method", choices=[m.value for m in Method], default=Method.ROBUST.value)
    parser.add_argument("--topic", default="/joint_states", help="JointState topic (default: %(default)s)")
    parser.add_argument("--base-topic", default="/base_pose", help="base PoseStamped topic (default: %(default)s)")
    parser.add_argument("--salvage", action="store_true", help="analyse what is readable of damaged bags (as analyze --salvage)")
    return parser


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    jobs = args.jobs or default_jobs()
    bags = [str(p) for p in find_bags(args.paths)]
    previous = read_output(args.out)
    done = {row["bag"] for row in previous}
    todo = bags if args.force else [b for b in bags if b not in done]
    if args.pool is not None and not args.pool.is_file():
        msg = f"--pool {args.pool.absolute()}: no such file"
        raise ConfigError(msg)
    stream = open_output(args.out, previous, set(todo))
    # after the checks that can stop the command (but the default pool's, an installation fault): a forkserver
    # started for nothing would go on importing for seconds after this process has exited
    if todo:
        prestart(analyse, jobs, args.scheduler, WORKER_MODULES)
    from .config import config_file
    from .progress import set_quiet

    set_quiet(args.quiet)
    pool_file = (args.pool if args.pool is not None else config_file("task_pool.yaml")).absolute()
    if not pool_file.is_file():
        stream.close()
        msg = f"--pool {pool_file}: no such file"
        raise ConfigError(msg)
    settings = Settings(str(pool_file), args.method, args.topic, args.base_topic or None, args.salvage)
    motions = failed = 0
    with stream:
        writer = csv.DictWriter(stream, COLUMNS)
        on_error = lambda bag, err: [error_row(bag, f"analysis failed: {type(err).__name__}: {_one_line(err)}")]  # noqa: E731
        for rows in run_all(analyse, todo, settings, jobs=jobs, scheduler=args.scheduler,
                            desc="batch", unit="bag", on_error=on_error, preload=WORKER_MODULES, cost=bag_bytes,
                            per_task=BAGS_PER_TASK):
            for row in rows:
                writer.writerow(to_csv(row))
                if args.json:
                    print(json.dumps(row), flush=True)
            stream.flush()
            failed += rows[0]["status"] == "error"
            motions += sum(row["status"] == "ok" for row in rows)
    summary = (f"{len(todo)} bags analysed ({len(bags) - len(todo)} skipped: already in {args.out}), "
               f"{motions} motions, {failed} failed -> {args.out}")
    print(summary, file=sys.stderr if args.json else sys.stdout)
    return 1 if failed else 0
