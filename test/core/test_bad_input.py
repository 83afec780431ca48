"""Bad input offline (issue 10), as a user meets it: bags built in tmp_path from a paper motion and damaged on
purpose. Each case ends as one line on stderr with exit code 2, or as the right result flagged in ``warnings``;
never as a silent wrong set nor a traceback."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from task_recognition import cli
from task_recognition.bag import read_ground_truth, read_trajectory
from task_recognition.bag_format import typestore
from task_recognition.bag_writer import BagWriter

REPO = Path(__file__).resolve().parents[2]
SOURCE = REPO / "bags" / "paper" / "motion_2b"
T0_NS = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def motion():
    return paper_motion()


def paper_motion():
    """Motion 2b, rest lead-in included: (trajectory, ground truth, its most moving joint)."""
    trajectory = read_trajectory(SOURCE)
    truth = read_ground_truth(SOURCE)
    moving = trajectory.joint_names[int(np.argmax(np.ptp(trajectory.positions, axis=0)))]
    return trajectory, truth, moving


def write_bag(path: Path, motion, edit=None, base_edit=None, samples: int | None = None) -> Path:
    """The motion as a bag; ``edit(k, names, positions) -> [(names, positions), ...]`` gives the JointState
    messages of sample k (several: a split JointState), ``base_edit(k, pose) -> pose`` the base pose."""
    trajectory, truth, _ = motion
    with BagWriter(path) as bag:
        bag.write_ground_truth(T0_NS, truth)
        for k, t_s in enumerate(trajectory.times_s[:samples]):
            t_ns = T0_NS + int(round(t_s * 1e9))
            names, positions = list(trajectory.joint_names), trajectory.positions[k].copy()
            for part_names, part_positions in (edit(k, names, positions) if edit else [(names, positions)]):
                bag.write_joint_states(t_ns, part_names, part_positions)
            pose = trajectory.base_poses[k].copy()
            bag.write_base_pose(t_ns, base_edit(k, pose) if base_edit else pose)
    return path


def analyze(capsys, *args: str) -> tuple[int, dict | None, str]:
    """``task-recognition analyze ARGS --json`` in process: (exit code, report or None, stderr)."""
    code = cli.main(["analyze", *args, "--json"])
    out, err = capsys.readouterr()
    return code, (json.loads(out) if code == 0 else None), err


def truth_names(motion) -> list[str]:
    return sorted(t["name"] for t in motion[1]["tasks"])


def assert_one_line(code: int, err: str, *fragments: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_a_moving_joint_missing_or_renamed_is_refused_naming_it(tmp_path, motion, capsys):
    """Holding a missing joint at its reference value would explain another motion: refused, joint named."""
    moving = motion[2]

    def drop(k, names, positions):
        keep = [i for i, n in enumerate(names) if n != moving]
        return [([names[i] for i in keep], positions[keep])]

    def rename(k, names, positions):
        return [([n if n != moving else "l_elbow" for n in names], positions)]

    code, _, err = analyze(capsys, str(write_bag(tmp_path / "missing", motion, drop)))
    assert_one_line(code, err, moving, "no positions")
    code, _, err = analyze(capsys, str(write_bag(tmp_path / "renamed", motion, rename)))
    assert_one_line(code, err, moving, "l_elbow")


def test_a_duplicated_joint_is_taken_once_when_equal_and_refused_when_it_differs(tmp_path, motion, capsys):
    """dict(zip) used to keep the last copy: an equal copy is taken once (and said), a different one makes every
    sample ambiguous: refused."""
    moving = motion[2]
    j = motion[0].joint_names.index(moving)

    def same(k, names, positions):
        return [(names + [moving], np.append(positions, positions[j]))]

    def other(k, names, positions):
        return [(names + [moving], np.append(positions, motion[0].positions[0, j] + 0.1))]

    code, report, err = analyze(capsys, str(write_bag(tmp_path / "same", motion, same)))
    assert code == 0, err
    assert sorted(t["name"] for t in report["tasks"]) == truth_names(motion)
    assert any("duplicate" in w and moving in w for w in report["warnings"])
    code, _, err = analyze(capsys, str(write_bag(tmp_path / "other", motion, other)))
    assert_one_line(code, err, moving, "given twice")


def test_a_joint_state_split_over_two_publishers_is_merged_by_stamp(tmp_path, motion, capsys):
    """Legs + torso in one message, arms + head in another (arriving out of order every other stamp): every sample
    is assembled, the set is right and nothing needed repair."""
    def split(k, names, positions):
        legs = [i for i, n in enumerate(names) if n.startswith(("leg", "torso"))]
        rest = [i for i in range(len(names)) if i not in legs]
        parts = [([names[i] for i in legs], positions[legs]), ([names[i] for i in rest], positions[rest])]
        return parts[::-1] if k % 2 else parts

    path = write_bag(tmp_path / "split", motion, split)
    assert read_trajectory(path).n_samples == motion[0].n_samples
    code, report, err = analyze(capsys, str(path))
    assert code == 0, err
    assert sorted(t["name"] for t in report["tasks"]) == truth_names(motion)
    assert report["warnings"] == []


def test_one_flipped_bit_is_detected_and_the_sample_dropped(tmp_path, motion, capsys):
    """One exponent bit of one position flipped (the value becomes ~1e-39): beyond the joint's velocity limit
    from both neighbours, so the sample is dropped and said; the set stays right."""
    moving = motion[2]
    j = motion[0].joint_names.index(moving)

    def flip(k, names, positions):
        if k == 300:
            raw = bytearray(np.float64(positions[j]).tobytes())
            raw[7] ^= 0x08
            positions = positions.copy()
            positions[j] = np.frombuffer(bytes(raw))[0]
        return [(names, positions)]

    code, report, err = analyze(capsys, str(write_bag(tmp_path / "flip", motion, flip)))
    assert code == 0, err
    assert sorted(t["name"] for t in report["tasks"]) == truth_names(motion)
    assert any("joint samples dropped" in w and moving in w and "t=1.500 s" in w for w in report["warnings"])


@pytest.mark.parametrize("damage", ["offset_0.5m", "nan_position"])
def test_one_bad_base_pose_is_detected_and_its_sample_dropped(tmp_path, motion, capsys, damage):
    """A base pose 0.5 m off (100 m/s from its neighbours) or with a NaN position: dropped with its joint sample,
    both said; the set stays right."""
    def edit(k, pose):
        if k != 300:
            return pose
        return pose + np.r_[0.5, 0, 0, 0, 0, 0, 0] if damage == "offset_0.5m" else np.r_[np.nan, pose[1:]]

    code, report, err = analyze(capsys, str(write_bag(tmp_path / damage, motion, base_edit=edit)))
    assert code == 0, err
    assert sorted(t["name"] for t in report["tasks"]) == truth_names(motion)
    assert any("base poses dropped" in w and "t=1.500 s" in w for w in report["warnings"]), report["warnings"]
    assert any("no base pose of the same stamp" in w for w in report["warnings"])


@pytest.mark.parametrize("samples", [40, 100])
def test_short_exact_motions_are_not_taken_for_noisy_data(tmp_path, motion, capsys, samples):
    """The first 40 or 100 samples of the 2b motion (after its rest lead-in) are still exact data: the quintic
    noise estimate does not read the curvature as noise (the cubic one did, and found an extra `chest`)."""
    trajectory = motion[0]
    onset = int(np.argmax(np.any(trajectory.positions != trajectory.positions[0], axis=1))) - 1
    short = (trajectory.slice(onset), *motion[1:])
    code, report, err = analyze(capsys, str(write_bag(tmp_path / "short", short, samples=samples)))
    assert code == 0, err
    assert sorted(t["name"] for t in report["tasks"]) == truth_names(motion)


@pytest.mark.parametrize("args, fragments", [
    (["--topic", "/base_pose"], ["--topic /base_pose", "geometry_msgs/msg/PoseStamped", "/joint_states"]),
    (["--base-topic", "/joint_states"], ["--base-topic /joint_states", "sensor_msgs/msg/JointState"]),
    (["--topic", "/ground_truth"], ["std_msgs/msg/String"]),
])
def test_a_topic_of_another_type_is_one_line(capsys, args, fragments):
    code, _, err = analyze(capsys, str(SOURCE), *args)
    assert_one_line(code, err, *fragments)


def test_joint_states_of_another_type_in_the_bag_is_one_line(tmp_path, capsys):
    """A bag whose /joint_states is a std_msgs/String."""
    string = typestore().types["std_msgs/msg/String"]
    with BagWriter(tmp_path / "bag") as bag:
        for k in range(5):
            bag.write("/joint_states", "std_msgs/msg/String", T0_NS + k, string(data="x"))
    code, _, err = analyze(capsys, str(tmp_path / "bag"))
    assert_one_line(code, err, "/joint_states", "std_msgs/msg/String", "no sensor_msgs/msg/JointState")


def test_calibrate_on_a_topic_of_another_type_is_one_line(capsys):
    code = cli.main(["calibrate", str(REPO / "bags/paper_mocap/motion_2a"), "--topic", "/joint_states",
                     "--out", "/nonexistent/never_written.yaml"])
    assert_one_line(code, capsys.readouterr().err, "--topic /joint_states", "geometry_msgs/msg/PoseArray",
                    "/mocap/bodies")


def test_record_with_a_gain_the_sampled_stack_cannot_follow_is_one_line_exit_2(tmp_path):
    """Gain 1e6 at 200 Hz used to end in numpy's LinAlgError (and record exited 1 where everything exits 2)."""
    for name in ("robot.yaml", "task_pool.yaml"):
        shutil.copy(REPO / "config" / name, tmp_path / name)
    text = (REPO / "config" / "scenarios.yaml").read_text().replace("gain: 2.2,", "gain: 1e6,")
    (tmp_path / "scenarios.yaml").write_text(text)
    done = subprocess.run([sys.executable, "-m", "sot_sim.record_all", "2a", "--out", str(tmp_path / "out"),
                           "--scenarios-file", str(tmp_path / "scenarios.yaml")],
                          capture_output=True, text=True, timeout=120)
    assert_one_line(done.returncode, done.stderr, "scenario 2a", "1e+06", "diverges")
    assert not (tmp_path / "out").exists()


