"""The task-selection methods (:class:`Method`), in a module of their own that imports nothing heavy: a command
names them in its options before it imports numpy (``batch`` starts its worker processes' imports first)."""

from __future__ import annotations

from enum import Enum


class Method(str, Enum):
    """Task-selection methods: Alg. 1 as published, or this project's robust variant."""

    PAPER = "paper"
    ROBUST = "robust"
