"""Benchmark families and the accuracy engine: the registry contract, the scoring of one motion, the report."""

from __future__ import annotations

import json
import pickle

import pytest

from task_recognition.bench import accuracy
from task_recognition.bench.accuracy import Case, evaluate, format_report, report_sections, switches_found
from task_recognition.bench.families import FAMILIES, MotionSpec, load_family
from task_recognition.errors import ConfigError
from task_recognition.results import Method, RecognitionResult, SegmentResult

from task_recognition.config import config_file

POOL_FILE = str(config_file("task_pool.yaml"))


@pytest.mark.parametrize("name", ["paper", *[n for n in FAMILIES if n not in ("paper", "random", "mocap")]])
def test_every_family_gives_small_picklable_json_specs(name):
    """A spec crosses process boundaries (pickle) and reports (JSON); names are unique within a family."""
    family = load_family(name)
    specs = family.specs(2, 0)
    assert specs and all(isinstance(s, MotionSpec) and s.family == name for s in specs)
    assert len({s.name for s in specs}) == len(specs)
    for spec in specs:
        assert pickle.loads(pickle.dumps(spec)) == spec
        json.dumps(spec.params)


def test_unknown_family_is_a_one_line_error():
    with pytest.raises(ConfigError, match="unknown benchmark family 'nope'"):
        load_family("nope")


def test_random_specs_rebuild_exactly_the_sequential_draws(pool):
    """The k-th random spec rebuilds the k-th stack drawn from one generator, as the benchmark always did."""
    import numpy as np
    from sot_sim.scenarios import random_stack

    specs = load_family("random").specs(2, 3)
    json.dumps([s.params for s in specs])
    rng = np.random.default_rng(3)
    for k, spec in enumerate(specs):
        expected = random_stack(rng, pool, scenario_id=f"r{k:03d}")
        rebuilt, _ = load_family("random").simulate(spec, pool)
        assert rebuilt.scenario == expected.scenario
        assert np.array_equal(rebuilt.result.configurations, expected.result.configurations)


def test_evaluate_recognises_a_paper_motion_exactly():
    """Paper motion 2a through the engine's worker function: the robust method finds the identifiable truth."""
    spec = next(s for s in load_family("paper").specs(0, 0) if s.params["scenario"] == "2a")
    case = pickle.loads(pickle.dumps(evaluate(spec, ("robust",), POOL_FILE)))
    assert case.section == "paper motions" and case.excluded is None
    assert sorted(case.found["robust"].names) == sorted(case.truth) and case.truth
    assert case.found["robust"].first_iteration_fits == []  # not shipped back from workers


def _result(names: list[str], segment_starts: list[float] = ()) -> RecognitionResult:
    from task_recognition.results import DetectedTask

    tasks = [DetectedTask(n, k + 1, 0.0, 1.0, [0.0]) for k, n in enumerate(names)]
    segments = [SegmentResult(t, t + 1.0, RecognitionResult(Method.ROBUST, tasks, 1.0, [0.0], 0.0, 1e-6, 10, 1.0))
                for t in segment_starts]
    return RecognitionResult(Method.ROBUST, tasks, 1.0, [0.0], 0.0, 1e-6, 10, 1.0, segments=segments)


def test_switches_count_as_found_only_within_50_ms():
    cases = [Case("a", ["com"], {}, {}, {"robust": _result(["com"], [0.0, 1.04, 2.2])}, switch_times_s=[1.0, 2.0]),
             Case("b", ["com"], {}, {}, {"robust": _result(["com"])}, switch_times_s=[1.5])]
    found = switches_found(cases, "robust")
    assert (found["switches"], found["found"]) == (3, 1)


def test_report_lists_excluded_motions_and_scores_only_the_others(pool):
    cases = [Case("m0", ["com"], {}, {}, {"robust": _result(["com"])}, family="f", section="f motions"),
             Case("m1", ["com"], {}, {}, {}, family="f", section="f motions", excluded="fell"),
             Case("m2", ["com", "gaze"], {}, {}, {"robust": _result(["com"], [0.0, 0.5])}, family="f",
                  section="f motions", switch_times_s=[0.52])]
    sections = report_sections(cases, ["robust"], pool)
    assert len(sections) == 1
    section = sections[0]
    assert section["motions"] == 3 and section["methods"]["robust"]["cases"] == 2
    assert section["methods"]["robust"]["exact"] == 1
    assert section["excluded"] == [{"case": "m1", "reason": "fell"}]
    text = format_report({"sections": sections, "elapsed_s": 1.0})
    assert "## f motions (2 motions)" in text
    assert "excluded from scoring: 1 of 3 motions (fell: m1)" in text
    assert "| robust | 1/2 (50.0 %) | 1 | 1 | 0 | 0 |" in text  # m2 wrong, explained, confident; no right set flagged
    assert "| robust | 1/1 (100.0 %) |" in text  # its switch is found


