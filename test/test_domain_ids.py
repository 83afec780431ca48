"""The ROS domain ids of the tests (``ros_domains.claim_domain_id``): valid Fast DDS ids, never one that another
test holds, in this process or in another test run going on at the same time."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from ros_domains import DOMAIN_IDS, claim_domain_id, release_domain_id

HOLDER = r'''
import sys
sys.path.insert(0, sys.argv[1])
from ros_domains import claim_domain_id
domain, _ = claim_domain_id(int(sys.argv[2]))
print(domain, flush=True)
sys.stdin.read()  # hold it until the test closes stdin
'''


def test_ids_are_valid_fast_dds_ids():
    assert all(10 <= d <= 101 or 215 <= d <= 232 for d in DOMAIN_IDS) and len(set(DOMAIN_IDS)) == len(DOMAIN_IDS)


def test_an_id_held_by_another_test_run_is_never_claimed():
    start = 17
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(Path(__file__).parent), str(start)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        held = int(holder.stdout.readline())
        domain, fd = claim_domain_id(start)  # the same first choice: taken, so the next free one
        release_domain_id(fd)
        assert domain != held and domain in DOMAIN_IDS
    finally:
        holder.stdin.close()
        holder.wait(timeout=10)
