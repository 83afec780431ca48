"""``task-recognition`` command line: one entry point, one module per sub-command.

Each sub-command module exposes ``main(argv: list[str]) -> int``. Errors of the project's own tree are
printed as one line (``task-recognition: error: ...``) with exit code 2; nothing else is caught here.
"""

from __future__ import annotations

import importlib
import sys

from .errors import TaskRecognitionError

COMMANDS: dict[str, tuple[str, str]] = {
    "analyze": ("task_recognition.analyze", "recognise the active tasks in a rosbag2 recording"),
    "batch": ("task_recognition.batch", "analyse many recordings on Dask, one CSV row per motion"),
    "bench": ("task_recognition.bench", "benchmarks: accuracy, speed, ik, batch"),
    "calibrate": ("task_recognition.calibration_cli", "estimate the mocap calibration of eq. 12 from a bag"),
    "watch": ("task_recognition.nodes.watch", "print detected task sets as they arrive on the ROS graph"),
}


def usage() -> str:
    lines = ["usage: task-recognition COMMAND [options]", "", "commands:"]
    lines += [f"  {name:<10} {summary}" for name, (_, summary) in COMMANDS.items()]
    lines += ["", "task-recognition COMMAND --help shows the options of a command."]
    return "\n".join(lines)


def run(command: str, argv: list[str]) -> int:
    """Run sub-command ``command`` with ``argv``; project errors become one line on stderr, exit code 2."""
    module = importlib.import_module(COMMANDS[command][0])
    try:
        return int(module.main(argv) or 0)
    except TaskRecognitionError as err:
        print(f"task-recognition {command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0
    if argv[0] not in COMMANDS:
        print(f"task-recognition: error: unknown command {argv[0]!r}\n\n{usage()}", file=sys.stderr)
        return 2
    return run(argv[0], argv[1:])


def analyze_main() -> int:
    """``ros2 run task_recognition analyze BAG ...``: same as ``task-recognition analyze``."""
    return run("analyze", sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())
