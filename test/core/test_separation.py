"""The separation search (``reverse_control/separation.py``) spares the gazed-point fits of the sets that cannot be
the cheapest simplification, and still picks the set (and cost, bit for bit) that refining every set picks."""

from __future__ import annotations

from latency_motions import motion_and_return
from task_recognition.reverse_control import recognize, separation


def _every_simplification(problem, pool, candidates, names, residual):
    """Every set one step simpler than ``names``, each refined (the search without its bound), in order."""
    out = []
    for name in names:
        options = [[n for n in names if n != name]]
        options += [[smaller if n == name else n for n in names] for smaller in pool.subsumed_by(name)
                    if smaller not in names and smaller in candidates]
        for simpler in options:
            refined, space = separation.refined_space(problem, candidates, simpler)
            out.append((space.residual_norm() - residual, simpler))
    return out


def test_the_cheapest_simplification_is_that_of_every_set_refined_and_spares_fits(pool, monkeypatch) -> None:
    """At every step of the backward path: the same set and cost (bit for bit) as the minimum over every set
    refined (the first of equal ones), with fewer sets refined on the path (the return after 2a: 10 gazed-point
    fits instead of 12 when this was written)."""
    cheapest, refine = separation.cheapest_simplification, separation.refined_space
    refined: list[int] = []
    steps: list[tuple[int, int]] = []

    def counted_refine(problem, candidates, names):
        refined.append(1)
        return refine(problem, candidates, names)

    def checked(problem, pool_, candidates, names, residual):
        refined.clear()
        step = cheapest(problem, pool_, candidates, names, residual)
        cost, simpler, spent = step[0], step[1], len(refined)
        every = _every_simplification(problem, pool_, candidates, names, residual)
        best = min(every, key=lambda s: s[0])
        assert simpler == best[1] and cost == best[0]
        steps.append((spent, len(every)))
        return step

    monkeypatch.setattr(separation, "refined_space", counted_refine)
    monkeypatch.setattr(separation, "cheapest_simplification", checked)
    result = recognize(motion_and_return()[1], pool)  # the return after 2a
    assert not result.explained and any("separation" in w for w in result.warnings)
    assert steps and sum(spent for spent, _ in steps) < sum(every for _, every in steps), steps
