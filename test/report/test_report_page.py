"""Markers, 3D scene and HTML page of a result (the page in a real browser: test_report_browser.py)."""

from __future__ import annotations

import base64
import json
import re
from html.parser import HTMLParser

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from task_recognition.configuration import Configuration
from task_recognition.html_report import render_report
from task_recognition.markers import MarkerKind, result_markers
from task_recognition.palette import task_colours
from task_recognition.plots import colours_for
from task_recognition.results import DetectedTask, Method, RecognitionResult, SegmentResult
from task_recognition.scene3d import MarkerTrack, _keep_mask, record_scene
from task_recognition.trajectory import JointTrajectory

MAX_PAGE_BYTES = 2_200_000  # a 3 s motion measures 1.63 MB (viewer script 0.85 MB, meshes, animation, figures)


def _result(tasks: list[DetectedTask]) -> RecognitionResult:
    return RecognitionResult(Method.ROBUST, tasks, 1.0, [0.1] * len(tasks), 0.1, 1e-3, 10, 0.05)


@pytest.fixture()
def conf(pool) -> Configuration:
    return Configuration(pool.robot, pool.robot.q_reference)


@pytest.fixture()
def tasks(pool, conf) -> list[DetectedTask]:
    screw_target = pin.SE3(pin.rpy.rpyToMatrix(0.1, 0.2, 0.3), np.array([0.4, -0.3, 1.0]))
    return [
        DetectedTask("right_grab", 1, 0.0, 2.0, [0.35, -0.25, 0.95]),
        DetectedTask("left_screw", 2, 0.0, 1.5, pool["left_screw"].target_to_list(screw_target)),
        DetectedTask("gaze", 3, 0.0, 3.0, [1.2, -0.5, 0.9, 0.0, 0.0], gazed_point=[1.2, -0.5, 0.9]),
        DetectedTask("com", 4, 1.0, None, [0.0, 0.0, 0.87], hold=True),
        DetectedTask("two_feet", 5, 1.0, None, pool["two_feet"].target_to_list(pool["two_feet"].current_value(conf)), hold=True),
        DetectedTask("chest", 6, 0.0, 1.0, pool["chest"].target_to_list(pin.rpy.rpyToMatrix(0.0, 0.1, 0.0))),
    ]


def test_markers_draw_each_target_where_the_result_puts_it(pool, conf, tasks):
    """Point targets are spheres at the target, placements are frames at the target placement, the gaze ray
    goes from the camera to the gazed point, two feet's relative target is drawn from the reference foot."""
    markers = {m.key: m for m in result_markers(_result(tasks), pool, conf)}
    grab = markers["right_grab/0"]
    assert grab.kind is MarkerKind.SPHERE and np.allclose(grab.position, [0.35, -0.25, 0.95])
    screw = markers["left_screw/0"]
    assert screw.kind is MarkerKind.FRAME
    x, y, z, w = screw.orientation
    assert np.allclose(pin.Quaternion(w, x, y, z).toRotationMatrix(), pin.rpy.rpyToMatrix(0.1, 0.2, 0.3))
    assert np.allclose(screw.position, [0.4, -0.3, 1.0]) and np.allclose(markers["left_screw/1"].position, screw.position)
    ray = markers["gaze/1"]
    x, y, z, w = ray.orientation
    tip = np.asarray(ray.position) + ray.scale[0] * pin.Quaternion(w, x, y, z).toRotationMatrix()[:, 0]
    assert ray.kind is MarkerKind.ARROW and np.allclose(tip, [1.2, -0.5, 0.9])
    assert np.allclose(ray.position, conf.frame_placement(pool["gaze"].frame_id).translation)
    feet = markers["two_feet/0"]  # held at its initial value: drawn on the right sole itself
    assert np.allclose(feet.position, conf.frame_placement(pool["two_feet"].frame_id).translation)
    chest = markers["chest/0"]  # target orientation, drawn where the torso is
    assert np.allclose(chest.position, conf.frame_placement(pool["chest"].frame_id).translation)
    support = markers["support/0"]
    sole = conf.frame_placement(pool.support.frame_id).translation
    assert support.kind is MarkerKind.CUBE and np.allclose(support.position[:2], sole[:2], atol=1e-4) and support.position[2] < sole[2]


def test_markers_and_figures_share_the_pool_colours(pool, conf, tasks):
    """One colour per task, by pool order: the markers, the figures and the page legend use the same."""
    result = _result(tasks)
    palette = task_colours(pool.names)
    figures = colours_for(result, pool.names)
    for marker in result_markers(result, pool, conf):
        if marker.task != "support":
            assert marker.colour[:3] == palette[marker.task] == figures[marker.task]
    assert len(set(palette.values())) == len(pool.names)


