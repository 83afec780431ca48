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


class PlacementTargetMixin:
    """Targets are placements (pin.SE3); ``⊕`` is right composition with ``exp6`` (local frame)."""

    name: str
    target: pin.SE3

    def set_target(self, target: Any) -> None:
        self.target = pin.SE3(target)

    def get_target(self) -> pin.SE3:
        return pin.SE3(self.target)

    def retract(self, value: Any, delta: np.ndarray) -> pin.SE3:
        return pin.SE3(value) * pin.exp6(np.asarray(delta, dtype=float))

    def offset_target(self, value: Any, offset: dict[str, Any]) -> pin.SE3:
        return offset_placement(pin.SE3(value), offset, f"task {self.name}")

    target_to_list = staticmethod(placement_to_list)
    target_from_list = staticmethod(placement_from_list)
