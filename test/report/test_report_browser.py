"""The HTML report in a real browser: headless Chromium (Debian's package) over the DevTools protocol.

Skipped, with the reason, where chromium is not installed (``make`` installs it when run as root, as in CI).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from PIL import Image

from chromium import Chromium, find_chromium

CHROMIUM, WHY_NOT = find_chromium()
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason=WHY_NOT)
SHOTS = Path(os.environ.get("REPORT_SCREENSHOTS", "")) if os.environ.get("REPORT_SCREENSHOTS") else None


@pytest.fixture(scope="module")
def browser(report_page):
    path, _ = report_page
    chromium = Chromium(CHROMIUM, width=1280, height=800)
    try:
        chromium.open(path.resolve().as_uri())
        chromium.wait_for("window.reportReady === true")
        yield chromium
    finally:
        chromium.close()


def _pane(browser) -> dict:
    return browser.evaluate(
        "(() => { const r = document.getElementById('meshcat-pane').getBoundingClientRect();"
        " return {x: r.x, y: r.y, width: r.width, height: r.height}; })()"
    )


def _shot_at(browser, t: float, tmp_path: Path, name: str) -> np.ndarray:
    """The 3D canvas alone (legend and controls hidden) after seeking to time ``t`` and two rendered frames."""
    browser.evaluate("for (const id of ['legend', 'controls']) document.getElementById(id).style.visibility = 'hidden'")
    browser.evaluate(f"reportSeek({t})")
    browser.evaluate("new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)))")
    path = browser.screenshot((SHOTS or tmp_path) / f"{name}.png", clip=_pane(browser))
    browser.evaluate("for (const id of ['legend', 'controls']) document.getElementById(id).style.visibility = ''")
    return np.asarray(Image.open(io.BytesIO(path.read_bytes())).convert("RGB"), dtype=int)


def test_page_loads_without_console_errors(browser):
    """The page, its viewer script and every scene command load with no exception and no console error."""
    assert browser.evaluate("typeof viewer.animator.seek") == "function"
    assert browser.errors() == []


def test_3d_canvas_is_drawn_and_the_robot_moves(browser, tmp_path):
    """The canvas is not blank (many colours, the robot over the background), the same time gives the same
    picture, and the robot's pixels change between the first and the last time of the motion."""
    duration = browser.evaluate("DURATION")
    start = _shot_at(browser, 0.0, tmp_path, "report_t0")
    again = _shot_at(browser, 0.0, tmp_path, "report_t0_again")
    end = _shot_at(browser, duration, tmp_path, "report_t_end")
    assert len(np.unique(start.reshape(-1, 3), axis=0)) > 500 and start.std() > 20.0
    assert np.abs(start - again).sum(axis=2).max() <= 3  # reproducible: a difference below is motion
    changed = np.abs(start - end).sum(axis=2) > 60
    assert changed.mean() > 0.005, f"only {changed.mean():.4%} of the pixels changed"
    assert browser.errors() == []


def test_play_button_runs_the_animation(browser):
    """Play advances the time slider with the animation; the slider's range is the motion's duration."""
    browser.evaluate("reportSeek(0)")
    assert float(browser.evaluate("document.getElementById('slider').max")) == pytest.approx(browser.evaluate("DURATION"), abs=1e-3)
    browser.evaluate("document.getElementById('play').click()")
    browser.wait_for("parseFloat(document.getElementById('slider').value) > 0.2", timeout_s=20)
    assert browser.evaluate("viewer.animator.playing")
    browser.evaluate("reportSeek(0)")


def test_figures_and_tables_are_shown(browser, report_page):
    """Every figure is a decoded image; the result table has one row per detected task."""
    _, result = report_page
    sizes = browser.evaluate("Array.from(document.querySelectorAll('figure img')).map((i) => i.complete ? i.naturalWidth : 0)")
    assert len(sizes) == 10 and all(width >= 500 for width in sizes)  # Fig. 6 and nine Fig. 7/9 fits
    assert browser.evaluate("document.querySelectorAll('table.tasks tr').length") == 1 + len(result["tasks"])
    assert "explained" in browser.evaluate("document.getElementById('verdict').textContent")