def test_a_wrong_set_reported_as_explained_is_counted_and_an_unexplained_one_is_not(pool):
    wrong_but_explained = _result(["com", "gaze"])
    wrong_and_flagged = _result(["com"])
    wrong_and_flagged.explained = False
    right_but_flagged = _result(["com"])
    right_but_flagged.explained = False
    cases = [Case("m0", ["com"], {}, {}, {"robust": _result(["com"])}, family="f", section="f"),
             Case("m1", ["com"], {}, {}, {"robust": wrong_but_explained}, family="f", section="f"),
             Case("m2", ["com", "head"], {}, {}, {"robust": wrong_and_flagged}, family="f", section="f"),
             Case("m3", ["com"], {}, {}, {"robust": right_but_flagged}, family="f", section="f")]
    summary = report_sections(cases, ["robust"], pool)[0]["methods"]["robust"]
    assert (summary["exact"], summary["wrong_explained"], summary["right_flagged"]) == (2, 1, 1)
    assert [(f["case"], f["explained"], f["missed"]) for f in summary["failures"]] == [("m1", True, []), ("m2", False, ["head"])]
    assert list(summary["failures"][0]["spurious"]) == ["gaze"]


def test_cli_rejects_mocap_with_family():
    with pytest.raises(ConfigError, match="--mocap is --family mocap"):
        accuracy.main(["--mocap", "--family", "paper"])


def test_cached_motions_of_different_families_and_mocap_levels_never_share_a_file():
    """The mocap family's three noise levels reuse the paper / random names and seeds: each (family, level,
    motion, seed) must still get its own cache file, or a cached run scores one level three times."""
    specs = [s for name in ("paper", "random", "mocap") for s in load_family(name).specs(3, 1)]
    paths = {accuracy.cache_path(s, "/cache") for s in specs}
    assert len(paths) == len(specs)


def test_an_outside_pool_motion_is_recognised_without_one_of_its_tasks_and_reported_unexplained():
    """The outside-pool family: a random stack recognised with a pool that lacks one of its true tasks and that
    task's relatives (subsumed or subsuming); no subset of that pool explains the motion, so the result says so."""
    from task_recognition.bench.outside_pool_family import related_tasks
    from task_recognition.pool import load_pool

    family = load_family("outside-pool")
    spec = next(s for s in family.specs(1, 0) if s.params["base"] == "random")
    pool = load_pool(POOL_FILE)
    motion = family.build(spec, pool)
    assert motion.pool_without and set(motion.pool_without) & set(motion.truth)
    dropped = next(n for n in motion.truth if n in motion.pool_without)
    assert motion.pool_without == related_tasks(pool, dropped)
    case = evaluate(spec, ("robust",), POOL_FILE)
    result = case.found["robust"]
    assert not set(result.names) & set(motion.pool_without)
    assert result.explained is False and result.unexplained_share > 0.0


def test_a_motion_cached_before_a_field_was_added_gets_its_default(tmp_path):
    """Caches outlive code: a BenchMotion pickled without a later field (here pool_without) loads with its default."""
    import numpy as np

    from task_recognition.bench.families import BenchMotion
    from task_recognition.trajectory import JointTrajectory

    trajectory = JointTrajectory(np.array([0.0, 0.005]), ["j"], np.zeros((2, 1)), None, source="test")
    motion = BenchMotion("old", trajectory, ["com"], {}, {})
    state = dict(motion.__dict__)
    del state["pool_without"]
    restored = BenchMotion.__new__(BenchMotion)
    restored.__setstate__(state)
    assert restored.pool_without == [] and restored.truth == ["com"]
    assert pickle.loads(pickle.dumps(motion)).pool_without == []
