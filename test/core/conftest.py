"""Fixtures of the core-library tests (no ROS needed)."""

from __future__ import annotations

from pathlib import Path

import pytest

from task_recognition.pool import TaskPool, load_pool

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"


@pytest.fixture(scope="session")
def config_dir() -> Path:
    return CONFIG_DIR


@pytest.fixture()
def pool() -> TaskPool:
    """A fresh Talos task pool (tests may change task targets)."""
    return load_pool(CONFIG_DIR / "task_pool.yaml")