def damage_at(source: Path, path: Path, fraction: float = 0.35) -> Path:
    """A copy of bag ``source`` with 4 KiB zeroed at ``fraction`` of its mcap file (metadata intact)."""
    shutil.copytree(source, path)
    mcap = next(path.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    k = int(len(data) * fraction)
    data[k:k + 4096] = bytes(4096)
    mcap.write_bytes(bytes(data))
    return path


def test_a_damaged_bag_is_refused_and_salvaged_on_request_past_the_damaged_chunk(tmp_path, motion, capsys):
    """Zeroed at 35 %: the chunk CRC fails, the bag is refused naming the damage; with --salvage the damaged chunk
    is skipped, reading goes on after it, and the warnings say what was skipped and how much was read."""
    bag = damage_at(write_bag(tmp_path / "whole", motion), tmp_path / "damaged")
    code, _, err = analyze(capsys, str(bag))
    assert_one_line(code, err, "checksum", "/joint_states", "--salvage")
    code, report, err = analyze(capsys, str(bag), "--salvage")
    assert code == 0, err
    assert any("damaged chunk(s)" in w and "skipped" in w for w in report["warnings"]), report["warnings"]
    assert any("salvaged" in w and "of 701 messages" in w for w in report["warnings"]), report["warnings"]
    assert 300 < report["samples"] < 650  # the chunks after the damaged one were read


def test_a_truncated_mcap_without_footer_is_refused_and_salvaged_up_to_its_end(tmp_path, motion, capsys):
    """Cut at 60 % (no summary, no footer: the reader cannot open it): refused in one line; with --salvage the
    records are read in sequence up to where the file ends, and the warnings say so and how much was read."""
    bag = shutil.copytree(write_bag(tmp_path / "whole", motion), tmp_path / "truncated")
    mcap = next(bag.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: int(mcap.stat().st_size * 0.6)])
    code, _, err = analyze(capsys, str(bag))
    assert_one_line(code, err, "cannot open", str(bag))
    code, report, err = analyze(capsys, str(bag), "--salvage")
    assert code == 0, err
    assert any("truncated" in w for w in report["warnings"]), report["warnings"]
    salvaged = next(w for w in report["warnings"] if "salvaged" in w)
    read = int(re.search(r"/joint_states: (\d+) of 701 messages", salvaged).group(1))
    # the complete chunks of the first 60 % (the chunk cut by the end is lost: its CRC cannot be checked)
    assert 150 < read < 450, salvaged


