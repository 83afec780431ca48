"""rosbag2 recordings of robot motions, written and read with rosbags (no ROS installation needed).

Topics (absolute names in bags):

* ``/joint_states`` — ``sensor_msgs/msg/JointState``: actuated joints by name, position [rad], velocity [rad/s];
* ``/base_pose`` — ``geometry_msgs/msg/PoseStamped``: the free-flyer placement in ``world``;
* ``/ground_truth`` — ``std_msgs/msg/String``: JSON of the executed task set (simulated motions only);
* any other topic through :meth:`~task_recognition.bag_writer.BagWriter.write` (e.g. ``/mocap/bodies``, ``geometry_msgs/msg/PoseArray``).

Sample times come from the header stamps, which are also the bag's record times, so that a bag written twice
from the same data is byte-identical (mcap default; sqlite3 on request). mcap files are written by the ``mcap``
library with CRCs of every chunk, of the data section and of the summary (rosbags' own mcap writer leaves them
0, so damage could not be detected), in chunks of :data:`~task_recognition.bag_format.CHUNK_SIZE` bytes; each
topic records the QoS it is offered with (``offered_qos_profiles``: ``ground_truth`` transient_local, so that
``ros2 bag play`` latches it) and the metadata says ``ros_distro: jazzy``. Every failure to read or write is a
one-line :class:`~task_recognition.errors.BagError` naming the bag and what is wrong.

Modules: :mod:`~task_recognition.bag_format` (topics, types, type store), :mod:`~task_recognition.bag_writer`
(:class:`~task_recognition.bag_writer.BagWriter`), :mod:`~task_recognition.bag_reader` (one bag opened, one-line
errors), :mod:`~task_recognition.bag_salvage` (what is readable of a damaged bag); this module reads the
recordings: trajectories (:func:`read_trajectory`, :class:`SampleStream`) and the ground truth.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from .bag_format import (BASE_POSE_TOPIC, GROUND_TRUTH_TOPIC, JOINT_STATE_TYPE, JOINT_STATES_TOPIC,
                         POSE_STAMPED_TYPE, TopicInfo, absolute_topic)
from .bag_reader import BagReader
from .errors import BagError, TaskRecognitionError, TrajectoryError
from .joint_samples import JointStateAssembler, RepairLog, SpikeFilter, base_step_check, finite_pose, joint_step_check
from .messages import pose_to_xyzquat, stamp_to_ns
from .trajectory import JointTrajectory

def open_bag(path: str | Path) -> BagReader:
    """A context manager giving ``.topics()`` and ``.messages(topic)`` of the bag at ``path``."""
    return BagReader(path)


def list_topics(path: str | Path) -> list[TopicInfo]:
    """Topics of the bag at ``path`` with their types and message counts."""
    with BagReader(path) as reader:
        return reader.topics()


def read_messages(path: str | Path, topic: str) -> list[tuple[int, Any]]:
    """Every ``(record time [ns], message)`` of ``topic`` (generic access, e.g. ``/mocap/bodies``)."""
    with BagReader(path) as reader:
        return list(reader.messages(topic))


def read_ground_truth(path: str | Path, topic: str = GROUND_TRUTH_TOPIC, salvage: bool = False) -> dict[str, Any] | None:
    """The JSON ground truth of a simulated motion (last message of ``topic``), or None if the bag has none
    (or, with ``salvage``, if it is not readable)."""
    with BagReader(path, salvage=salvage) as reader:
        last = None
        if absolute_topic(topic) in {t.name for t in reader.topics()}:
            for _, message, _ in reader.deserialized([absolute_topic(topic)], salvage=salvage):
                last = message
    if last is None:
        return None
    try:
        doc = json.loads(last.data)
    except ValueError as err:
        msg = f"bag {path}: {absolute_topic(topic)} does not hold JSON ({err})"
        raise BagError(msg) from err
    if not isinstance(doc, dict):
        msg = f"bag {path}: {absolute_topic(topic)} holds {type(doc).__name__}, expected a JSON object"
        raise BagError(msg)
    return doc


def read_trajectory(
    path: str | Path, topic: str = JOINT_STATES_TOPIC, base_topic: str | None = BASE_POSE_TOPIC,
    robot_joints: Sequence[str] | None = None, velocity_limits: Mapping[str, float] | None = None,
    salvage: bool = False,
) -> JointTrajectory:
    """The joint trajectory of a bag: one sample per header stamp, positions by name, base poses per stamp.

    ``times_s`` are the header stamps relative to the first one (the first sample is at 0 s). The columns are the
    joints named in the first messages (only those of ``robot_joints`` when given); ``velocity_limits`` (joint
    name → rad/s, e.g. from :meth:`RobotModel.velocity_limits`) enables the spike filters of joints and base. Messages are assembled and cleaned by
    :mod:`task_recognition.joint_samples`: what was repaired or dropped is in the trajectory's ``warnings``.

    Base poses are used when ``base_topic`` is present: joint samples without a base pose of the same stamp are
    dropped (and counted) if they are a few; if most have none, the trajectory has no base poses (the support
    foot then defines the base, see :func:`~task_recognition.trajectory.to_configurations`) and says so.
    """
    path = Path(path)
    stream = SampleStream(path, topic, base_topic, robot_joints, velocity_limits, salvage)
    stamps: list[int] = []
    rows: list[np.ndarray] = []
    base_by_stamp: dict[int, np.ndarray] = {}
    for kind, stamp_ns, value in stream:
        if kind == "joints":
            stamps.append(stamp_ns)
            rows.append(value)
        else:
            base_by_stamp[stamp_ns] = value
    stream.check_usable(len(stamps))
    stamp_array, positions, base = pair_base_poses(np.asarray(stamps, dtype=np.int64), np.asarray(rows, dtype=float),
                                                   base_by_stamp, stream.log, stream.base_topic)
    times_s = (stamp_array - stamp_array[0]).astype(float) * 1e-9  # exact to the ns, whatever the epoch
    try:
        return JointTrajectory(times_s, stream.joints, positions, base, source=f"bag {path}",
                               warnings=stream.log.warnings(), unknown_names=stream.unknown_names)
    except TaskRecognitionError as err:
        raise BagError(str(err)) from err


def pair_base_poses(stamps_ns: np.ndarray, positions: np.ndarray, base_by_stamp: Mapping[int, np.ndarray],
                    log: RepairLog, base_topic: str | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Joint samples with the base pose of their stamp: ``(stamps, positions, base poses or None)``.

    Samples without a pose of their stamp are dropped (and counted in ``log``) when they are at most
    :data:`MAX_BASELESS_SHARE` of them; beyond that no base pose is used (the support foot then defines the
    base) and ``log`` says so. No pose is ever borrowed from another stamp."""
    if not base_by_stamp:
        return stamps_ns, positions, None
    has = np.array([int(s) in base_by_stamp for s in stamps_ns], dtype=bool)
    missing = int((~has).sum())
    if missing > MAX_BASELESS_SHARE * stamps_ns.size or has.sum() < 3:
        log.add(f"base poses of {base_topic} not used: {missing} of {stamps_ns.size} joint samples have none of "
                "the same stamp (base reconstructed from the support foot)")
        return stamps_ns, positions, None
    if missing:
        first = float((stamps_ns[~has][0] - stamps_ns[0]) * 1e-9)
        log.add(f"samples dropped: no base pose of the same stamp on {base_topic}", first, count=missing)
        stamps_ns, positions = stamps_ns[has], positions[has]
    return stamps_ns, positions, np.array([base_by_stamp[int(s)] for s in stamps_ns])


