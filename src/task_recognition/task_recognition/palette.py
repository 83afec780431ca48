"""One colour per pool task, shared by the figures (plots.py), the 3D page and the RViz markers.

Colours follow the task's position in the pool (matplotlib's ``tab10`` cycle), so a task keeps its colour in
every figure and view of every result recognised with the same pool.
"""

from __future__ import annotations

# matplotlib's "tab10" qualitative cycle, as RGB in [0, 1] (kept here so that ROS nodes need no matplotlib)
TAB10 = (
    (0.122, 0.467, 0.706),
    (1.000, 0.498, 0.055),
    (0.173, 0.627, 0.173),
    (0.839, 0.153, 0.157),
    (0.580, 0.404, 0.741),
    (0.549, 0.337, 0.294),
    (0.890, 0.467, 0.761),
    (0.498, 0.498, 0.498),
    (0.737, 0.741, 0.133),
    (0.090, 0.745, 0.812),
)
SUPPORT_COLOUR = (0.35, 0.35, 0.35)  # the support foot: not a task of the pool


def task_colours(pool_names: list[str]) -> dict[str, tuple[float, float, float]]:
    """RGB colour of every task of a pool, by its position in the pool (cycling after ten tasks)."""
    return {name: TAB10[k % len(TAB10)] for k, name in enumerate(pool_names)}


def hex_colour(rgb: tuple[float, float, float]) -> str:
    """``#rrggbb`` of an RGB triple in [0, 1]."""
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgb)
