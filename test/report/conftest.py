"""Fixtures of the report tests: the task pool and one report page, generated once per run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from task_recognition.pool import TaskPool, load_pool

REPO = Path(__file__).resolve().parents[2]
REPORT_BAG = REPO / "bags" / "paper" / "motion_3b"  # 3 s: screw (frame), gaze (ray), CoM (sphere), two feet


@pytest.fixture(scope="session")
def pool() -> TaskPool:
    return load_pool(REPO / "config" / "task_pool.yaml")


@pytest.fixture(scope="session")
def report_bag() -> Path:
    return REPORT_BAG


@pytest.fixture(scope="session")
def report_page(tmp_path_factory) -> tuple[Path, dict]:
    """``task-recognition analyze BAG --html OUT --json`` of a 3 s paper motion, run as a user runs it:
    the page and the JSON result."""
    out = tmp_path_factory.mktemp("report") / "motion_3b.html"
    done = subprocess.run(
        [sys.executable, "-m", "task_recognition.cli", "analyze", str(REPORT_BAG), "--html", str(out), "--json"],
        capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return out, json.loads(done.stdout)
