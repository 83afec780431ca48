"""``task-recognition calibrate BAG``: estimate the mocap calibration of eq. (12) from a static recording.

The bag holds ``/mocap/bodies`` (``geometry_msgs/msg/PoseArray``, bodies in the order of ``config/mocap.yaml``,
NaN poses for occluded bodies) recorded while the robot stands at its reference configuration (half-sitting,
as the robot description defines it, base included: that placement defines the model world ``W``). The
estimate (:func:`task_recognition.calibration.calibrate`) is written to ``config/mocap_calibration.yaml`` (or
``--out``) and the residual of every body is printed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from .bag import open_bag
from .calibration import calibrate, save_calibration
from .config import config_file
from .errors import BagError, ConfigError
from .mocap_ik import load_tracked_bodies
from .robot import load_robot

MOCAP_TOPIC = "/mocap/bodies"
POSE_ARRAY_TYPE = "geometry_msgs/msg/PoseArray"


def read_mocap_bag(path: str | Path, n_bodies: int, topic: str = MOCAP_TOPIC) -> tuple[np.ndarray, np.ndarray]:
    """Stamps (T,) [s, relative to the first frame] and poses (T, B, 7) ``[x, y, z, qx, qy, qz, qw]`` of a mocap topic."""
    times, frames = [], []
    with open_bag(path) as reader:
        reader.require(topic, POSE_ARRAY_TYPE, "--topic")
        for k, (_, message) in enumerate(reader.messages(topic)):
            if len(message.poses) != n_bodies:
                msg = f"bag {path}: {topic} message {k} has {len(message.poses)} poses, the tracked-body list has {n_bodies}"
                raise BagError(msg)
            stamp = message.header.stamp
            times.append(int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))
            frames.append([[p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,
                            p.orientation.z, p.orientation.w] for p in message.poses])
    if not frames:
        msg = f"bag {path}: topic {topic} has no messages"
        raise BagError(msg)
    stamps = np.asarray(times, dtype=np.int64)
    return (stamps - stamps[0]) * 1e-9, np.asarray(frames, dtype=float)


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="task-recognition calibrate", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", type=Path, help="rosbag2 recording of the robot standing at its reference configuration")
    parser.add_argument("--out", type=Path, default=Path("config/mocap_calibration.yaml"),
                        help="calibration file to write (default: config/mocap_calibration.yaml)")
    parser.add_argument("--mocap-config", type=Path, default=None, help="tracked bodies (default: config/mocap.yaml)")
    parser.add_argument("--robot", type=Path, default=None, help="robot description (default: config/robot.yaml)")
    parser.add_argument("--topic", default=MOCAP_TOPIC, help=f"mocap topic (default {MOCAP_TOPIC})")
    parser.add_argument("--duration", type=float, default=None, help="use only the first seconds of the recording [s]")
    parser.add_argument("--json", action="store_true", help="print the per-body residuals as JSON")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(list(argv or []))
    robot = load_robot(args.robot or config_file("robot.yaml"))
    bodies = load_tracked_bodies(args.mocap_config or config_file("mocap.yaml"), robot)
    times_s, poses = read_mocap_bag(args.bag, len(bodies), args.topic)
    if args.duration is not None:
        if not args.duration > 0.0:
            raise ConfigError(f"calibrate: --duration must be > 0, got {args.duration}")
        poses = poses[times_s <= args.duration]
    result = calibrate(robot, robot.q_reference, bodies, poses, where=f"bag {args.bag}")
    save_calibration(result, args.out, source=str(args.bag))
    if args.json:
        print(json.dumps({"out": str(args.out), "position_residual_m": result.position_residual_m,
                          "orientation_spread_deg": result.orientation_spread_deg, "samples": result.samples}))
        return 0
    print(f"calibration of {len(bodies)} bodies from {poses.shape[0]} frames of {args.bag} written to {args.out}")
    print(f"  {'body':<20} {'residual [mm]':>13} {'spread [deg]':>12} {'frames':>7}")
    for name in bodies:
        print(f"  {name:<20} {result.position_residual_m[name] * 1e3:13.3f} "
              f"{result.orientation_spread_deg[name]:12.3f} {result.samples[name]:7d}")
    return 0
