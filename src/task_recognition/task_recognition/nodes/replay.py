"""``replay`` node: plays a rosbag2 bag (mcap or sqlite3) onto the live ROS graph, through rosbags.

Every message goes out on its recorded topic with its recorded type, as the recorded CDR bytes
(``Publisher.publish(bytes)``: exact, no conversion), at the recorded pace divided by ``rate``. Before the
first message the node waits until the topics it waits for (default: the bag's ``sensor_msgs/JointState``
topics, ``ground_truth`` ones excepted) have ``wait_subscribers`` subscriptions of node ``wait_node`` (default
``recognizer``; a ``ros2 topic hz`` or any other node does not start the replay), so nothing is lost to
discovery; after the last one it waits for every reliable subscriber to acknowledge, then exits.

The bag's metadata is checked before playing (its message counts, its time range) and after: a bag that holds
fewer messages than its metadata says (damaged) is played as far as it can be read, then the node says which
topics lost how many messages and exits with code 1. Message types are resolved only among the message packages
the ROS installation declares (ament index ``rosidl_interfaces``): no module named by the data is imported.

Topics named ``ground_truth`` are published reliable + transient_local (late subscribers get them); the other
streams reliable with a deep history (:data:`~task_recognition.nodes.qos.STREAM_QOS`). With a start offset,
each latched topic still gets its last message from before the offset.

Options on the command line override the parameters of ``config/replay.yaml``; ``--ros-args -r`` remapping
works as for any node, and ``--remap FROM:=TO`` does the same for bag topics.
"""

from __future__ import annotations

import argparse
import importlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from ..bag import open_bag
from ..errors import BagError, ConfigError
from .parameters import ParamSpec, declare_parameters, help_text
from .qos import LATCHED_QOS, STREAM_QOS
from .runner import run_node

NODE_NAME = "replay"
SUMMARY = "Plays a rosbag2 bag (mcap or sqlite3) onto the ROS graph with its original topics, types and timing."
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
READY_GRACE_S = 0.2  # [s] subscriptions must stay matched this long (late endpoints of the same nodes)

SPECS = [
    ParamSpec("rate", float, "playback speed factor (2 = twice as fast)", low=0.01, high=1000.0),
    ParamSpec("start_offset_s", float, "start this far into the bag [s]", low=0.0, high=1e6),
    ParamSpec("loop", bool, "play the bag over and over"),
    ParamSpec("topics", list, "bag topics to play (empty: all)"),
    ParamSpec("remap", list, "topic renames FROM:=TO (bag topic → published topic)"),
    ParamSpec("wait_for", list, "published topics that must have subscribers before the first message "
              "(empty: the JointState topics, or all if there are none)"),
    ParamSpec("wait_subscribers", int, "subscriptions each waited-for topic needs (0: do not wait)", low=0, high=1000),
    ParamSpec("wait_node", str, "only subscriptions of this node count (any namespace; empty: any node)"),
    ParamSpec("wait_timeout_s", float, "play anyway after waiting this long for subscribers [s] (0: forever)",
              low=0.0, high=3600.0),
]


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=NODE_NAME, description=SUMMARY, add_help=False)
    parser.add_argument("bag", help="bag directory (or .mcap file)")
    parser.add_argument("--rate", type=float, help="playback speed factor")
    parser.add_argument("--start-offset", type=float, dest="start_offset_s", metavar="S", help="start S s into the bag")
    parser.add_argument("--loop", action="store_true", default=None, help="play over and over")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these bag topics")
    parser.add_argument("--remap", nargs="+", metavar="FROM:=TO", help="publish bag topic FROM as TO")
    parser.add_argument("--wait-for", nargs="+", dest="wait_for", metavar="TOPIC",
                        help="published topics that need subscribers before playing")
    parser.add_argument("--wait-subscribers", type=int, dest="wait_subscribers", metavar="N",
                        help="subscriptions each waited-for topic needs (0: do not wait)")
    parser.add_argument("--wait-node", dest="wait_node", metavar="NAME",
                        help="only subscriptions of node NAME count ('' : any node)")
    parser.add_argument("--wait-timeout", type=float, dest="wait_timeout_s", metavar="S",
                        help="play anyway after S s of waiting (0: forever)")
    return parser


