"""``visualization_msgs/MarkerArray`` of a result: the drawing of :mod:`task_recognition.markers` for RViz and
Foxglove.

The array starts with a DELETEALL, so that each result replaces the previous one; then one marker per core
marker (namespace = task, id = index) and one text label per task above its first marker (namespace
``labels``). A target frame (screw, head, chest, two feet) becomes a LINE_LIST of its three axes (red, green,
blue) — RViz has no axes marker.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..configuration import Configuration
from ..markers import Marker as CoreMarker
from ..markers import MarkerKind, result_markers
from ..pool import TaskPool
from ..results import RecognitionResult
from ..trajectory import JointTrajectory, to_configurations

AXIS_WIDTH = 0.008  # [m] line width of a frame's axes
LABEL_HEIGHT = 0.04  # [m] text height of the task labels
LABEL_LIFT = 0.07  # [m] labels float this far above their marker
AXIS_COLOURS = ((1.0, 0.0, 0.0), (0.0, 0.8, 0.0), (0.0, 0.2, 1.0))
PRIMITIVES = {MarkerKind.SPHERE: Marker.SPHERE, MarkerKind.CUBE: Marker.CUBE, MarkerKind.ARROW: Marker.ARROW}


def _pose(marker: CoreMarker) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = marker.position
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = marker.orientation
    return pose


def _colour(rgba) -> ColorRGBA:
    return ColorRGBA(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _message(marker: CoreMarker, frame_id: str, stamp: Time) -> Marker:
    msg = Marker()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.ns, msg.id, msg.action = marker.task, marker.index, Marker.ADD
    msg.pose = _pose(marker)
    msg.color = _colour(marker.colour)
    msg.frame_locked = False
    if marker.kind is MarkerKind.FRAME:
        msg.type = Marker.LINE_LIST
        msg.scale.x = AXIS_WIDTH
        length = marker.scale[0]
        for axis, rgb in enumerate(AXIS_COLOURS):
            tip = [0.0, 0.0, 0.0]
            tip[axis] = length
            msg.points += [Point(), Point(x=tip[0], y=tip[1], z=tip[2])]
            msg.colors += [_colour((*rgb, 1.0))] * 2
        return msg
    msg.type = PRIMITIVES[marker.kind]
    msg.scale.x, msg.scale.y, msg.scale.z = (float(s) for s in marker.scale)
    return msg


def _label(marker: CoreMarker, index: int, frame_id: str, stamp: Time) -> Marker:
    msg = Marker()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.ns, msg.id, msg.action, msg.type = "labels", index, Marker.ADD, Marker.TEXT_VIEW_FACING
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = marker.position
    msg.pose.position.z += LABEL_LIFT
    msg.pose.orientation.w = 1.0
    msg.scale.z = LABEL_HEIGHT
    msg.color = _colour((*marker.colour[:3], 1.0))
    msg.text = marker.label
    return msg


def marker_array(markers: list[CoreMarker], frame_id: str, stamp: Time) -> MarkerArray:
    """DELETEALL, then every marker and one label per task."""
    clear = Marker()
    clear.header.frame_id, clear.header.stamp, clear.action = frame_id, stamp, Marker.DELETEALL
    out = MarkerArray(markers=[clear])
    labelled: set[str] = set()
    for marker in markers:
        out.markers.append(_message(marker, frame_id, stamp))
        if marker.label and marker.task not in labelled:
            labelled.add(marker.task)
            out.markers.append(_label(marker, len(labelled) - 1, frame_id, stamp))
    return out


def last_configuration(trajectory: JointTrajectory, pool: TaskPool) -> Configuration:
    """The robot at the last sample of ``trajectory`` (base reconstructed from the support foot if absent)."""
    tail = trajectory.slice(max(trajectory.n_samples - 3, 0))
    return Configuration(pool.robot, to_configurations(tail, pool.robot, pool.support.frame_id)[-1])


def result_marker_array(result: RecognitionResult, pool: TaskPool, trajectory: JointTrajectory, frame_id: str,
                        stamp: Time) -> MarkerArray:
    """The MarkerArray of ``result``, drawn at the motion's last sample: the tasks of its last segment when it
    has segments (the stack in effect at that sample), else its tasks."""
    shown = result.segments[-1].result if result.segments else result
    return marker_array(result_markers(shown, pool, last_configuration(trajectory, pool)), frame_id, stamp)
