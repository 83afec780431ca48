"""Progress bars of the long commands (``batch``, ``bench``, bag recording): one tqdm bar on stderr.

A bar shows items done / total, the rate and the ETA. It is drawn only when stderr is a terminal and the
command was not given ``--quiet`` (:func:`set_quiet`), so logs and CI output stay clean.
"""

from __future__ import annotations

import sys

from tqdm import tqdm

_quiet = False


def set_quiet(quiet: bool) -> None:
    """Switch every progress bar of this process off (``--quiet``) or back on."""
    global _quiet
    _quiet = bool(quiet)


def enabled() -> bool:
    """Whether bars are drawn: stderr is a terminal and ``--quiet`` was not given."""
    return not _quiet and sys.stderr.isatty()


def progress_bar(total: int, desc: str, unit: str = "motion") -> tqdm:
    """A bar over ``total`` items (use as a context manager; ``update(1)`` per item done)."""
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=not enabled(), dynamic_ncols=True,
                smoothing=0.1)
