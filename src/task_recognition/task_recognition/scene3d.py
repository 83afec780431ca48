"""The robot replaying a motion in 3D, with the detected tasks drawn on it: a meshcat scene, recorded offline.

pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer` loads the robot's visual meshes and places them
(``display(q)``) into a :class:`meshcat.Visualizer` whose window records the packed meshcat commands instead
of sending them to a meshcat server; the motion becomes one meshcat :class:`~meshcat.animation.Animation`
(three.js keyframe tracks). The HTML report (:mod:`task_recognition.html_report`) embeds the commands next to
meshcat's viewer script, as meshcat's static HTML export does, and plays them in any browser, offline.

Size: every mesh is sent once (never per frame), decimated to about a tenth of its triangles by quadric
error simplification (``fast_simplification``); animation keys are kept only where linear interpolation
between the kept keys would be off by more than :data:`POSITION_TOLERANCE` / :data:`QUATERNION_TOLERANCE`
(bodies that do not move cost two keys).
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import ModelError
from .markers import Marker, MarkerKind
from .config import share_directories
from .robot import RobotModel

MAX_FPS = 50.0  # animation frames per second (at most; fewer when the recording is sampled slower)
MESH_KEEP_RATIO = 0.1  # share of each mesh's triangles kept
MESH_MIN_TRIANGLES = 150  # ... but never fewer than this (small meshes are kept whole)
POSITION_TOLERANCE = 5e-4  # [m] keyframe reduction of positions and scales
QUATERNION_TOLERANCE = 5e-4  # keyframe reduction of quaternion components (~0.06°)
ROBOT_NODE = "robot"
MARKERS_NODE = "markers"
CAMERA_DIRECTION = np.array([0.85, 0.5, 0.13]) / np.linalg.norm([0.85, 0.5, 0.13])  # in front, to the left, above
ROBOT_OPACITY = 0.6  # the robot is drawn see-through: targets inside it (the CoM) stay visible


class RecordingWindow:
    """Stands in for meshcat's ``ViewerWindow``: keeps each packed command, in order, instead of sending it."""

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower()))


def _decimated(geometry, cache: dict[tuple, object], key: tuple, mirrored: bool):
    """A coal BVH model of ``geometry`` (a coal BVH mesh) with about MESH_KEEP_RATIO of its triangles.

    ``mirrored``: the mesh was loaded with a scale of negative determinant (a right limb from a left one), so
    its triangles are wound backwards: they are turned back, or three.js would light their inner side.
    """
    import coal
    import fast_simplification

    if key in cache:
        return cache[key]
    vertices = np.asarray(geometry.vertices(), dtype=np.float64)
    faces = np.array([[tri[i] for i in range(3)] for tri in (geometry.tri_indices(k) for k in range(geometry.num_tris))], dtype=np.int64)
    if len(faces) > MESH_MIN_TRIANGLES:
        reduction = 1.0 - max(MESH_KEEP_RATIO, MESH_MIN_TRIANGLES / len(faces))
        vertices, faces = fast_simplification.simplify(vertices.astype(np.float32), faces.astype(np.int32), target_reduction=reduction)
    if mirrored:
        faces = np.asarray(faces)[:, ::-1]
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(faces), len(vertices))
    bvh.addVertices(np.asarray(vertices, dtype=np.float64))
    bvh.addTriangles(np.asarray(faces, dtype=np.int64))
    bvh.endModel()
    cache[key] = bvh
    return bvh


def visual_model(robot: RobotModel) -> pin.GeometryModel:
    """The robot's visual geometry from its URDF, meshes decimated (see the module docstring)."""
    if robot.urdf_path is None:
        msg = f"robot model {robot.source}: no URDF file known, cannot draw it"
        raise ModelError(msg)
    return _visual_model(robot.model, str(robot.urdf_path)).copy()


