"""``bench latency``'s non-analysis figure: the median over results of each one's latency minus its own analysis
time, not the median latency minus the median analysis (which mixes results)."""

from __future__ import annotations

import numpy as np

from task_recognition.bench.latency import _non_analysis
from task_recognition.bench.live import LiveRun, Result


def test_non_analysis_pairs_each_result_with_its_own_analysis_and_skips_results_it_cannot_time() -> None:
    """Three results: latencies 100, 300, 1000 ms with analyses 90, 150, 995 ms (non-analysis 10, 150, 5 ms: median
    10, where median latency − median analysis is 150); a result without a report or whose last sample was not
    published is left out."""
    stamps = np.array([1, 2, 3, 4], dtype=np.int64) * 1_000_000_000
    published = stamps + 5_000_000
    results = [Result(int(stamps[k]), [], int(published[k] + latency_ms * 1e6), {"analysis_time_s": analysis_ms / 1e3})
               for k, (latency_ms, analysis_ms) in enumerate([(100, 90), (300, 150), (1000, 995)])]
    results += [Result(int(stamps[3]), [], int(published[3] + 1e9), {}), Result(7, [], 10**10, {"analysis_time_s": 0.0})]
    run = LiveRun(200.0, 1.0, 4, {}, results, [], stamps, published, 0.0, {}, 0)
    assert _non_analysis(run, results) == 10.0
    assert _non_analysis(run, []) is None
