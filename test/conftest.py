"""Fixtures shared by the whole test suite.

Tests that start ROS processes pass ``env=ros_env`` to :mod:`subprocess`.  Each test gets its own
``ROS_DOMAIN_ID`` so a process left over from one test cannot talk to the next, and discovery stays on
this machine.  ``make test`` exports a per-run base domain id; plain ``pytest`` works too (the base is
then derived from the pid).
"""
from __future__ import annotations

import itertools
import os
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
WS_INSTALL = REPO_ROOT / 'ros2_ws' / 'install'  # colcon install space of ros2_ws (`make build`)
PACKAGES = ('task_recognition', 'sot_sim')  # in dependency order

# Valid ROS 2 domain ids for Fast DDS on Linux are 0-101 and 215-232; tests use 10..101.
_DOMAIN_MIN, _DOMAIN_MAX = 10, 101
_test_counter = itertools.count()


def _next_domain_id() -> int:
    """Return the run's base domain id plus one per test, wrapped into [_DOMAIN_MIN, _DOMAIN_MAX]."""
    base = os.environ.get('ROS_DOMAIN_ID', '')
    base_id = int(base) if base.isdigit() else os.getpid()
    span = _DOMAIN_MAX - _DOMAIN_MIN + 1
    return _DOMAIN_MIN + (base_id - _DOMAIN_MIN + next(_test_counter)) % span


def _ament_prefix_path() -> str:
    """Colcon install prefixes first (as ``install/setup.bash`` orders them), then the caller's, then the venv."""
    prefixes = [str(WS_INSTALL / pkg) for pkg in reversed(PACKAGES)]
    prefixes += [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)  # the venv holding the pip-installed ROS 2 packages
    return os.pathsep.join(dict.fromkeys(prefixes))  # de-duplicated, order kept


@pytest.fixture(scope='session')
def repo_root() -> Path:
    """Root of the repository (the directory holding the Makefile)."""
    return REPO_ROOT


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for ROS subprocesses: unique ROS_DOMAIN_ID per test, localhost discovery, ament overlay."""
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(_next_domain_id()),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        AMENT_PREFIX_PATH=_ament_prefix_path(),
        PATH=os.pathsep.join([str(Path(sys.prefix) / 'bin'), env.get('PATH', '')]),
        PYTHONUNBUFFERED='1',
    )
    return env
