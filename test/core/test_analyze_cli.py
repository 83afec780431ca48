"""``task-recognition analyze`` on the committed recordings and on bad input, as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from task_recognition import cli
from task_recognition.bag import read_ground_truth
from task_recognition.bag_writer import BagWriter

REPO = Path(__file__).resolve().parents[2]
MOTIONS = ["1", "2a", "2b", "3a", "3b", "4a", "4b", "5a", "5b"]


def analyze(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "task_recognition.cli", "analyze", *args], capture_output=True, text=True, timeout=300, cwd=REPO
    )


@pytest.mark.parametrize("folder", ["paper", "paper_mocap"])
def test_analyze_json_names_exactly_the_paper_sets(folder, capsys):
    """Every bag of bags/paper and bags/paper_mocap is recognised as its Table I set (screw where it applies).

    (In-process, through the same ``main`` as the console script, to keep the suite fast.)"""
    for motion in MOTIONS:
        bag = REPO / "bags" / folder / f"motion_{motion}"
        assert cli.main(["analyze", str(bag), "--json"]) == 0
        report = json.loads(capsys.readouterr().out)
        truth = sorted(t["name"] for t in read_ground_truth(bag)["tasks"])
        assert sorted(t["name"] for t in report["tasks"]) == truth, f"{folder} motion {motion}"
        assert set(report) >= {"method", "tasks", "motion_norm", "residual_norms", "final_residual", "samples", "duration_s"}
        assert report["final_residual"] <= report["epsilon"]


def test_analyze_table_and_plots(tmp_path):
    done = analyze(str(REPO / "bags/paper/motion_3b"), "--plot", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert "set matches the reference" in done.stdout
    assert "right_screw" in done.stdout and "⊃ right_grab" in done.stdout
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert "motion_norm.png" in pngs and "fit_gaze.png" in pngs and len(pngs) == 10
    assert all(p.stat().st_size > 1000 for p in tmp_path.glob("*.png"))


def test_paper_method_is_selectable_and_reports_its_name():
    done = analyze(str(REPO / "bags/paper/motion_4b"), "--method", "paper", "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["method"] == "paper"


def test_sqlite3_bags_are_read_too(tmp_path):
    from task_recognition.bag import read_trajectory

    source = REPO / "bags/paper/motion_2a"
    traj = read_trajectory(source)
    out = tmp_path / "motion_2a_sqlite"
    with BagWriter(out, storage="sqlite3") as writer:
        writer.write_trajectory(traj, 1_700_000_000_000_000_000)
        writer.write_ground_truth(1_700_000_000_000_000_000, read_ground_truth(source))
    done = analyze(str(out), "--json")
    assert done.returncode == 0, done.stderr
    assert sorted(t["name"] for t in json.loads(done.stdout)["tasks"]) == ["com", "right_grab", "two_feet"]


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["/nonexistent/bag"], "/nonexistent/bag"),
        (["bags/paper/motion_2a", "--topic", "/nope"], "/nope"),
        (["bags/paper/motion_2a", "--epsilon", "-1"], "--epsilon"),
        (["bags/paper/motion_2a", "--pool", "config/nope.yaml"], "nope.yaml"),
    ],
)
def test_bad_input_is_one_line_naming_what_and_where(args, fragment):
    done = analyze(*args)
    assert done.returncode == 2
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert fragment in lines[0]


def test_damaged_bag_is_one_line(tmp_path):
    bag = tmp_path / "broken"
    bag.mkdir()
    source = REPO / "bags/paper/motion_2a"
    (bag / "metadata.yaml").write_text((source / "metadata.yaml").read_text())
    data = (source / "motion_2a.mcap").read_bytes()
    (bag / "motion_2a.mcap").write_bytes(data[: len(data) // 2])
    done = analyze(str(bag))
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and str(bag) in done.stderr