MIN_USABLE_SHARE = 0.5  # fewer usable samples than this share of the stamps: the recording is refused
MAX_BASELESS_SHARE = 0.05  # joint samples without a base pose are dropped up to this share, else no base is used


class SampleStream:
    """The cleaned samples of a bag's JointState topic and base-pose topic, streamed in record order.

    Iterating yields ``("joints", stamp [ns], positions (n,))`` and ``("base", stamp [ns], [x, y, z, qx, qy,
    qz, qw])``; memory stays bounded whatever the bag's length (a few messages of look-ahead). ``joints``
    (the column names: the joints of the first messages, among ``robot_joints`` if given) is known after the
    first samples; ``log`` holds what was repaired or dropped, and the
    message counts are compared with the bag's metadata at the end: a bag that holds fewer messages than it
    says is a :class:`BagError`, or with ``salvage`` a warning saying how much was read.
    """

    def __init__(self, path: Path, topic: str, base_topic: str | None, robot_joints: Sequence[str] | None = None,
                 velocity_limits: Mapping[str, float] | None = None, salvage: bool = False) -> None:
        self.path = Path(path)
        self.topic = absolute_topic(topic)
        self.base_topic = absolute_topic(base_topic) if base_topic else None
        self.log = RepairLog(f"bag {self.path}")
        self.robot_joints = None if robot_joints is None else list(robot_joints)
        self._joints: list[str] | None = None
        self.velocity_limits = velocity_limits
        self.salvage = salvage
        self.read_counts: dict[str, int] = {}
        self.stamps = 0  # JointState stamps seen (usable or not)
        self._assembler: JointStateAssembler | None = None
        self.expected_counts: dict[str, int] = {}

    @property
    def joints(self) -> list[str]:
        return list(self._joints or [])

    @property
    def unknown_names(self) -> list[str]:
        """JointState names seen so far that are not joints of the robot (ignored)."""
        return list(self._assembler.ignored) if self._assembler is not None else []

    def __iter__(self) -> Iterator[tuple[str, int, np.ndarray]]:
        with BagReader(self.path, salvage=self.salvage) as reader:
            types = {t.name: t for t in reader.topics()}
            reader.require(self.topic, JOINT_STATE_TYPE, "--topic")
            wanted = [self.topic]
            if self.base_topic and self.base_topic in types:
                reader.require(self.base_topic, POSE_STAMPED_TYPE, "--base-topic")
                wanted.append(self.base_topic)
            self.expected_counts = {name: types[name].count for name in wanted}
            self.read_counts = dict.fromkeys(wanted, 0)
            yield from self._samples(reader, wanted)
        self._check_counts()

    def _samples(self, reader: BagReader, wanted: list[str]) -> Iterator[tuple[str, int, np.ndarray]]:
        source = f"bag {self.path}"
        assembler = self._assembler = JointStateAssembler(None, self.log, among=self.robot_joints)
        base_filter = None if self.velocity_limits is None else \
            SpikeFilter(base_step_check, self.log, "base poses", f"{source}: {self.base_topic}")
        joint_filter: SpikeFilter | None = None
        record_time: dict[str, bool] = {}  # per topic: header stamps are 0, record times stand in for them
        t0_ns: int | None = None

        def joint_samples(samples: list[tuple[int, np.ndarray]]) -> Iterator[tuple[str, int, np.ndarray]]:
            nonlocal joint_filter
            for stamp_ns, row in samples:
                if self._joints is None:
                    self._joints = list(assembler.joints)
                if joint_filter is None and self.velocity_limits is not None:
                    joint_filter = SpikeFilter(joint_step_check(self._limits(), self.joints), self.log,
                                               "joint samples", f"{source}: {self.topic}", t0_ns)
                for stamp, value in [(stamp_ns, row)] if joint_filter is None else joint_filter.add(stamp_ns, row):
                    yield "joints", stamp, value

        try:
            for topic, message, t_ns in reader.deserialized(wanted, salvage=self.salvage, log=self.log):
                self.read_counts[topic] += 1
                stamp = stamp_to_ns(message.header.stamp)
                if record_time.setdefault(topic, stamp == 0):
                    if stamp == 0 and self.read_counts[topic] == 1:
                        self.log.add(f"{topic}: header stamps are 0, record times used instead")
                    stamp = int(t_ns)
                if t0_ns is None:
                    t0_ns = assembler.t0_ns = stamp
                    if base_filter is not None:
                        base_filter.t0_ns = stamp
                if topic == self.topic:
                    yield from joint_samples(assembler.add(stamp, message.name, message.position))
                    continue
                pose = pose_to_xyzquat(message.pose)
                if not finite_pose(pose):
                    self.log.add(f"base poses dropped: non-finite value or zero quaternion on {topic}",
                                 (stamp - t0_ns) * 1e-9)
                    continue
                for stamp_ns, value in [(stamp, pose)] if base_filter is None else base_filter.add(stamp, pose):
                    yield "base", stamp_ns, value
            yield from joint_samples(assembler.flush())
            for stamp, value in [] if joint_filter is None else joint_filter.flush():
                yield "joints", stamp, value
            for stamp, value in [] if base_filter is None else base_filter.flush():
                yield "base", stamp, value
        except TrajectoryError as err:
            raise BagError(str(err)) from err
        if self._joints is None:
            self._joints = list(assembler.joints or [])
        self.stamps = assembler.stamps

    def check_usable(self, samples: int) -> None:
        """Refuse the recording (one-line BagError) when fewer than :data:`MIN_USABLE_SHARE` of its stamps gave
        a usable sample: what is left would not be the recorded motion."""
        if not samples or samples < MIN_USABLE_SHARE * self.stamps:
            msg = (f"bag {self.path}: {samples} of {self.stamps} samples of {self.topic} usable "
                   f"({self.log.main_reason()})")
            raise BagError(msg)

    def _limits(self) -> np.ndarray:
        return np.array([float(self.velocity_limits.get(name, np.inf)) for name in self.joints])

    def _check_counts(self) -> None:
        """Compare the messages read with the counts of the bag's metadata (a damaged bag holds fewer)."""
        short = {t: (self.read_counts[t], n) for t, n in self.expected_counts.items() if self.read_counts[t] < n}
        if not short:
            return
        text = ", ".join(f"{t}: {got} of {n} messages ({got / n:.0%})" for t, (got, n) in short.items())
        if not self.salvage:
            msg = f"bag {self.path}: damaged, readable {text}; --salvage analyses what is readable"
            raise BagError(msg)
        self.log.add(f"salvaged {text}")
