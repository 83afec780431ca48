"""rosbag2 I/O of task_recognition.bag: round trips in both storages, reproducibility, one-line errors."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from task_recognition.bag import list_topics, read_ground_truth, read_messages, read_trajectory
from task_recognition.bag_writer import BagWriter
from task_recognition.errors import BagError

T0_NS = 1_700_000_000_000_000_000
NAMES = ["joint_a", "joint_b", "joint_c"]


def _samples(count: int = 6):
    rng = np.random.default_rng(0)
    stamps = [T0_NS + k * 5_000_000 for k in range(count)]
    positions = rng.normal(size=(count, len(NAMES)))
    velocities = rng.normal(size=(count, len(NAMES)))
    quat = rng.normal(size=(count, 4))
    base = np.hstack([rng.normal(size=(count, 3)), quat / np.linalg.norm(quat, axis=1, keepdims=True)])
    return stamps, positions, velocities, base


def _write(path: Path, storage: str, shuffle_names: bool = False) -> None:
    stamps, positions, velocities, base = _samples()
    with BagWriter(path, storage=storage) as bag:
        bag.write_ground_truth(stamps[0], {"scenario": "t", "tasks": [{"name": "com", "order": 1}]})
        for k, t_ns in enumerate(stamps):
            order = [2, 0, 1] if shuffle_names and k % 2 else [0, 1, 2]
            bag.write_joint_states(t_ns, [NAMES[i] for i in order], positions[k, order], velocities[k, order])
            bag.write_base_pose(t_ns, base[k])


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip_keeps_samples_names_stamps_and_base(tmp_path: Path, storage: str) -> None:
    """What is written (any joint order per message) is read back: same stamps, names, positions, base, truth."""
    path = tmp_path / f"bag_{storage}"
    _write(path, storage, shuffle_names=True)
    stamps, positions, _, base = _samples()
    traj = read_trajectory(path)
    assert traj.joint_names == NAMES
    np.testing.assert_allclose(traj.times_s, (np.array(stamps) - stamps[0]) * 1e-9, atol=1e-12)
    np.testing.assert_array_equal(traj.positions, positions)
    np.testing.assert_array_equal(traj.base_poses, base)
    assert read_ground_truth(path) == {"scenario": "t", "tasks": [{"name": "com", "order": 1}]}
    topics = {t.name: (t.msgtype, t.count) for t in list_topics(path)}
    assert topics == {
        "/joint_states": ("sensor_msgs/msg/JointState", 6),
        "/base_pose": ("geometry_msgs/msg/PoseStamped", 6),
        "/ground_truth": ("std_msgs/msg/String", 1),
    }
    record_times = [t for t, _ in read_messages(path, "/joint_states")]
    assert record_times == stamps  # record time == header stamp: what makes bags reproducible


def test_bag_without_base_or_ground_truth_reads_as_none(tmp_path: Path) -> None:
    """A joint_states-only bag gives a trajectory without base poses and no ground truth."""
    path = tmp_path / "joints_only"
    with BagWriter(path) as bag:
        for k in range(3):
            bag.write_joint_states(T0_NS + k, NAMES, np.zeros(3))
    assert read_trajectory(path).base_poses is None
    assert read_ground_truth(path) is None


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_writing_the_same_data_twice_gives_identical_files(tmp_path: Path, storage: str) -> None:
    """Bags are bit-for-bit reproducible (no wall-clock time is embedded)."""
    digests = []
    for run in ("one", "two"):
        path = tmp_path / run / "bag"
        _write(path, storage)
        digests.append({f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in path.iterdir()})
    assert digests[0] == digests[1]


def _truncated_mcap(tmp_path: Path) -> Path:
    path = tmp_path / "truncated"
    _write(path, "mcap")
    data_file = next(path.glob("*.mcap"))
    data_file.write_bytes(data_file.read_bytes()[: data_file.stat().st_size // 2])
    return path


def _no_metadata(tmp_path: Path) -> Path:
    path = tmp_path / "no_metadata"
    _write(path, "mcap")
    (path / "metadata.yaml").unlink()
    return path


def _not_a_bag(tmp_path: Path) -> Path:
    path = tmp_path / "not_a_bag.mcap"
    path.write_text("this is not a bag\n")
    return path


def _garbage_metadata(tmp_path: Path) -> Path:
    path = tmp_path / "garbage_metadata"
    _write(path, "sqlite3")
    (path / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9, storage_identifier: [1, 2\n")
    return path


def _missing(tmp_path: Path) -> Path:
    return tmp_path / "does_not_exist"


@pytest.mark.parametrize("damage", [_truncated_mcap, _no_metadata, _not_a_bag, _garbage_metadata, _missing])
def test_damaged_bag_is_one_line_bag_error_naming_the_path(tmp_path: Path, damage) -> None:
    """Any damage surfaces as a BagError whose single-line message names the bag."""
    path = damage(tmp_path)
    with pytest.raises(BagError) as info:
        read_trajectory(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message


def test_missing_topic_is_bag_error_listing_the_topics(tmp_path: Path) -> None:
    """Asking for a topic the bag lacks names the topic and what the bag has."""
    path = tmp_path / "bag"
    _write(path, "mcap")
    with pytest.raises(BagError, match=r"no topic /mocap/bodies .*/joint_states"):
        read_trajectory(path, topic="mocap/bodies")


def test_writer_refuses_existing_path_and_unknown_storage(tmp_path: Path) -> None:
    """Writing over an existing bag, or to an unknown storage, is a BagError (overwrite=True replaces)."""
    path = tmp_path / "bag"
    _write(path, "mcap")
    with pytest.raises(BagError, match="already exists"):
        _write(path, "mcap")
    with pytest.raises(BagError, match="unknown storage"):
        BagWriter(tmp_path / "other", storage="rosbag1")
    with BagWriter(path, overwrite=True) as bag:
        bag.write_joint_states(T0_NS, NAMES, np.ones(3))
    assert read_trajectory(path).n_samples == 1
