"""The scenarios of the simulated stack of tasks: the paper's Table I motions, identifiability, random stacks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from task_recognition.configuration import Configuration
from task_recognition.errors import ConfigError
from task_recognition.pool import TaskPool

from sot_sim.scenarios import (GAIN_RANGE, Scenario, ScenarioSet, TargetKind, TargetSpec, TaskSpec, identifiable_tasks,
                               load_scenarios, random_scenarios, simulate_scenario)

TABLE_I = {  # the paper's Table I, in priority order
    "1": ["right_grab", "left_grab", "gaze", "com", "two_feet"],
    "2a": ["right_grab", "com", "two_feet"],
    "2b": ["left_grab", "right_grab", "com", "two_feet"],
    "3a": ["gaze", "right_grab", "com", "two_feet"],
    "3b": ["gaze", "right_screw", "com", "two_feet"],
    "4a": ["gaze", "com", "two_feet"],
    "4b": ["left_screw", "com", "two_feet"],
    "5a": ["right_grab", "gaze", "com", "two_feet"],
    "5b": ["right_grab", "chest", "com", "two_feet"],
}
HOLD_TASKS = {"com", "two_feet", "chest"}
HANDS = {"right_grab": "gripper_right_base_link", "left_grab": "gripper_left_base_link"}


@pytest.fixture(scope="module")
def scenarios(config_dir: Path) -> ScenarioSet:
    return load_scenarios(config_dir / "scenarios.yaml")


@pytest.fixture(scope="module")
def runs(scenarios: ScenarioSet):
    pool = scenarios.load_pool()
    return pool, {sid: simulate_scenario(scenarios[sid], pool, scenarios) for sid in scenarios.ids}


def test_the_file_holds_table_one(scenarios: ScenarioSet) -> None:
    """Nine motions with the task sets of Table I; com, two_feet and chest are hold tasks, the others move with
    gains in the allowed range, not all equal."""
    assert {sid: s.task_names for sid, s in scenarios.scenarios.items()} == TABLE_I
    gains = set()
    for scenario in scenarios:
        for spec in scenario.stack:
            assert spec.hold == (spec.task in HOLD_TASKS), (scenario.id, spec.task)
            if not spec.hold:
                assert GAIN_RANGE[0] <= spec.gain <= GAIN_RANGE[1]
                gains.add(spec.gain)
    assert len(gains) >= 4


def test_paper_motions_reach_their_targets_within_the_joint_limits(runs) -> None:
    """Every task of every motion ends within 1 % of its initial error (hold tasks stay below 1e-4 throughout), no joint
    leaves its limits, and the hands move a realistic distance (≤ 45 cm)."""
    pool, by_id = runs
    robot = pool.robot
    for sid, run in by_id.items():
        assert run.result.limit_violations == [], sid
        assert run.max_limit_margin_rad(pool) > 0.02, sid
        for name, final in run.final_errors.items():
            initial = run.initial_errors[name]
            assert final <= max(0.01 * initial, 1e-5), (sid, name, initial, final)
            if name in HOLD_TASKS:
                assert np.abs(run.result.task_errors[name]).max() < 1e-4, (sid, name)  # Euler drift only
        c0, c1 = (Configuration(robot, run.result.configurations[k]) for k in (0, -1))
        for frame in HANDS.values():
            fid = robot.frame_id(frame)
            moved = np.linalg.norm(c1.frame_placement(fid).translation - c0.frame_placement(fid).translation)
            assert moved < 0.45, (sid, frame, moved)


def test_ground_truth_lists_the_stack_with_null_gains_for_hold_tasks(runs) -> None:
    """Ground truth = the stack in priority order (1 = highest), gain null exactly for hold tasks, target lists."""
    _, by_id = runs
    doc = by_id["5b"].ground_truth_dict()
    assert doc["scenario"] == "5b"
    assert [(t["name"], t["order"], t["hold"]) for t in doc["tasks"]] == [
        ("right_grab", 1, False), ("chest", 2, True), ("com", 3, True), ("two_feet", 4, True)]
    assert [t["gain"] is None for t in doc["tasks"]] == [False, True, True, True]
    assert doc["tasks"][0]["target"] == pytest.approx([0.38, -0.40, 1.02])


def test_final_of_targets_are_the_referenced_motion_final_values(runs) -> None:
    """2b's left-hand target is where the left hand ended in 2a; 4b's left-hand placement is 4a's final one;
    3b's screw puts the hand where 3a's grab ended, turned by the configured rotation."""
    pool, by_id = runs
    targets = {sid: {t.name: t.target for t in run.ground_truth} for sid, run in by_id.items()}
    np.testing.assert_allclose(targets["2b"]["left_grab"], by_id["2a"].final_values["left_grab"], atol=1e-12)
    np.testing.assert_allclose(targets["4b"]["left_screw"], by_id["4a"].final_values["left_screw"], atol=1e-12)
    screw = pin.XYZQUATToSE3(np.array(targets["3b"]["right_screw"]))
    np.testing.assert_allclose(screw.translation, by_id["3a"].final_values["right_grab"], atol=1e-12)
    grabbed = pin.XYZQUATToSE3(np.array(by_id["3a"].final_values["right_screw"]))
    angle = np.linalg.norm(pin.log3(grabbed.rotation.T @ screw.rotation))
    assert angle == pytest.approx(0.5, abs=1e-9)
    # and the ambiguous pairs do look alike: same final hand positions
    np.testing.assert_allclose(by_id["2b"].final_values["left_grab"], by_id["2a"].final_values["left_grab"], atol=2e-3)


def test_every_paper_task_is_identifiable_but_a_redundant_one_is_not(runs, pool: TaskPool) -> None:
    """Removing any task of motion 2b changes its joint trajectory; a grab below a screw of the same hand with
    the same position target and gain does not (it leaves no trace: non-identifiable)."""
    _, by_id = runs
    checks = identifiable_tasks(by_id["2b"], pool)
    assert [c.task for c in checks] == TABLE_I["2b"]
    assert all(c.identifiable for c in checks), checks
    redundant = Scenario("redundant", (
        TaskSpec("right_screw", 2.0, TargetSpec(TargetKind.RELATIVE, offset={"translation": [0.1, 0.0, 0.1]})),
        TaskSpec("right_grab", 2.0, TargetSpec(TargetKind.RELATIVE, offset={"translation": [0.1, 0.0, 0.1]})),
        TaskSpec("com", 2.0, TargetSpec(TargetKind.HOLD)),
    ), duration_s=0.5, rate_hz=100.0)
    run = simulate_scenario(redundant, pool)
    found = {c.task: c.identifiable for c in identifiable_tasks(run, pool)}
    assert found == {"right_screw": True, "right_grab": False, "com": True}


def test_random_scenarios_are_reproducible_feasible_and_well_formed(pool: TaskPool) -> None:
    """Same seed, same stacks; 2-6 tasks, no two on one rigid body, gains in range; they simulate within limits."""
    first = random_scenarios(seed=3, count=3, pool=pool)
    assert first == random_scenarios(seed=3, count=3, pool=pool)
    assert [s.id for s in first] == ["r000", "r001", "r002"]
    model = pool.robot.model
    for scenario in first:
        assert 2 <= len(scenario.stack) <= 6
        bodies = [model.frames[pool[n].frame_id].parentJoint for n in scenario.task_names if hasattr(pool[n], "frame_id")]
        assert len(bodies) == len(set(bodies)), scenario.task_names
        for spec in scenario.stack:
            assert spec.hold or GAIN_RANGE[0] <= spec.gain <= GAIN_RANGE[1]
        run = simulate_scenario(scenario, pool)
        assert run.result.limit_violations == []
        for spec in scenario.stack:
            assert run.final_errors[spec.task] <= max(0.05 * run.initial_errors[spec.task], 1e-4)


BAD_FILES = [
    ("unknown task", "  x: {stack: [{task: elbow, gain: 1.0, target: {hold: true}}]}", r"scenario 'x' task 'elbow': not in the task pool"),
    ("missing gain", "  x: {stack: [{task: right_grab, target: {relative: {translation: [0, 0, 0.1]}}}]}", r"scenario 'x' task 'right_grab': missing key 'gain'"),
    ("bad gain", "  x: {stack: [{task: right_grab, gain: -2, target: {hold: true}}]}", r"scenario 'x' task 'right_grab' gain: expected a positive number"),
    ("two target forms", "  x: {stack: [{task: com, target: {hold: true, absolute: [0, 0, 1]}}]}", r"scenario 'x' task 'com' target: target must be a mapping with exactly one"),
    ("unknown reference", "  x: {stack: [{task: com, gain: 1, target: {final_of: nope}}]}", r"scenario 'x' task 'com' target.final_of: no scenario 'nope'"),
    ("cycle", "  x: {stack: [{task: com, gain: 1, target: {final_of: y}}]}\n  y: {stack: [{task: com, gain: 1, target: {final_of: x}}]}", r"final_of references form a cycle"),
    ("empty stack", "  x: {stack: []}", r"scenario 'x': 'stack' must be a non-empty list"),
    ("bad joint limits", "  x: {joint_limits: stop, stack: [{task: com, target: {hold: true}}]}", r"scenario 'x' joint_limits: must be one of"),
    ("bad control rate", "  x: {control_rate_hz: 0, stack: [{task: com, target: {hold: true}}]}", r"scenario 'x' control_rate_hz: expected a positive number"),
]


@pytest.mark.parametrize("label,body,match", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_invalid_scenario_file_is_one_line_config_error(tmp_path: Path, config_dir: Path, label: str, body: str, match: str) -> None:
    """A wrong scenario file is refused at load time with one line naming the file, the scenario and the key."""
    path = tmp_path / "scenarios.yaml"
    path.write_text(f"pool: {config_dir / 'task_pool.yaml'}\nscenarios:\n{body}\n")
    with pytest.raises(ConfigError, match=match) as info:
        load_scenarios(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_target_that_does_not_fit_its_task_is_config_error(tmp_path: Path, config_dir: Path, pool: TaskPool) -> None:
    """An absolute target of the wrong size, or a gaze without its point, fails when the stack is built."""
    path = tmp_path / "scenarios.yaml"
    path.write_text(f"pool: {config_dir / 'task_pool.yaml'}\nscenarios:\n"
                    "  x: {stack: [{task: right_grab, gain: 1.0, target: {absolute: [0.1, 0.2]}}]}\n"
                    "  g: {stack: [{task: gaze, gain: 1.0, target: {hold: true}}]}\n")
    scenarios = load_scenarios(path)
    with pytest.raises(ConfigError, match=r"scenario 'x': task 'right_grab'"):
        simulate_scenario(scenarios["x"], pool, scenarios)
    with pytest.raises(ConfigError, match=r"scenario 'g': task 'gaze': a gaze task cannot hold"):
        simulate_scenario(scenarios["g"], pool, scenarios)
    with pytest.raises(ConfigError, match=r"no scenario 'zz'"):
        scenarios["zz"]


def test_controller_options_are_read_from_the_file_and_default_to_the_paper_stack(tmp_path: Path, config_dir: Path) -> None:
    from task_recognition.stack import JointLimitMode

    path = tmp_path / "scenarios.yaml"
    path.write_text(f"pool: {config_dir / 'task_pool.yaml'}\ndefaults: {{posture_gain: 0.5}}\nscenarios:\n"
                    "  x: {joint_limits: lock, control_rate_hz: 1000, stack: [{task: com, target: {hold: true}}]}\n"
                    "  y: {stack: [{task: com, target: {hold: true}}]}\n")
    scenarios = load_scenarios(path)
    x, y = scenarios["x"], scenarios["y"]
    assert (x.posture_gain, x.joint_limits, x.control_rate_hz) == (0.5, JointLimitMode.LOCK, 1000.0)
    assert (y.posture_gain, y.joint_limits, y.control_rate_hz) == (0.5, JointLimitMode.NONE, None)
    paper = load_scenarios(config_dir / "scenarios.yaml")["2a"]
    assert (paper.posture_gain, paper.joint_limits, paper.control_rate_hz) == (None, JointLimitMode.NONE, None)


def test_a_stack_controlled_faster_than_published_gives_every_nth_control_sample(scenarios: ScenarioSet) -> None:
    """Controlled at 1 kHz, published at 200 Hz: the samples of the 1 kHz motion at 200 Hz, not the 200 Hz motion;
    the velocity of a published sample reaches the next one in one publish period."""
    from dataclasses import replace

    pool = scenarios.load_pool()
    scenario = replace(scenarios["2a"], duration_s=0.5)
    fast = simulate_scenario(replace(scenario, control_rate_hz=1000.0), pool, scenarios)
    control = simulate_scenario(scenario, pool, scenarios, rate_hz=1000.0)
    slow = simulate_scenario(scenario, pool, scenarios)
    assert np.allclose(np.diff(fast.result.times_s), 0.005)
    np.testing.assert_array_equal(fast.result.configurations, control.result.configurations[::5])
    assert np.abs(fast.result.configurations - slow.result.configurations).max() > 1e-5
    q = fast.result.configurations
    nxt = pin.integrate(pool.robot.model, q[3], fast.result.velocities[3] * 0.005)
    np.testing.assert_allclose(nxt, q[4], atol=1e-12)
    with pytest.raises(ConfigError, match="must be an integer multiple"):
        simulate_scenario(replace(scenario, control_rate_hz=300.0), pool, scenarios)
