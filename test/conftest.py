"""Fixtures shared by the whole test suite.

Tests that start ROS processes pass ``env=ros_env`` to :mod:`subprocess`.  Each test gets its own
``ROS_DOMAIN_ID`` so a process left over from one test cannot talk to the next, and discovery stays on
this machine; the id is claimed with a lock file, so that test runs in parallel (several worktrees, CI jobs)
never share one.  ``make test`` exports a per-run base domain id; plain ``pytest`` works too (the base is
then derived from the pid).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Iterator

import pytest
from ros_domains import claim_domain_id, release_domain_id

REPO_ROOT = Path(__file__).resolve().parent.parent
WS_INSTALL = REPO_ROOT / 'ros2_ws' / 'install'  # colcon install space of ros2_ws (`make build`)
PACKAGES = ('task_recognition', 'sot_sim')  # in dependency order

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
def ros_env() -> Iterator[dict[str, str]]:
    """Environment for ROS subprocesses: a ROS_DOMAIN_ID that no other test holds while this one runs (claimed,
    see :mod:`ros_domains`), localhost discovery, ament overlay."""
    domain, lock = claim_domain_id()
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        AMENT_PREFIX_PATH=_ament_prefix_path(),
        PATH=os.pathsep.join([str(Path(sys.prefix) / 'bin'), env.get('PATH', '')]),
        PYTHONUNBUFFERED='1',
    )
    try:
        yield env
    finally:
        release_domain_id(lock)
