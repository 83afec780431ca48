"""Shared target handling of tasks whose feature lives in a vector space (CoM, hand position)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..config import as_vector


class VectorTargetMixin:
    """Targets are plain vectors; ``⊕`` is addition."""

    dim: int
    name: str
    target: np.ndarray

    def set_target(self, target: Any) -> None:
        self.target = np.array(target, dtype=float).reshape(self.dim)

    def get_target(self) -> np.ndarray:
        return self.target.copy()

    def retract(self, value: Any, delta: np.ndarray) -> np.ndarray:
        return np.asarray(value, dtype=float) + np.asarray(delta, dtype=float)

    def _offset_translation(self, value: Any, offset: dict[str, Any]) -> np.ndarray:
        """``value + offset['translation']`` (world frame) [m]."""
        shift = as_vector(offset.get("translation", [0.0] * self.dim), self.dim, f"task {self.name} offset.translation")
        return np.asarray(value, dtype=float) + shift

    @staticmethod
    def target_to_list(target: Any) -> list[float]:
        return [float(x) for x in np.asarray(target).reshape(-1)]

    @staticmethod
    def target_from_list(values: list[float]) -> np.ndarray:
        return np.asarray(values, dtype=float)