def test_a_damaged_sqlite_bag_is_salvaged_past_the_damaged_page(tmp_path, motion, capsys):
    """One page of the sqlite3 file overwritten at 35 %: refused in one line; with --salvage the rows on the
    damaged page are skipped and counted, and reading goes on after it (not only up to the first damage)."""
    trajectory, truth, _ = motion
    bag = tmp_path / "sqlite"
    with BagWriter(bag, storage="sqlite3") as writer:
        writer.write_ground_truth(T0_NS, truth)
        writer.write_trajectory(trajectory, T0_NS)
    db3 = next(bag.glob("*.db3"))
    data = bytearray(db3.read_bytes())
    k = int(len(data) * 0.35) // 4096 * 4096  # sqlite's page size
    data[k:k + 4096] = b"\xa5" * 4096
    db3.write_bytes(bytes(data))
    code, _, err = analyze(capsys, str(bag))
    assert_one_line(code, err, str(bag), "malformed")
    code, report, err = analyze(capsys, str(bag), "--salvage")
    assert code == 0, err
    assert any("damaged pages skipped" in w for w in report["warnings"]), report["warnings"]
    salvaged = next(w for w in report["warnings"] if "salvaged" in w)
    read = int(re.search(r"/joint_states: (\d+) of 701 messages", salvaged).group(1))
    assert 650 < read < 701, salvaged  # everything but the rows of the damaged page


