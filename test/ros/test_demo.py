"""`make demo` (python -m task_recognition.demo): separate processes over DDS, results printed beside the
ground truth, everything stopped at the end, under a minute."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path


def _ancestors() -> set[int]:
    """This process and its ancestors (whatever started the test suite may carry the same domain id)."""
    pids, pid = set(), os.getpid()
    while pid > 1:
        pids.add(pid)
        try:
            pid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            break
    return pids


def processes_on_domain(domain: str) -> list[str]:
    """Command lines of the processes (other than this one and its ancestors) whose environment has
    ROS_DOMAIN_ID=domain."""
    found = []
    needle = f"ROS_DOMAIN_ID={domain}".encode()
    skip = _ancestors()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) in skip:
            continue
        try:
            if needle in (entry / "environ").read_bytes().split(b"\0"):
                found.append((entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace"))
        except OSError:
            continue
    return found


def test_demo_prints_both_detected_sets_beside_the_truth_and_leaves_no_process_behind(ros_env: dict) -> None:
    """The demo exits 0 within 60 s after printing the result of the simulated chain (2b, matching the
    ground truth) and of the motion-capture chain; afterwards no process of its ROS domain is left."""
    started = time.monotonic()
    result = subprocess.run([sys.executable, "-m", "task_recognition.demo"], env=ros_env, capture_output=True,
                            text=True, timeout=90)
    elapsed = time.monotonic() - started
    assert result.returncode == 0, result.stdout + result.stderr
    assert elapsed < 60.0
    lines = [line.strip() for line in result.stdout.splitlines() if line.strip().startswith("[t=")]
    assert len(lines) == 2, result.stdout
    simulated = next(line for line in lines if "] /recognizer:" in line)
    assert "truth 2b: " in simulated and simulated.endswith("✓"), simulated
    assert any("] /mocap/recognizer:" in line and "truth 2b: " in line for line in lines), result.stdout
    time.sleep(0.5)
    assert processes_on_domain(ros_env["ROS_DOMAIN_ID"]) == []
