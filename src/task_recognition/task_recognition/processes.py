"""Node processes for the demo, the live benchmarks and the ROS tests: each in its own process group, so that
stopping one stops everything it started, and nothing outlives the run.

:class:`NodeProcess` starts ``python -m module ... --ros-args ...`` (or any command) in a new session with its
output in a log file, and stops it with SIGINT (clean shutdown), then SIGTERM, then SIGKILL, each to the whole
process group. :func:`ros_environment` is the environment of such a run: localhost-only discovery and a ROS
domain of its own.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

DOMAIN_RANGE = (10, 101)  # valid Fast DDS domain ids on Linux include 0-101; tests and demos use 10..101


def ros_environment(domain: str | int | None = None) -> dict[str, str]:
    """The caller's environment with localhost discovery and a domain id (``domain``, else the caller's
    ROS_DOMAIN_ID if set, else one derived from the pid)."""
    env = dict(os.environ)
    chosen = str(domain) if domain is not None else env.get("ROS_DOMAIN_ID", "")
    if not chosen.isdigit():
        low, high = DOMAIN_RANGE
        chosen = str(low + os.getpid() % (high - low + 1))
    env.update(ROS_DOMAIN_ID=chosen, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    return env


def node_command(module: str, *ros_args: str, args: tuple[str, ...] | list[str] = ()) -> list[str]:
    """``python -m module args --ros-args ros_args`` with this interpreter."""
    command = [sys.executable, "-m", module, *args]
    return command + (["--ros-args", *ros_args] if ros_args else [])


@dataclass
class NodeProcess:
    """A started node: its command, its log file and its process (own session = own process group)."""

    name: str
    argv: list[str]
    log_path: Path
    popen: subprocess.Popen | None = None
    log: IO | None = field(default=None, repr=False)

    def start(self, env: dict[str, str], stdout: int | IO | None = None) -> "NodeProcess":
        """Start it; stderr (and stdout unless given, e.g. ``subprocess.PIPE``) go to the log file."""
        self.log = open(self.log_path, "w", encoding="utf-8")  # noqa: SIM115 - closed in stop()
        self.popen = subprocess.Popen(self.argv, env=env, stdout=stdout if stdout is not None else self.log,
                                      stderr=self.log if stdout is not None else subprocess.STDOUT, text=True,
                                      start_new_session=True)
        return self

    @property
    def pid(self) -> int:
        return -1 if self.popen is None else self.popen.pid

    def poll(self) -> int | None:
        return None if self.popen is None else self.popen.poll()

    @property
    def returncode(self) -> int | None:
        return None if self.popen is None else self.popen.returncode

    def running(self) -> bool:
        return self.popen is not None and self.popen.poll() is None

    def stop(self) -> int | None:
        """SIGINT (clean shutdown), then SIGTERM, then SIGKILL, each to the whole process group; the exit code."""
        if self.popen is not None and self.popen.poll() is None:
            for sig, wait_s in ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
                try:
                    os.killpg(self.popen.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    self.popen.wait(timeout=wait_s)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if self.popen is not None:
            try:  # children that outlived their leader (there should be none)
                os.killpg(self.popen.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        if self.log is not None:
            self.log.close()
        return self.returncode

    def text(self) -> str:
        try:
            return self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""

    def tail(self, lines: int = 8) -> str:
        return "\n".join(f"    {line}" for line in self.text().splitlines()[-lines:])