@functools.lru_cache(maxsize=4)
def _visual_model(model: pin.Model, urdf_path: str) -> pin.GeometryModel:
    """Loaded and decimated once per model and URDF in a process (a few seconds for Talos)."""
    import coal

    try:
        geometry = pin.buildGeomFromUrdf(
            model, urdf_path, pin.GeometryType.VISUAL, package_dirs=[str(d) for d in share_directories()]
        )
    except Exception as err:  # pinocchio raises bare RuntimeError / ValueError
        msg = f"cannot load the visual meshes of {urdf_path}: {err}"
        raise ModelError(msg) from err
    cache: dict[tuple, object] = {}
    for obj in geometry.geometryObjects:
        if isinstance(obj.geometry, coal.BVHModelBase) and obj.geometry.num_tris > 0:
            scale = np.asarray(obj.meshScale, dtype=float)
            obj.geometry = _decimated(obj.geometry, cache, (obj.meshPath, tuple(scale)), bool(np.prod(scale) < 0.0))
            obj.meshPath = ""  # pinocchio's visualiser then sends the (decimated) triangles, not the file ...
            obj.meshScale = np.ones(3)  # ... whose vertices coal already scaled: every placement stays rigid
        obj.meshColor = np.array([*obj.meshColor[:3], ROBOT_OPACITY])
    return geometry


def _keep_mask(values: np.ndarray, tolerance: float) -> np.ndarray:
    """Keys (rows of ``values`` (n, d), evenly spaced) to keep so that linear interpolation between kept keys
    stays within ``tolerance`` of every dropped one (greedy, from the first key)."""
    n = len(values)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    start = 0
    while start < n - 1:
        end = start + 1
        while end + 1 < n:
            span = np.arange(start, end + 2)
            alpha = (span - start) / (end + 1 - start)
            line = values[start] + alpha[:, None] * (values[end + 1] - values[start])
            if np.max(np.abs(line - values[span])) > tolerance:
                break
            end += 1
        keep[end] = True
        start = end
    return keep


def reduce_keys(animation) -> None:
    """Drop the keys of every track of a meshcat ``Animation`` that linear interpolation reproduces."""
    for clip in animation.clips.values():
        for track in clip.tracks.values():
            if track.jstype not in ("vector3", "quaternion") or len(track.frames) < 3:
                continue
            values = np.asarray(track.values, dtype=float)
            if track.jstype == "quaternion":  # one hemisphere, so that neighbouring keys interpolate
                for k in range(1, len(values)):
                    if values[k] @ values[k - 1] < 0.0:
                        values[k] = -values[k]
            tolerance = QUATERNION_TOLERANCE if track.jstype == "quaternion" else POSITION_TOLERANCE
            keep = _keep_mask(values, tolerance)
            track.frames = [f for f, k in zip(track.frames, keep) if k]
            track.values = [[float(x) for x in v] for v, k in zip(values, keep) if k]


@dataclass
class MarkerTrack:
    """A marker drawn over part of the animation: its pose (and scale) at each animation frame."""

    group: str  # meshcat group (one per segment): shown only between ``start_s`` and ``end_s``
    start_s: float
    end_s: float
    frames: list[Marker]  # the marker at each animation frame (same task, index and kind)


def _marker_object(marker: Marker):
    """The meshcat object of a marker, at unit scale where its size is animated (arrows)."""
    import meshcat.geometry as mg

    colour = int(round(255 * marker.colour[0])) << 16 | int(round(255 * marker.colour[1])) << 8 | int(round(255 * marker.colour[2]))
    material = mg.MeshLambertMaterial(color=colour, opacity=marker.colour[3], transparent=marker.colour[3] < 1.0)
    if marker.kind is MarkerKind.SPHERE:
        return mg.Mesh(mg.Sphere(marker.scale[0] / 2.0), material)
    if marker.kind is MarkerKind.CUBE:
        return mg.Mesh(mg.Box(marker.scale), material)
    if marker.kind is MarkerKind.FRAME:
        return mg.triad(marker.scale[0])
    # ARROW: a unit-length line along +x, stretched to the ray's length by the node's animated scale
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], dtype=np.float32).T
    return mg.Line(mg.PointsGeometry(points), mg.LineBasicMaterial(color=colour, linewidth=3))