def test_a_bag_whose_metadata_counts_more_messages_than_it_holds_is_refused(tmp_path, motion, capsys):
    """Messages lost without a CRC to tell (e.g. a bag cut and re-indexed): the counts against metadata.yaml."""
    bag = write_bag(tmp_path / "bag", motion)
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("message_count: 701", "message_count: 800", 1))
    code, _, err = analyze(capsys, str(bag))
    assert_one_line(code, err, "damaged", "701 of 800 messages", "--salvage")


def test_bags_are_written_with_crcs_qos_profiles_and_the_ros_distro(tmp_path, motion):
    """Every chunk, the data section and the summary carry a CRC; ground truth is offered transient_local (so
    `ros2 bag play` latches it), the streams volatile; metadata.yaml says jazzy."""
    import yaml
    from mcap.reader import make_reader
    from mcap.records import Chunk, DataEnd, Footer
    from mcap.stream_reader import StreamReader

    bag = write_bag(tmp_path / "bag", motion)
    with next(bag.glob("*.mcap")).open("rb") as stream:
        records = []
        for record in StreamReader(stream, emit_chunks=True).records:
            records.append(record)
            if isinstance(record, Footer):
                break
        assert make_reader(stream).get_summary() is not None
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert len(chunks) >= 2 and all(c.uncompressed_crc != 0 for c in chunks)
    assert next(r for r in records if isinstance(r, DataEnd)).data_section_crc != 0
    assert next(r for r in records if isinstance(r, Footer)).summary_crc != 0
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "jazzy"
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"] for t in info["topics_with_message_count"]}
    assert qos["/ground_truth"][0]["durability"] == "transient_local"
    assert qos["/joint_states"][0]["durability"] == "volatile" and qos["/joint_states"][0]["reliability"] == "reliable"
