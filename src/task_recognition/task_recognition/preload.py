"""The imports a process makes before its first task, with Python's cyclic garbage collector paused.

Importing Dask and the analysis code creates ~190 000 objects that live as long as the process; the collector,
triggered every 700 new objects, scans them again and again while they are made (≈ 17 % of the imports of a
``batch`` worker: 2.13 → 1.77 CPU-s, medians of 5 alternated pairs at load 8). :func:`import_paused` imports them with the collector off, then
freezes them (``gc.freeze``: the collector's later passes skip them — in a forked worker they are pages shared
with the forkserver, which a collection would touch and copy) and turns the collector back on.

The local cluster's forkserver (:func:`task_recognition.parallel.start_forkserver`) preloads this module alone,
with the modules to import in the environment variable :data:`VARIABLE`; its workers are forked after it, with
the collector on (Python's recipe for pre-fork servers: disable early, freeze before forking, enable). The
in-process run (``--jobs 1``) calls :func:`import_paused` before its first task.
"""

from __future__ import annotations

import gc
import importlib
import os
from collections.abc import Iterable

VARIABLE = "TASK_RECOGNITION_PRELOAD"  # comma-separated module names, read when the forkserver imports this module


def import_paused(names: Iterable[str]) -> None:
    """Import ``names`` (those that cannot be imported are skipped, as the forkserver's own preload does: the task
    that needs one raises its error) with the collector paused, freeze every object so far, restore the collector."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        for name in names:
            try:
                importlib.import_module(name)
            except ImportError:
                pass
    finally:
        gc.freeze()
        if enabled:
            gc.enable()


_NAMES = os.environ.pop(VARIABLE, "")  # read once: not passed on to the workers (nor to what they start)
if _NAMES:
    import_paused(_NAMES.split(","))
