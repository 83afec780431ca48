"""Figures of an analysis: Fig. 6 (motion norm after each projection), Fig. 7/9 (first-iteration task-space
fits) and, for a recording with several segments, the timeline of the tasks recognised in each.

Every figure colours a task with its pool colour (:mod:`task_recognition.palette`), as the 3D page and the
RViz markers do. :func:`write_plots` saves them as PNG files (``analyze --plot DIR``); the HTML report
embeds the same figures.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import TaskRecognitionError
from .palette import task_colours
from .results import CandidateFit, RecognitionResult

FIGURE_SIZE = (6.0, 3.5)  # [in]
DPI = 100


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def colours_for(result: RecognitionResult, pool_names: list[str] | None) -> dict[str, tuple[float, float, float]]:
    """Pool colours of the tasks of ``result`` (the pool's order when known, else the order they appear in)."""
    names = list(pool_names) if pool_names else []
    for fit in result.first_iteration_fits:
        if fit.name not in names:
            names.append(fit.name)
    for task in [*result.tasks, *(t for s in result.segments for t in s.result.tasks)]:
        if task.name not in names:
            names.append(task.name)
    return task_colours(names)


def motion_norm_figure(result: RecognitionResult, colours: dict[str, tuple[float, float, float]]):
    """Fig. 6: ∫‖P q̇‖² dt after projecting out each detected task, with ε."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=FIGURE_SIZE)
    values = [result.motion_norm, *result.residual_norms]
    labels = ["q̇", *[t.name for t in result.tasks]]
    ax.semilogy(range(len(values)), np.maximum(values, 1e-30), "-", color="0.6")
    for k, (value, label) in enumerate(zip(values, labels)):
        ax.semilogy([k], [max(value, 1e-30)], "o", color=colours.get(label, (0.2, 0.2, 0.2)))
    ax.axhline(result.epsilon, color="grey", linestyle="--", label=f"ε = {result.epsilon:.2g}")
    ax.set_xticks(range(len(values)), labels, rotation=30, ha="right")
    for tick, label in zip(ax.get_xticklabels(), labels):
        tick.set_color(colours.get(label, (0.0, 0.0, 0.0)))
    ax.set_ylabel("∫‖P q̇‖² dt")
    ax.set_title(f"Motion norm after each projection ({result.method.value})")
    ax.legend()
    fig.tight_layout()
    return fig


def fit_figure(fit: CandidateFit, colour: tuple[float, float, float]):
    """Fig. 7/9: one candidate's observed task-space motion (solid) and its exponential model (dashed)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=FIGURE_SIZE)
    for j in range(fit.observed.shape[1]):
        line = ax.plot(fit.times_s, fit.observed[:, j], label=f"ê̇[{j}]")[0]
        ax.plot(fit.times_s, fit.fitted[:, j], "--", color=line.get_color())
    status = "detected" if fit.selected else "rejected"
    ax.set_title(f"{fit.name}: {status}, r = {fit.score:.3g}\nsolid: observed, dashed: exponential model (eq. 8)",
                 color=colour if fit.selected else "black", fontsize=10)
    for spine in ax.spines.values():
        spine.set_edgecolor(colour if fit.selected else "0.6")
        spine.set_linewidth(2.0 if fit.selected else 0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("task-space velocity")
    fig.tight_layout()
    return fig


def timeline_figure(result: RecognitionResult, colours: dict[str, tuple[float, float, float]]):
    """The tasks recognised in each segment along the recording's time (one row per task); None without
    segments. Hatched bars: the segment's motion is not explained by the pool."""
    if not result.segments:
        return None
    plt = _pyplot()
    names = list(dict.fromkeys(t.name for s in result.segments for t in s.result.tasks))
    fig, ax = plt.subplots(figsize=(FIGURE_SIZE[0], 0.6 + 0.35 * max(len(names), 1)))
    for row, name in enumerate(names):
        for segment in result.segments:
            if name in segment.result.names:
                ax.barh(
                    row, segment.end_s - segment.start_s, left=segment.start_s, color=colours.get(name, (0.5, 0.5, 0.5)),
                    edgecolor="black", linewidth=0.5, hatch=None if segment.result.explained else "//",
                )
    for segment in result.segments[1:]:
        ax.axvline(segment.start_s, color="0.4", linewidth=0.8, linestyle=":")
    ax.set_yticks(range(len(names)), names)
    ax.invert_yaxis()
    ax.set_xlabel("t [s] from the first sample")
    ax.set_title(f"Tasks per segment ({len(result.segments)} segments)")
    fig.tight_layout()
    return fig


def result_figures(result: RecognitionResult, pool_names: list[str] | None = None) -> list[tuple[str, object]]:
    """``(name, matplotlib figure)`` of every figure of ``result``: motion_norm, timeline (if segments),
    fit_<task> per candidate. The caller closes them."""
    colours = colours_for(result, pool_names)
    figures: list[tuple[str, object]] = [("motion_norm", motion_norm_figure(result, colours))]
    timeline = timeline_figure(result, colours)
    if timeline is not None:
        figures.append(("timeline", timeline))
    figures += [(f"fit_{fit.name}", fit_figure(fit, colours[fit.name])) for fit in result.first_iteration_fits]
    return figures


def write_plots(result: RecognitionResult, directory: Path, pool_names: list[str] | None = None) -> list[Path]:
    """Write ``motion_norm.png``, ``timeline.png`` (with segments) and one ``fit_<task>.png`` per candidate."""
    plt = _pyplot()
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f"cannot create plot directory {directory}: {err.strerror or err}"
        raise TaskRecognitionError(msg) from err
    written = []
    for name, fig in result_figures(result, pool_names):
        path = directory / f"{name}.png"
        fig.savefig(path, dpi=DPI)
        plt.close(fig)
        written.append(path)
    return written
