"""QoS profiles of the project's topics.

* :data:`STREAM_QOS` for sample streams (``joint_states``, ``base_pose``, ``mocap/bodies``): reliable with a deep
  history so a short stall of the subscriber loses nothing (:func:`stream_qos` for another depth, e.g. a
  publisher that holds a whole motion, or a 1 kHz subscriber).
* :data:`LATCHED_QOS` for results and ground truth (reliable + transient_local, depth 1): a late subscriber
  still gets the last message.
"""

from __future__ import annotations

import copy

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stream_qos(depth: int) -> QoSProfile:
    """:data:`STREAM_QOS` with a history of at least ``depth`` messages."""
    qos = copy.copy(STREAM_QOS)
    qos.depth = max(STREAM_QOS.depth, int(depth))
    return qos
