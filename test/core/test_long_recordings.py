"""Long recordings (issue 10): analyze streams the bag, cuts it into motions with the live segmenter and reports
each motion as a segment; the table has one block per motion. The recording is a session written here from the
committed paper motions: each motion after a rest, then back to half-sitting (not a stack-of-tasks motion)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from task_recognition import cli
from task_recognition.bag import read_ground_truth, read_trajectory
from task_recognition.bench.recording import write_session
from task_recognition.pool import load_pool

REPO = Path(__file__).resolve().parents[2]
MOTIONS = ["2a", "3b"]


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    pool = load_pool(REPO / "config" / "task_pool.yaml")
    motions = []
    for name in MOTIONS:
        bag = REPO / "bags" / "paper" / f"motion_{name}"
        trajectory = read_trajectory(bag)
        onset = int(np.argmax(np.any(trajectory.positions != trajectory.positions[0], axis=1))) - 1
        trajectory = trajectory.slice(onset)  # the motion alone: write_session puts the rest before it
        motions.append((np.hstack([trajectory.base_poses, trajectory.positions]),
                        sorted(t["name"] for t in read_ground_truth(bag)["tasks"])))
    path = tmp_path_factory.mktemp("session") / "session"
    written = write_session(path, pool.robot, motions, total_s=2 * (0.5 + 3.0 + 1.5), rest_s=0.5, return_s=1.5)
    return path, written


def test_each_motion_of_a_session_is_a_segment_with_its_own_set(session, capsys):
    path, written = session
    assert cli.main(["analyze", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    segments = report["segments"]
    assert len(written) == 2 and len(segments) >= 2
    for start, end, truth in written:
        overlap = [s for s in segments if s["start_s"] < end and s["end_s"] > start]
        assert len(overlap) == 1, (start, end, segments)
        assert sorted(t["name"] for t in overlap[0]["tasks"]) == truth
        assert overlap[0]["start_s"] <= start + 0.05  # the onset, not the trigger
    union = {t["name"] for t in report["tasks"]}
    assert union >= {t["name"] for s in segments for t in s["tasks"]}
    assert report["duration_s"] == pytest.approx(2 * 5.0, abs=0.02)


def test_the_table_has_one_block_per_motion_and_says_what_the_pool_does_not_explain(session, capsys):
    path, _ = session
    assert cli.main(["analyze", str(path)]) == 0
    out = capsys.readouterr().out
    blocks = out.count("\nmotion ")
    assert blocks >= 2 and out.startswith("recording: ")
    assert "all motions:" in out
    for segment_line in [line for line in out.splitlines() if line.startswith("motion not explained")]:
        assert "% left)" in segment_line
