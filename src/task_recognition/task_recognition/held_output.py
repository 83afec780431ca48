"""What a relay node produced while its output had no subscriber, held in order for the first one to match.

A volatile DDS publisher delivers only to the subscriptions it has *matched*, and a subscription can be on the
graph (``count_subscribers`` of another process lists it) more than a second before a given publisher has
matched it (measured on 25 Dec: ``mocap_ik``'s ``joint_states`` matched the recognizer up to 1.4 s after the
test saw the recognizer's subscription, with a CPU hog). A relay that publishes meanwhile (``mocap_ik``,
``mocap_sim`` following a robot) loses the start of the stream, and a recognizer downstream then sees a robot
already moving and rightly refuses the motion ("its start was missed").

:class:`HeldOutput` keeps, while nothing is matched, the newest ``capacity`` items (whatever the node
publishes together, e.g. a joint state and its base pose) and hands them all on, oldest first, once the output
is matched; beyond ``capacity`` the oldest are dropped and counted. Its notes (one when an unmatched stretch
starts dropping, one when held items are sent) are for the node's log. No ROS here: the node passes whether its
publisher is matched.
"""

from __future__ import annotations

from collections import deque
from typing import Any


class HeldOutput:
    """Items produced while the output is unmatched, kept (newest ``capacity``) until it is matched."""

    def __init__(self, capacity: int, what: str = "output") -> None:
        if capacity < 0:
            raise ValueError(f"capacity must be >= 0, got {capacity}")
        self.capacity = int(capacity)
        self.what = what
        self._held: deque[Any] = deque()
        self.dropped = 0  # items dropped in all (no subscriber, held ones beyond capacity)
        self.sent_held = 0  # items that were held, then sent
        self._episode_dropped = 0  # dropped in the current unmatched stretch
        self._notes: list[tuple[str, str]] = []

    @property
    def held(self) -> int:
        return len(self._held)

    def offer(self, item: Any, matched: bool) -> list[Any]:
        """``item`` was produced now: the items to publish now, in order (held ones first), or none if the output
        is not ``matched`` (then ``item`` is held, the oldest held one dropped when full)."""
        if matched:
            return [*self.release(True), item]
        self._held.append(item)
        if len(self._held) > self.capacity:
            self._held.popleft()
            self._drop()
        return []

    def release(self, matched: bool) -> list[Any]:
        """The held items to publish now (all, oldest first) if the output is ``matched``; else none."""
        if not matched or not (self._held or self._episode_dropped):
            return []
        items = list(self._held)
        self._held.clear()
        self.sent_held += len(items)
        lost = f"; {self._episode_dropped} older one(s) were dropped" if self._episode_dropped else ""
        self._notes.append(("info", f"{self.what} matched a subscriber: {len(items)} held item(s) sent, oldest "
                                    f"first{lost}"))
        self._episode_dropped = 0
        return items

    def _drop(self) -> None:
        self.dropped += 1
        self._episode_dropped += 1
        if self._episode_dropped == 1:
            kept = f"holding the newest {self.capacity}" if self.capacity else "nothing held (capacity 0)"
            self._notes.append(("warn", f"{self.what} has no matched subscriber: items dropped, {kept}"))

    def take_notes(self) -> list[tuple[str, str]]:
        """(level, line) for the log since the last call: ``warn`` when an unmatched stretch starts dropping,
        ``info`` when held items are sent."""
        notes, self._notes = self._notes, []
        return notes
