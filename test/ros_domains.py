"""ROS domain ids of the tests: each test claims one that no other test holds, in this run or in another run going
on at the same time (several worktrees, CI jobs), with a lock file per id (``conftest.ros_env``)."""

from __future__ import annotations

import fcntl
import itertools
import os
import tempfile
from pathlib import Path

# Valid ROS 2 domain ids for Fast DDS on Linux are 0-101 and 215-232 (between them the ports fall into the
# ephemeral range); tests use 10..101 and 215..232.
DOMAIN_IDS = [*range(10, 102), *range(215, 233)]
DOMAIN_LOCKS = Path(tempfile.gettempdir()) / 'ros2-test-domains'  # one lock file per id, shared by every test run
_test_counter = itertools.count()


def claim_domain_id(start: int | None = None) -> tuple[int, int]:
    """A domain id no other test (of this run or of another one running at the same time) holds: (id, fd of its
    lock). Ids are tried from the run's base (``ROS_DOMAIN_ID`` of ``make test``, else the pid) plus one per
    test (or from ``start``), so that consecutive tests of a run use different ids; each is claimed with an exclusive ``flock`` on
    its lock file, released by :func:`release_domain_id` (or by the kernel when the process dies)."""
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


def release_domain_id(fd: int) -> None:
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)