def _marker_matrix(marker: Marker) -> np.ndarray:
    x, y, z, w = marker.orientation
    return pin.SE3(pin.Quaternion(w, x, y, z).normalized().toRotationMatrix(), np.asarray(marker.position)).homogeneous


def _marker_scale(marker: Marker) -> list[float]:
    return [marker.scale[0], 1.0, 1.0] if marker.kind is MarkerKind.ARROW else [1.0, 1.0, 1.0]


def record_scene(
    robot: RobotModel,
    times_s: np.ndarray,
    configurations: np.ndarray,
    marker_tracks: list[MarkerTrack],
    camera_target: np.ndarray,
    camera_distance: float,
) -> list[bytes]:
    """The packed meshcat commands of the whole scene: robot meshes, markers, camera, one animation.

    ``times_s`` (F,) are the animation frames' times from the first one [s], ``configurations`` (F, nq) the
    robot at each; every :class:`MarkerTrack` has one marker per frame. The camera looks at ``camera_target``
    from ``camera_distance`` [m] in front of the robot, to its left, slightly above.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # meshcat's (unused) server imports zmq.eventloop
        import meshcat
        from meshcat.animation import Animation
        from pinocchio.visualize import MeshcatVisualizer

    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    viz = MeshcatVisualizer(robot.model, None, visual_model(robot))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "meshcat has no get_image": a recording window takes no pictures
        viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=ROBOT_NODE)
    viz.display(configurations[0])
    groups: dict[str, tuple[float, float]] = {track.group: (track.start_s, track.end_s) for track in marker_tracks}
    for track in marker_tracks:
        node = vis[MARKERS_NODE][track.group][track.frames[0].key]
        node["shape"].set_object(_marker_object(track.frames[0]))
        node.set_transform(_marker_matrix(track.frames[0]))
    # three.js coordinates are (x, z, -y) of the world's; the page points the orbit controls at
    # ``camera_target`` (meshcat 0.3.2 has no command for it)
    eye = np.asarray(camera_target, dtype=float) + camera_distance * CAMERA_DIRECTION
    vis["/Cameras/default/rotated/<object>"].set_property("position", [float(eye[0]), float(eye[2]), float(-eye[1])])

    animation = Animation(default_framerate=1)  # key "frames" are times in seconds
    for k, (t, q) in enumerate(zip(times_s, configurations)):
        with animation.at_frame(vis, float(t)) as frame:
            viz.viewer = frame
            viz.display(q)
            for track in marker_tracks:
                node = frame[MARKERS_NODE][track.group][track.frames[k].key]
                node.set_transform(_marker_matrix(track.frames[k]))
                node.set_property("scale", "vector3", _marker_scale(track.frames[k]))
            for group, (start, end) in groups.items():
                frame[MARKERS_NODE][group].set_property("visible", "boolean", bool(start - 1e-9 <= t <= end + 1e-9))
    viz.viewer = vis
    reduce_keys(animation)
    vis.set_animation(animation, play=False)
    return window.commands


def animation_frames(times_s: np.ndarray) -> np.ndarray:
    """Indices of the samples used as animation frames: at most MAX_FPS per second, first and last included."""
    times_s = np.asarray(times_s, dtype=float)
    if times_s.size <= 2:
        return np.arange(times_s.size)
    wanted = np.arange(times_s[0], times_s[-1], 1.0 / MAX_FPS)
    indices = np.unique(np.clip(np.searchsorted(times_s, wanted), 0, times_s.size - 1))
    return np.unique(np.concatenate([indices, [times_s.size - 1]]))

