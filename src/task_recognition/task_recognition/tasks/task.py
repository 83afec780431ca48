"""The task interface shared by the stack-of-tasks simulator, the recognizer and the mocap IK.

A task is a differentiable error ``e(q) = s(q) ⊖ s*`` between a feature ``s`` of the robot configuration and
its target ``s*``, with Jacobian ``J = ∂e/∂q`` (k × nv), the velocity-level map ``ė = J q̇``. The reference
behaviour used by the stack of tasks is the exponential decrease of eq. (1), ``ė* = -λ e``.

Targets are task-specific (a point, a placement, a rotation); every task can take its current value as
target (:meth:`Task.hold`), which is how a *hold* task and a *relative* target are built.
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np

from ..configuration import Configuration


class Task(abc.ABC):
    """A task function of dimension ``dim``.

    Attributes:
        name: name of the task in the pool (part of the interface: ``com``, ``right_grab``, ...).
        dim: dimension k of the task space.
    """

    dim: int = 0
    kind: str = ""

    def __init__(self, name: str) -> None:
        self.name = name

    @abc.abstractmethod
    def compute_error(self, conf: Configuration) -> np.ndarray:
        """Task error e(q) (k,), in the task's units ([m] for positions, [rad] for rotations)."""

    @abc.abstractmethod
    def compute_jacobian(self, conf: Configuration) -> np.ndarray:
        """Task Jacobian ∂e/∂q (k, nv), such that ė = J q̇ with q̇ in the model's tangent space."""

    @abc.abstractmethod
    def current_value(self, conf: Configuration) -> Any:
        """The feature value s(q) in the same representation as the target."""

    @abc.abstractmethod
    def set_target(self, target: Any) -> None:
        """Set the target s* (representation as returned by :meth:`current_value`)."""

    @abc.abstractmethod
    def get_target(self) -> Any:
        """The current target s*."""

    @abc.abstractmethod
    def offset_target(self, value: Any, offset: dict[str, Any]) -> Any:
        """A target displaced from ``value`` by a scenario offset (see each task for its keys)."""

    @abc.abstractmethod
    def retract(self, value: Any, delta: np.ndarray) -> Any:
        """``value ⊕ delta``: the feature value whose error w.r.t. target ``value`` is ``delta`` (k,)."""

    @staticmethod
    @abc.abstractmethod
    def target_to_list(target: Any) -> list[float]:
        """A flat, JSON-friendly list for a target (positions [m], then quaternion x, y, z, w)."""

    @staticmethod
    @abc.abstractmethod
    def target_from_list(values: list[float]) -> Any:
        """Inverse of :meth:`target_to_list`."""

    def hold(self, conf: Configuration) -> None:
        """Take the current feature value as target, so that e(q) = 0 at ``conf``."""
        self.set_target(self.current_value(conf))

    @property
    def subsumed_kinds(self) -> tuple[str, ...]:
        """Kinds of task on the same frame whose error is a function of this task's (e.g. position ⊂ placement)."""
        return ()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"
