"""PNG figures of an analysis: Fig. 6 (motion norm after each projection) and Fig. 7/9 (task-space fits)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import TaskRecognitionError
from .results import RecognitionResult


def write_plots(result: RecognitionResult, directory: Path) -> list[Path]:
    """Write ``motion_norm.png`` and one ``fit_<task>.png`` per candidate into ``directory``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f"cannot create plot directory {directory}: {err.strerror or err}"
        raise TaskRecognitionError(msg) from err
    written = []
    fig, ax = plt.subplots(figsize=(6, 3.5))
    values = [result.motion_norm, *result.residual_norms]
    labels = ["q̇", *[t.name for t in result.tasks]]
    ax.semilogy(range(len(values)), np.maximum(values, 1e-30), "o-")
    ax.axhline(result.epsilon, color="grey", linestyle="--", label=f"ε = {result.epsilon:.2g}")
    ax.set_xticks(range(len(values)), labels, rotation=30, ha="right")
    ax.set_ylabel("∫‖P q̇‖² dt")
    ax.set_title(f"Motion norm after each projection ({result.method.value})")
    ax.legend()
    fig.tight_layout()
    path = directory / "motion_norm.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    written.append(path)
    for fit in result.first_iteration_fits:
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for j in range(fit.observed.shape[1]):
            line = ax.plot(fit.times_s, fit.observed[:, j], label=f"ê̇[{j}]")[0]
            ax.plot(fit.times_s, fit.fitted[:, j], "--", color=line.get_color())
        status = "detected" if fit.selected else "rejected"
        ax.set_title(f"{fit.name}: {status}, r = {fit.score:.3g} (solid: observed, dashed: model)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("task-space velocity")
        fig.tight_layout()
        path = directory / f"fit_{fit.name}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written
