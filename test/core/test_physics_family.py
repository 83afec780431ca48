"""The physics benchmark family: stacks of the pool tracked in MuJoCo, with their kinematic truth."""

from __future__ import annotations

from test_bench_families import _result

from task_recognition.bench.accuracy import Case, format_report, report_sections
from task_recognition.bench.families import load_family


def test_physics_specs_cover_every_servo_setting_in_its_own_section():
    """``physics`` = the nine paper motions and ``count`` random standing stacks for each servo setting, one
    report section per setting; ``physics-soft`` has the soft one only."""
    specs = load_family("physics").specs(3, 1)
    sections = {s.params["section"] for s in specs}
    assert len(specs) == 3 * (9 + 3) and len(sections) == 3
    assert {s.params["servos"] for s in specs} == {"nominal", "soft", "stiff"} and {s.seed for s in specs} == {1}
    soft = load_family("physics-soft").specs(0, 0)
    assert len(soft) == 9 and {s.params["servos"] for s in soft} == {"soft"}


def test_a_paper_motion_is_the_tracked_motion_with_the_kinematic_truth(pool):
    """Motion 2a: the truth is the stack's identifiable set; the recognizer gets the measured motion (base poses,
    ≥ 1 mrad RMS away from the commanded joints), with its tracking and sole figures in ``info``."""
    family = load_family("physics-nominal")
    spec = next(s for s in family.specs(0, 0) if s.params["scenario"] == "2a")
    motion = family.build(spec, pool)
    assert motion.truth == ["right_grab", "com", "two_feet"] and motion.excluded is None
    assert motion.trajectory.base_poses is not None
    assert 1e-3 < motion.info["tracking_rms_rad"] < 0.02
    assert motion.info["left_sole_mm"] < 2.0 and motion.info["left_sole_deg"] < 1.0
    assert set(motion.info) == {"tracking_rms_rad", "left_sole_mm", "left_sole_deg", "torque_saturation_share"}


def test_report_summarises_per_motion_measurements_over_the_scored_motions(pool):
    """``info`` values are reported as median / max over a section's scored motions (a fallen one is left out)."""
    cases = [Case(f"m{k}", ["com"], {}, {}, {"robust": _result(["com"])}, family="f", section="f", info={"rms": v})
             for k, v in enumerate((1.0, 2.0, 6.0))]
    cases.append(Case("m3", ["com"], {}, {}, {}, family="f", section="f", excluded="fell", info={"rms": 100.0}))
    section = report_sections(cases, ["robust"], pool)[0]
    assert section["measurements"] == {"rms": {"median": 2.0, "max": 6.0}}
    assert "measured on the scored motions (median / max): rms 2 / 6" in format_report({"sections": [section], "elapsed_s": 0.0})


def test_servo_tracked_motion_is_recognised_by_separation_and_flagged_unexplained(pool):
    """Motion 2a tracked by the nominal servos: the true tasks leave ~1 % of the motion unexplained (servo lag,
    rocking), far above the noise floor, and spurious tasks absorb most of it. The robust method still returns
    the true set — chosen as the one that stands furthest above its residual — but never as explained, and it
    says how far it stands above it (the separation)."""
    from task_recognition.reverse_control import recognize

    family = load_family("physics-nominal")
    spec = next(s for s in family.specs(0, 0) if s.params["scenario"] == "2a")
    motion = family.build(spec, pool)
    result = recognize(motion.trajectory, pool)
    assert sorted(t.name for t in result.tasks) == sorted(motion.truth)
    assert not result.explained and result.final_residual > 1e-3 * result.motion_norm
    warning = next(w for w in result.warnings if "separation" in w)
    assert "left unexplained" in warning and "undecided" not in warning


def test_a_stack_the_generator_cannot_draw_is_excluded_not_a_benchmark_failure(pool, monkeypatch):
    """Random stack k of a seed may have no feasible draw (seed 1, k = 21): that motion is counted as excluded
    ("infeasible") and the benchmark goes on, instead of the SolverError ending the whole run."""
    from task_recognition.bench import physics_family
    from task_recognition.errors import SolverError

    def no_feasible_draw(spec, pool):
        raise SolverError("no feasible random stack")

    monkeypatch.setattr(physics_family, "kinematic_motion", no_feasible_draw)
    physics_family._KINEMATIC_CACHE.clear()
    family = load_family("physics-nominal")
    spec = next(s for s in family.specs(3, 1) if s.name.endswith("random 002"))
    motion = family.build(spec, pool)
    assert motion.excluded == "infeasible" and motion.truth == [] and motion.name == spec.name


def test_a_motion_explained_on_the_selection_samples_only_is_selected_again_on_every_sample(pool):
    """Stiff servos, seed 1, random 000 (1 mrad RMS of lag): on the selection's 64 samples the forward /
    pruning fixed point reaches the noise floor, while on every sample the residual stays above it (servo lag
    between the selection samples). The result must not be that fixed point (every pool task, unexplained and
    without a word): the selection runs again on every sample, where separation picks the true set and flags it."""
    from task_recognition.reverse_control import recognize

    family = load_family("physics-stiff")
    spec = next(s for s in family.specs(1, 1) if s.name.endswith("random 000"))
    motion = family.build(spec, pool)
    result = recognize(motion.trajectory, pool)
    assert sorted(t.name for t in result.tasks) == sorted(motion.truth) == ["com", "right_screw", "two_feet"]
    assert not result.explained
    warning = next(w for w in result.warnings if "separation" in w)
    assert "left unexplained" in warning and "undecided" not in warning


def test_a_set_covering_the_pool_is_not_explained_by_the_servo_lag(pool):
    """Nominal servos, seed 1, random 023: every pool task but `gaze`/`*_grab` (subsumed) spans all but a few
    joint directions, and with the fitted servo lag it reaches the numerical floor of this smooth motion. The lag
    must not make it explained: the acceptance at the floor leaves the lag out, so the set is chosen by
    separation — the true one — and flagged."""
    from task_recognition.reverse_control import recognize

    family = load_family("physics-nominal")
    spec = next(s for s in family.specs(24, 1) if s.name.endswith("random 023"))
    motion = family.build(spec, pool)
    result = recognize(motion.trajectory, pool)
    assert sorted(t.name for t in result.tasks) == sorted(motion.truth) == ["com", "gaze", "two_feet"]
    assert not result.explained and any("separation" in w for w in result.warnings)


def test_a_set_covering_the_pool_is_never_accepted_at_the_numerical_floor(pool):
    """Stiff servos, seed 1, random 035 (truth {com, two_feet}): forward selection and pruning end at the six-task
    set that covers the pool ({chest, com, head, left_screw, right_screw, two_feet}, every other task subsumed),
    explained to 2·10⁻⁷ of the motion, below the numerical floor (1e-6): its rows span all but a few joint
    directions, so reaching the floor says nothing of it. It is not accepted there: the set is chosen by
    separation — the true one — and flagged."""
    from task_recognition.reverse_control import recognize

    family = load_family("physics-stiff")
    spec = next(s for s in family.specs(36, 1) if s.name.endswith("random 035"))
    motion = family.build(spec, pool)
    result = recognize(motion.trajectory, pool)
    assert sorted(t.name for t in result.tasks) == sorted(motion.truth) == ["com", "two_feet"]
    assert not result.explained
    warning = next(w for w in result.warnings if "separation" in w)
    assert "left unexplained" in warning and "undecided" not in warning
