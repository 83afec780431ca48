"""The HTML report in a real browser: headless Chromium (Debian's package) over the DevTools protocol.

Skipped, with the reason, where chromium is not installed (``make`` installs it when run as root, as in CI).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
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
    """The 3D pane after seeking to time ``t`` (and two rendered frames), as an RGB array."""
    browser.evaluate(f"reportSeek({t})")
    browser.evaluate("new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)))")
    path = browser.screenshot((SHOTS or tmp_path) / f"{name}.png", clip=_pane(browser))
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
