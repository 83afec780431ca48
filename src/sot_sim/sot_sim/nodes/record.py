"""``ros2 run sot_sim record``: write simulated scenarios to bags with the live node's topics.

Needs no ROS graph: the motions are simulated by the core and written with rosbags
(see :mod:`sot_sim.record_all`). ``--out`` defaults to ``bags/paper`` of the working directory.
"""

from __future__ import annotations

import sys
from pathlib import Path

from sot_sim.record_all import main as record_main


def main(argv: list[str] | None = None) -> int:
    return record_main(sys.argv[1:] if argv is None else argv, prog="record", default_out=Path("bags/paper"))


if __name__ == "__main__":
    sys.exit(main())