@pytest.fixture(scope="module")
def segmented_page(pool, report_bag, tmp_path_factory) -> tuple[Path, object]:
    """The page of motion 3b recognised as two segments: right_screw over [0, 1.5] s, gaze over [1.5, 3] s."""
    import copy

    from task_recognition.recording import analyze_recording
    from task_recognition.html_report import write_report
    from task_recognition.results import SegmentResult

    analysis = analyze_recording(report_bag, pool)
    trajectory, result = analysis.trajectory, analysis.result
    first, second = copy.deepcopy(result), copy.deepcopy(result)
    first.tasks = [t for t in result.tasks if t.name == "right_screw"]
    second.tasks = [t for t in result.tasks if t.name == "gaze"]
    result.segments = [SegmentResult(0.0, 1.5, first), SegmentResult(1.5, trajectory.duration_s, second)]
    path = tmp_path_factory.mktemp("segmented") / "segmented.html"
    write_report(path, trajectory, result, pool)
    return path, trajectory


def _body_placements(pool, trajectory, t: float, names: list[str]) -> dict[str, pin.SE3]:
    """pinocchio's placement of visual geometries at the sample nearest to time ``t`` from the first one."""
    from task_recognition.scene3d import visual_model
    from task_recognition.trajectory import to_configurations

    q = to_configurations(trajectory, pool.robot, pool.support.frame_id)[int(np.argmin(np.abs(trajectory.times_s - trajectory.times_s[0] - t)))]
    geometry = visual_model(pool.robot)
    data, geometry_data = pool.robot.model.createData(), geometry.createData()
    pin.forwardKinematics(pool.robot.model, data, q)
    pin.updateGeometryPlacements(pool.robot.model, data, geometry, geometry_data)
    return {name: geometry_data.oMg[geometry.getGeometryId(name)] for name in names}


def test_each_segment_shows_its_targets_during_its_time(browser, segmented_page):
    """A recording of several segments: each segment's markers are visible during that segment only, the
    robot's bodies move with the time slider, and the timeline figure is shown."""
    page, _ = segmented_page
    browser.open(page.resolve().as_uri())
    browser.wait_for("window.reportReady === true")
    visible = "[0, 1].map((k) => viewer.scene_tree.find(['meshcat', 'markers', `segment${k}`]).object.visible)"
    hand = "viewer.scene_tree.find(['meshcat', 'robot', 'visuals', 'gripper_right_base_link_0']).object.position.toArray()"
    browser.evaluate("reportSeek(0.5)")
    assert browser.evaluate(visible) == [True, False]
    early = np.array(browser.evaluate(hand))
    browser.evaluate("reportSeek(2.5)")
    assert browser.evaluate(visible) == [False, True]
    assert np.linalg.norm(np.array(browser.evaluate(hand)) - early) > 0.02  # [m]: the right hand moved
    assert browser.evaluate("document.getElementById('fig-timeline').querySelector('img').naturalWidth") > 0
    assert browser.errors() == []


def test_bodies_are_where_pinocchio_puts_them(browser, segmented_page, pool):
    """At a time of the motion, the drawn bodies (a left and a mirrored right limb, the right hand) have the
    placements pinocchio computes for that sample: the animation replays the motion, not an approximation."""
    page, trajectory = segmented_page
    browser.open(page.resolve().as_uri())
    browser.wait_for("window.reportReady === true")
    names = ["arm_left_4_link_0", "arm_right_4_link_0", "leg_right_4_link_0", "gripper_right_base_link_0"]
    for t in (0.0, 1.0, 2.5):
        browser.evaluate(f"reportSeek({t})")
        expected = _body_placements(pool, trajectory, t, names)
        for name in names:
            node = f"viewer.scene_tree.find(['meshcat', 'robot', 'visuals', '{name}']).object"
            position = np.array(browser.evaluate(f"{node}.position.toArray()"))
            x, y, z, w = browser.evaluate(f"{node}.quaternion.toArray()")
            rotation = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
            assert np.linalg.norm(position - expected[name].translation) < 2e-3, (name, t)
            assert np.linalg.norm(rotation - expected[name].rotation) < 5e-3, (name, t)
            assert np.allclose(browser.evaluate(f"{node}.scale.toArray()"), [1.0, 1.0, 1.0])