def test_keyframe_reduction_keeps_interpolation_within_tolerance():
    """Dropped keys are reproduced by linear interpolation of the kept ones; a straight line keeps two."""
    t = np.linspace(0.0, 3.0, 151)
    assert _keep_mask(np.c_[t, 2 * t], 1e-4).sum() == 2
    values = np.c_[np.sin(2 * t), np.exp(-t)]
    keep = _keep_mask(values, 1e-3)
    rebuilt = np.c_[[np.interp(t, t[keep], values[keep, j]) for j in range(2)]].T
    assert np.max(np.abs(rebuilt - values)) <= 1e-3 and keep.sum() < 100  # of 151


def _commands(pool, n_frames: int) -> list[dict]:
    q0 = pool.robot.q_reference
    qs = np.tile(q0, (n_frames, 1))
    joint = pool.robot.joint_q_indices(["arm_right_4_joint"])[0]
    qs[:, joint] += np.linspace(0.0, -0.8, n_frames)
    confs = [Configuration(pool.robot, q) for q in qs]
    times = np.linspace(0.0, 2.0, n_frames)
    result = _result([DetectedTask("right_grab", 1, 0.0, 2.0, [0.35, -0.25, 0.95])])
    tracks = [MarkerTrack("result", 0.0, 2.0, [result_markers(result, pool, c)[1] for c in confs])]
    return [umsgpack.unpackb(c) for c in record_scene(pool.robot, times, qs, tracks, np.array([0.0, 0.0, 0.8]), 2.5)]


def test_scene_sends_each_mesh_once_whatever_the_number_of_frames(pool):
    """Meshes are shared, not per frame: the objects sent do not depend on the motion's length; the motion is
    one animation whose moving bodies have more keys than still ones."""
    short, long = _commands(pool, 5), _commands(pool, 60)
    objects = [c for c in long if c["type"] == "set_object"]
    assert len(objects) == len([c for c in short if c["type"] == "set_object"])
    assert len(objects) == len(pool_visuals(pool)) + 1  # every visual geometry, plus the one marker
    animations = [c for c in long if c["type"] == "set_animation"]
    assert len(animations) == 1
    keys = {a["path"]: {t["name"]: len(t["keys"]) for t in a["clip"]["tracks"]} for a in animations[0]["animations"]}
    moving = [p for p in keys if "arm_right_7" in p]
    still = [p for p in keys if "leg_left_4" in p]
    assert moving and still
    assert keys[moving[0]][".quaternion"] > 2 and keys[still[0]][".quaternion"] == 2


def pool_visuals(pool):
    from task_recognition.scene3d import visual_model

    return visual_model(pool.robot).geometryObjects


class _Refs(HTMLParser):
    """Every src / href attribute of the page."""

    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.refs += [value for name, value in attrs if name in ("src", "href") and value is not None]


def test_report_page_is_self_contained_and_small(report_page):
    """Nothing is fetched: every src/href is inline data or an anchor; the page of a 3 s motion stays small."""
    path, result = report_page
    page = path.read_text(encoding="utf-8")
    parser = _Refs()
    parser.feed(page)
    assert parser.refs and all(ref.startswith(("data:", "#")) for ref in parser.refs), parser.refs
    assert path.stat().st_size < MAX_PAGE_BYTES, f"{path.stat().st_size / 1e6:.2f} MB"
    for task in result["tasks"]:
        assert f">{task['name']}</td>" in page
    assert page.count('<figure id="fig-fit_') == 9 and 'id="fig-motion_norm"' in page
    assert f"ε = {result['epsilon']:.3g}" in page and 'id="verdict"' in page


def test_report_shows_warnings_unexplained_motion_and_segments(pool, conf, tasks):
    """What the result says about itself is on the page: not explained (share left), each warning, the
    segments table and timeline figure."""
    trajectory = JointTrajectory(
        np.linspace(0.0, 0.2, 5), list(pool.robot.actuated_joints), np.tile(pool.robot.q_reference[7:], (5, 1)),
        np.tile(pool.robot.q_reference[:7], (5, 1)), "synthetic",
    )
    first, second = _result(tasks[:2]), _result(tasks[2:4])
    second.explained = False
    result = _result(tasks[:4])
    result.explained = False
    result.final_residual = 0.25
    result.warnings = ["12 samples repaired (duplicate stamps)"]
    result.segments = [SegmentResult(0.0, 0.1, first), SegmentResult(0.1, 0.2, second)]
    page = render_report(trajectory, result, pool)
    assert "motion not explained by the pool (25.0 % left)" in page
    assert "12 samples repaired (duplicate stamps)" in page
    assert 'id="fig-timeline"' in page and page.count("<tr><td class=num>") == 2 + 4  # two segment rows, four task rows
    scene = json.loads(re.search(r"const SCENE = (\[.*?\]);", page, re.S).group(1))
    groups = {p for c in scene for p in [umsgpack.unpackb(base64.b64decode(c)).get("path", "")] if "segment" in p}
    assert any("segment0" in g for g in groups) and any("segment1" in g for g in groups)