def _absolute(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def parse_remaps(items: list[str]) -> dict[str, str]:
    """``["/a:=/b", ...]`` → ``{"/a": "/b"}``; a malformed item is a one-line :class:`ConfigError`."""
    remaps: dict[str, str] = {}
    for item in items:
        source, sep, target = item.partition(":=")
        if not sep or not source.strip() or not target.strip():
            msg = f"replay: remap {item!r} is not FROM:=TO"
            raise ConfigError(msg)
        remaps[_absolute(source.strip())] = _absolute(target.strip())
    return remaps


def message_class(msgtype: str) -> Any:
    """The rclpy class of ``pkg/msg/Name``, or None if no installed message package declares that type.

    The type is looked up in the ament index (resource ``rosidl_interfaces``: the interface files each message
    package installs) before anything is imported, so a type name found in a bag never imports an arbitrary
    module (``this/msg/Foo`` would import ``this``)."""
    from ament_index_python.packages import PackageNotFoundError
    from ament_index_python.resources import get_resource

    package, sep, name = msgtype.partition("/msg/")
    if not sep or not package.isidentifier() or not name.isidentifier():
        return None
    try:
        content, _ = get_resource("rosidl_interfaces", package)
    except (LookupError, PackageNotFoundError, ValueError, OSError):
        return None
    if not ({f"msg/{name}.msg", f"msg/{name}.idl"} & set(content.split())):
        return None
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError):
        return None


@dataclass
class PlayedTopic:
    bag_topic: str
    topic: str  # published name
    msgtype: str
    latched: bool
    publisher: Any = None


