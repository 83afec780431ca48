"""Properties of the bag-reading boundary (hypothesis): whatever the layout of the JointState messages, the
samples read are the samples recorded; whatever bytes of a bag are damaged, what is read is either refused
(one-line BagError) or made only of recorded samples, never a changed value passed on as data."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from task_recognition.bag import read_trajectory
from task_recognition.bag_writer import BagWriter
from task_recognition.errors import BagError

T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 5_000_000
NAMES = [f"joint_{k}" for k in range(6)]
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def samples(count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(scale=0.01, size=(count, len(NAMES))), axis=0)


@st.composite
def layouts(draw):
    """Per stamp: a partition of the joints into 1–3 messages, each in its own order; messages of consecutive
    stamps may be interleaved (the second part of stamp k after the first part of stamp k+1)."""
    count = draw(st.integers(min_value=3, max_value=25))
    plan = []
    for _ in range(count):
        parts = draw(st.integers(min_value=1, max_value=3))
        owner = draw(st.lists(st.integers(min_value=0, max_value=parts - 1), min_size=len(NAMES), max_size=len(NAMES)))
        groups = [[j for j in range(len(NAMES)) if owner[j] == p] for p in range(parts)]
        groups = [draw(st.permutations(g)) for g in groups if g]
        plan.append(groups)
    delay = draw(st.lists(st.booleans(), min_size=count, max_size=count))
    return plan, delay, draw(st.integers(min_value=0, max_value=2**16))


@SETTINGS
@given(layouts())
def test_split_reordered_and_interleaved_messages_read_back_as_the_recorded_samples(layout):
    plan, delay, seed = layout
    values = samples(len(plan), seed)
    messages = []  # (order key, stamp, names, positions)
    for k, groups in enumerate(plan):
        for p, group in enumerate(groups):
            late = delay[k] and p == len(groups) - 1 and len(groups) > 1
            messages.append((k + (1.5 if late else 0.0) + p * 1e-3, T0_NS + k * PERIOD_NS,
                             [NAMES[j] for j in group], values[k, list(group)]))
    messages.sort(key=lambda m: m[0])
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bag"
        with BagWriter(path) as bag:
            for _, t_ns, names, positions in messages:
                bag.write_joint_states(t_ns, names, positions)
        trajectory = read_trajectory(path)
    order = [trajectory.joint_names.index(n) for n in NAMES]
    np.testing.assert_array_equal(trajectory.positions[:, order], values)
    np.testing.assert_array_equal(trajectory.times_s, np.arange(len(plan)) * PERIOD_NS * 1e-9)
    assert trajectory.warnings == []


@SETTINGS
@given(st.floats(min_value=0.0, max_value=0.999), st.integers(min_value=1, max_value=64),
       st.integers(min_value=1, max_value=255), st.booleans())
def test_damaged_bytes_are_refused_or_leave_only_recorded_samples(where, length, xor, salvage):
    """Any run of bytes of the mcap file XOR-ed: read_trajectory raises a BagError, or returns samples that are
    all recorded samples at their recorded stamps; when samples are missing, a warning says so."""
    values = samples(40, 7)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bag"
        with BagWriter(path) as bag:
            for k in range(len(values)):
                bag.write_joint_states(T0_NS + k * PERIOD_NS, NAMES, values[k])
        mcap = next(path.glob("*.mcap"))
        data = bytearray(mcap.read_bytes())
        start = int(where * len(data))
        for i in range(start, min(len(data), start + length)):
            data[i] ^= xor
        mcap.write_bytes(bytes(data))
        try:
            trajectory = read_trajectory(path, salvage=salvage)
        except BagError as err:
            assert "\n" not in str(err) and str(path) in str(err)
            return
    index = np.rint(trajectory.times_s / (PERIOD_NS * 1e-9)).astype(int) + 0
    first = None
    for row, t_s in zip(trajectory.positions, trajectory.times_s):
        # the first sample read may not be the first recorded: find it by value
        match = np.flatnonzero(np.all(values == row[[trajectory.joint_names.index(n) for n in NAMES]], axis=1))
        assert match.size == 1, "a sample that was never recorded"
        first = match[0] if first is None else first
        assert np.isclose(t_s, (match[0] - first) * PERIOD_NS * 1e-9)
    if trajectory.n_samples < len(values):
        assert trajectory.warnings, "samples missing without a warning"
    assert index.size == trajectory.n_samples
