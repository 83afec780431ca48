"""A node's log lines throttled per kind (a key), not per call site as rclpy's ``throttle_duration_sec`` is: the
recognizer logs every notice of its stream session from one place, and each kind of warning is limited on its own."""

from __future__ import annotations

import time


class KeyedLog:
    """``log(level, key, text)``: ``info`` always; ``warn`` at most once per ``period_s`` per non-empty ``key``."""

    def __init__(self, logger, period_s: float) -> None:
        self.logger = logger
        self.period_s = period_s
        self._last: dict[str, float] = {}  # key -> monotonic time of its last line

    def __call__(self, level: str, key: str, text: str) -> None:
        now = time.monotonic()
        if key and level == "warn" and now - self._last.get(key, -self.period_s) < self.period_s:
            return
        self._last[key] = now
        if level == "warn":  # rclpy wants one severity per call site
            self.logger.warn(text)
        else:
            self.logger.info(text)
