"""The recognizer's per-kind log throttle (task_recognition.nodes.keyed_log, no ROS): a warning of one kind is
logged at most once per period, other kinds and unkeyed warnings are not held back by it, info lines never are."""

from __future__ import annotations

from task_recognition.nodes.keyed_log import KeyedLog


class _Logger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def warn(self, text: str) -> None:
        self.lines.append(("warn", text))

    def info(self, text: str) -> None:
        self.lines.append(("info", text))


def test_a_repeated_warning_kind_is_logged_once_per_period_and_nothing_else_is_held_back() -> None:
    logger = _Logger()
    log = KeyedLog(logger, period_s=60.0)
    for _ in range(3):
        log("warn", "gap", "gap")
        log("warn", "late", "late")
        log("warn", "", "refused")
        log("info", "segment", "segmented")
    assert logger.lines.count(("warn", "gap")) == 1 and logger.lines.count(("warn", "late")) == 1
    assert logger.lines.count(("warn", "refused")) == 3 and logger.lines.count(("info", "segmented")) == 3
    assert KeyedLog(logger, period_s=0.0)("warn", "gap", "again") is None and logger.lines[-1] == ("warn", "again")
