"""Shared target handling of tasks whose feature is a placement (SE(3)) or a rotation (SO(3))."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ..config import as_vector


def placement_to_list(placement: pin.SE3) -> list[float]:
    """``[x, y, z, qx, qy, qz, qw]`` of a placement ([m], unit quaternion)."""
    return [float(x) for x in pin.SE3ToXYZQUAT(placement)]


def placement_from_list(values: list[float]) -> pin.SE3:
    return pin.XYZQUATToSE3(np.asarray(values, dtype=float))


def offset_placement(placement: pin.SE3, offset: dict[str, Any], where: str) -> pin.SE3:
    """Displace a placement by a world-frame ``translation`` [m] and a world-frame ``rpy`` rotation [rad]."""
    shift = as_vector(offset.get("translation", [0.0, 0.0, 0.0]), 3, f"{where} offset.translation")
    rpy = as_vector(offset.get("rpy", [0.0, 0.0, 0.0]), 3, f"{where} offset.rpy")
    rotation = pin.rpy.rpyToMatrix(*rpy)
    return pin.SE3(rotation @ placement.rotation, placement.translation + shift)
