"""Fixtures shared by the whole test suite.

Tests that start ROS processes pass ``env=ros_env`` to :mod:`subprocess`.  Each test gets its own
``ROS_DOMAIN_ID`` so a process left over from one test cannot talk to the next, and discovery stays on
this machine; the id is claimed with a lock file, so that test runs in parallel (several worktrees, CI jobs)
never share one.  ``make test`` exports a per-run base domain id; plain ``pytest`` works too (the base is
then derived from the pid).
"""
from __future__ import annotations

import fcntl
import itertools
import os
import sys
import tempfile
from pathlib import Path
from typing import Iterator

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
WS_INSTALL = REPO_ROOT / 'ros2_ws' / 'install'  # colcon install space of ros2_ws (`make build`)
PACKAGES = ('task_recognition', 'sot_sim')  # in dependency order

# Valid ROS 2 domain ids for Fast DDS on Linux are 0-101 and 215-232 (between them the ports fall into the
# ephemeral range); tests use 10..101 and 215..232.
DOMAIN_IDS = [*range(10, 102), *range(215, 233)]
DOMAIN_LOCKS = Path(tempfile.gettempdir()) / 'ros2-test-domains'  # one lock file per id, shared by every test run
_test_counter = itertools.count()


def _claim_domain_id(start: int | None = None) -> tuple[int, int]:
    """A domain id no other test (of this run or of another one running at the same time) holds: (id, fd of its
    lock). Ids are tried from the run's base (``ROS_DOMAIN_ID`` of ``make test``, else the pid) plus one per
    test (or from ``start``), so that consecutive tests of a run use different ids; each is claimed with an exclusive ``flock`` on
    its lock file, released by :func:`_release_domain_id` (or by the kernel when the process dies)."""
    if start is None:
        base = os.environ.get('ROS_DOMAIN_ID', '')
        start = (int(base) if base.isdigit() else os.getpid()) + next(_test_counter)
    DOMAIN_LOCKS.mkdir(mode=0o1777, exist_ok=True)
    for k in range(len(DOMAIN_IDS)):
        domain = DOMAIN_IDS[(start + k) % len(DOMAIN_IDS)]
        fd = os.open(DOMAIN_LOCKS / f'{domain}.lock', os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return domain, fd
    msg = f'every ROS domain id of the tests is held by another test ({DOMAIN_LOCKS})'
    raise RuntimeError(msg)


def _release_domain_id(fd: int) -> None:
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)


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
    see :func:`_claim_domain_id`), localhost discovery, ament overlay."""
    domain, lock = _claim_domain_id()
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
        _release_domain_id(lock)
