"""QoS profiles of the project's topics (the one place where they are made).

* :data:`STREAM_QOS` for sample streams (``joint_states``, ``base_pose``, ``mocap/bodies``): reliable with a deep
  history so a short stall of the subscriber loses nothing (:func:`stream_qos` for another depth, e.g. a
  publisher that holds a whole motion, or a 1 kHz subscriber, and for a subscription's durability).
* :func:`relay_qos` for the output of a relay (``mocap_ik``, ``mocap_sim`` following a robot), which cannot wait
  for its subscribers as the simulators do: transient_local, so DDS keeps its newest ``depth`` samples and
  delivers them to a subscription that requests transient_local when it matches, however late (discovery matched
  ``mocap_ik``'s joint_states to the recognizer up to 1.4 s after the recognizer showed on the graph, 25 Dec). A
  volatile subscription (a robot's consumer, ``ros2 topic echo``) is compatible and gets the live stream.
* A subscription that requests transient_local is *incompatible* with a volatile publisher (a real robot's
  ``joint_states``) and gets nothing from it: so the stream subscriptions' durability is a node parameter
  (:data:`DURABILITIES`, default volatile), and :func:`incompatible_qos_warning` says so in one log line.
* :data:`LATCHED_QOS` for results and ground truth (reliable + transient_local, depth 1): a late subscriber
  still gets the last message.
"""

from __future__ import annotations

import copy

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_policy_name_from_kind

STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DURABILITIES = {"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}


def stream_qos(depth: int, durability: str = "volatile") -> QoSProfile:
    """:data:`STREAM_QOS` with a history of at least ``depth`` messages and ``durability`` (of
    :data:`DURABILITIES`; transient_local for a subscription fed by a relay)."""
    qos = copy.copy(STREAM_QOS)
    qos.depth = max(STREAM_QOS.depth, int(depth))
    qos.durability = DURABILITIES[durability]
    return qos


def relay_qos(depth: int) -> QoSProfile:
    """A relay's output: reliable, transient_local, keeping its newest ``depth`` samples for late subscriptions."""
    if depth < 1:
        raise ValueError(f"a relay's history depth must be >= 1, got {depth}")
    qos = copy.copy(STREAM_QOS)  # a stream's reliability and history kind
    qos.depth = int(depth)
    qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


def incompatible_qos_warning(node, topic: str, durability: str,
                             parameter: str = "input_durability") -> SubscriptionEventCallbacks:
    """Event callbacks of a stream subscription: one warning line per publisher of ``topic`` whose QoS does not
    match the subscription's (nothing arrives from it), naming the ``durability`` requested and the node's
    ``parameter`` that sets it."""
    def warn(event) -> None:
        hint = (f"; a volatile publisher (e.g. a robot's) needs {parameter}:=volatile"
                if durability != "volatile" else "")
        node.get_logger().warn(f"{node.resolve_topic_name(topic)}: a publisher's QoS is incompatible with this "
                               f"subscription ({qos_policy_name_from_kind(event.last_policy_kind)}; requested "
                               f"durability {durability}), nothing will be received from it{hint}")
    return SubscriptionEventCallbacks(incompatible_qos=warn)