class ReplayNode(Node):
    """Publishes the messages of one bag (see the module docstring)."""

    def __init__(self, args: list[str]) -> None:
        super().__init__(NODE_NAME)
        self.done = False
        self.exit_code = 0
        self.values = values = self._options(args)
        remaps = parse_remaps(values["remap"])
        with open_bag(self.bag_path) as reader:  # validate the bag and list its topics now (one-line errors)
            infos = reader.topics()
            self.bag_start_ns, self.bag_end_ns = reader.time_range_ns()
        available = {info.name: info for info in infos}
        if sum(info.count for info in infos) == 0:
            msg = f"bag {self.bag_path}: holds no message (topics: {', '.join(sorted(available)) or 'none'})"
            raise BagError(msg)
        duration_s = (self.bag_end_ns - self.bag_start_ns) * 1e-9
        if values["start_offset_s"] > duration_s:
            msg = (f"replay: --start-offset {values['start_offset_s']:g} s is past the end of bag {self.bag_path} "
                   f"({duration_s:.3f} s long)")
            raise ConfigError(msg)
        selected = [_absolute(t) for t in values["topics"]] or sorted(available)
        missing = [t for t in selected if t not in available]
        if missing:
            msg = f"bag {self.bag_path}: no topic {', '.join(missing)} (topics: {', '.join(sorted(available))})"
            raise BagError(msg)
        self.played = self._create_played(selected, available, remaps)
        self.wait_for = self._waited_topics([_absolute(t) for t in values["wait_for"]])
        self.expected = {p.bag_topic: available[p.bag_topic].count for p in self.played.values()}
        waiting = f", waiting for node {values['wait_node']!r} on " if values["wait_node"] else ", waiting for "
        self.get_logger().info(
            f"bag {self.bag_path}: {duration_s:.2f} s, playing "
            + ", ".join(f"{p.bag_topic}" + (f" as {p.publisher.topic_name}" if p.publisher.topic_name != p.bag_topic
                                            else "") for p in self.played.values())
            + f" at rate {values['rate']:g}" + waiting + ", ".join(p.publisher.topic_name for p in self.wait_for))
        self._wait_started = time.monotonic()
        self._ready_since: float | None = None
        self._timer = self.create_timer(0.05, self._tick)

    def _options(self, args: list[str]) -> dict[str, Any]:
        """The parameters, overridden by the command-line options, checked; sets :attr:`bag_path`."""
        values = declare_parameters(self, SPECS, config_name=NODE_NAME)
        options = make_parser().parse_args(args)
        for key in ("rate", "start_offset_s", "loop", "topics", "remap", "wait_for", "wait_subscribers",
                    "wait_node", "wait_timeout_s"):
            if getattr(options, key, None) is not None:
                values[key] = getattr(options, key)
        for spec in SPECS:
            reason = spec.check(values[spec.name])
            if reason:
                raise ConfigError(f"replay: {reason}")
        self.bag_path = Path(options.bag)
        return values

    def _create_played(self, selected: list[str], available: dict[str, Any],
                    remaps: dict[str, str]) -> dict[str, PlayedTopic]:
        """A publisher per selected bag topic whose type is installed (ground truth latched)."""
        played_topics: dict[str, PlayedTopic] = {}
        for bag_topic in selected:
            info = available[bag_topic]
            cls = message_class(info.msgtype)
            if cls is None:
                self.get_logger().warn(f"{bag_topic}: message type {info.msgtype} is not installed: not played")
                continue
            topic = remaps.get(bag_topic, bag_topic)
            latched = bag_topic.rstrip("/").split("/")[-1] == "ground_truth"
            played = PlayedTopic(bag_topic, topic, info.msgtype, latched)
            played.publisher = self.create_publisher(cls, topic, LATCHED_QOS if latched else STREAM_QOS)
            played_topics[bag_topic] = played
        if not played_topics:
            msg = f"bag {self.bag_path}: nothing to play"
            raise BagError(msg)
        return played_topics

    def _waited_topics(self, wait_for: list[str]) -> list[PlayedTopic]:
        """The played topics whose subscribers playing waits for: ``--wait-for``, else the JointState streams,
        else every stream, else everything."""
        by_name = {p.publisher.topic_name: p for p in self.played.values()}
        unknown = [t for t in wait_for if t not in by_name]
        if unknown:
            msg = f"replay: --wait-for {', '.join(unknown)} is not a played topic ({', '.join(sorted(by_name))})"
            raise ConfigError(msg)
        streams = [p for p in self.played.values() if not p.latched and "ground_truth" not in p.bag_topic.split("/")]
        return [by_name[t] for t in wait_for] or \
            [p for p in streams if p.msgtype == JOINT_STATE_TYPE] or streams or list(self.played.values())

    def _subscribers_ready(self) -> bool:
        """The waited-for topics have their subscribers, and every subscription the graph knows of on any
        played topic is matched (a node subscribing joint_states and base_pose gets both from the start)."""
        wanted = self.values["wait_subscribers"]
        if wanted == 0:
            return True
        lacking = [p.publisher.topic_name for p in self.wait_for
                   if min(p.publisher.get_subscription_count(), self._compatible_subscriptions(p, self.values["wait_node"])) < wanted]
        if not lacking:
            unmatched = [p.publisher.topic_name for p in self.played.values()
                         if not p.latched and p.publisher.get_subscription_count() < self._compatible_subscriptions(p)]
            if not unmatched:
                if self._ready_since is None:
                    self._ready_since = time.monotonic()
                return time.monotonic() - self._ready_since >= READY_GRACE_S
            self._ready_since = None
            lacking = unmatched
        timeout = self.values["wait_timeout_s"]
        if timeout > 0.0 and time.monotonic() - self._wait_started >= timeout:
            self.get_logger().warn(f"fewer than {wanted} subscriber(s) on {', '.join(lacking)} after "
                                   f"{timeout:g} s: playing anyway")
            return True
        return False

    def _compatible_subscriptions(self, played: PlayedTopic, node_name: str = "") -> int:
        """Subscriptions to ``played``'s topic known to the graph that can match its publisher (of the node
        named ``node_name`` only, if given). Reliability and durability decide (``qos_check_compatible`` takes
        the infinite deadline and lease that the graph reports for defaults as finite ones)."""
        qos = LATCHED_QOS if played.latched else STREAM_QOS
        count = 0
        for info in self.get_subscriptions_info_by_topic(played.publisher.topic_name):
            if node_name and info.node_name != node_name:
                continue
            sub = info.qos_profile
            if qos.reliability == ReliabilityPolicy.BEST_EFFORT and sub.reliability == ReliabilityPolicy.RELIABLE:
                continue
            if qos.durability == DurabilityPolicy.VOLATILE and sub.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                continue
            count += 1
        return count

    def _tick(self) -> None:
        if not self._subscribers_ready():
            return
        self._timer.cancel()
        passes = 0
        while rclpy.ok():
            count, elapsed, lost = self._play_once()
            passes += 1
            self.get_logger().info(f"played {count} messages in {elapsed:.2f} s" +
                                   (f" (pass {passes})" if self.values["loop"] else ""))
            if lost:
                self.get_logger().error(f"bag {self.bag_path} is damaged: {lost}")
                self.exit_code = 2
                break
            if not self.values["loop"] or count == 0:
                break
        for played in self.played.values():
            if not rclpy.ok():
                break  # stopped (SIGINT): its context is gone, nothing is left to acknowledge
            try:
                played.publisher.wait_for_all_acked(Duration(seconds=5.0))
            except Exception:  # the context was shut down during the wait (SIGINT)
                if rclpy.ok():
                    raise
                break
        self.done = True

    def _play_once(self) -> tuple[int, float, str]:
        """Publish the bag once, paced by its record times / rate; (messages published, wall time [s], what
        could not be read: '' when every message the metadata counts was read)."""
        rate = self.values["rate"]
        offset_ns = self.bag_start_ns + int(round(self.values["start_offset_s"] * 1e9))
        pending_latched: dict[str, bytes] = {}  # last pre-offset message of each latched topic
        t_first = None
        wall_first = time.monotonic()
        count = 0
        read = dict.fromkeys(self.played, 0)
        damage = ""
        try:
            with open_bag(self.bag_path) as reader:
                for bag_topic, _, t_ns, raw in reader.raw_messages(list(self.played)):
                    if not rclpy.ok():
                        return count, time.monotonic() - wall_first, ""
                    read[bag_topic] += 1
                    played = self.played[bag_topic]
                    if t_ns < offset_ns:
                        if played.latched:
                            pending_latched[bag_topic] = raw
                        continue
                    if t_first is None:
                        t_first, wall_first = t_ns, time.monotonic()
                        for topic, data in pending_latched.items():
                            if not _published(self.played[topic].publisher, data):
                                return count, time.monotonic() - wall_first, ""
                            count += 1
                    delay = wall_first + (t_ns - t_first) * 1e-9 / rate - time.monotonic()
                    if delay > 0.0:
                        time.sleep(delay)
                    if not _published(played.publisher, raw):
                        return count, time.monotonic() - wall_first, ""
                    count += 1
        except BagError as err:
            damage = f"reading stopped ({err})"
        short = [f"{topic}: {read[topic]} of {n} messages" for topic, n in self.expected.items() if read[topic] < n]
        lost = "; ".join([damage] * bool(damage) + [", ".join(short) + " played (metadata.yaml counts)"] * bool(short))
        return count, time.monotonic() - wall_first, lost



def _published(publisher, raw: bytes) -> bool:
    """Publish ``raw``; False when the context was shut down (SIGINT) between the last check and the publish —
    during the pacing sleep, say —, which ends the playback as the check would have (exit 0, no traceback)."""
    try:
        publisher.publish(raw)
    except Exception:  # rclpy's RCLError "publisher's context is invalid"
        if rclpy.ok():
            raise
        return False
    return True


def help_message() -> str:
    usage = make_parser().format_usage().strip() + " [--ros-args ...]"
    full = make_parser().format_help()
    options = full[full.index("positional arguments:"):].rstrip()
    return help_text(SUMMARY, NODE_NAME, SPECS, usage=usage) + "\n\ncommand-line options (they override the " \
        "parameters):\n" + options


def main(argv: list[str] | None = None) -> int:
    """``ros2 run task_recognition replay BAG [options] [--ros-args ...]``."""
    return run_node(NODE_NAME, ReplayNode, argv, help_message=help_message())


if __name__ == "__main__":
    raise SystemExit(main())
