"""package.xml declares, with rosdep keys, every package the code imports (issue 11): a full ROS install
(`rosdep install --from-paths src`) gets what `ros2 run` needs. Each third-party top-level module imported by a
package's sources must be classified below; a module with a rosdep key must be an exec_depend of that package,
and every exec_depend must be used (imported, or a resource the configuration names)."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent

# top-level module -> rosdep key (ros/rosdistro: rosdep/*.yaml keys, or a Jazzy package name); None: pip only,
# rosdistro has no key for it (requirements.txt installs it).
ROSDEP_KEYS: dict[str, str | None] = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "rosbags": "python3-rosbags-pip",
    "mujoco": "python3-mujoco-pip",
    "pinocchio": "pinocchio",
    "rclpy": "rclpy",
    "ament_index_python": "ament_index_python",
    "rcl_interfaces": "rcl_interfaces",
    "builtin_interfaces": "builtin_interfaces",
    "std_msgs": "std_msgs",
    "std_srvs": "std_srvs",
    "sensor_msgs": "sensor_msgs",
    "geometry_msgs": "geometry_msgs",
    "diagnostic_msgs": "diagnostic_msgs",
    "visualization_msgs": "visualization_msgs",
    "task_recognition": "task_recognition",
    "PIL": "python3-pil",
    "coal": "coal",
    "umsgpack": None,  # u-msgpack-python (meshcat's own dependency)
    "fast_simplification": None,
    "mcap": None,  # mcap files with CRCs (rosdistro has only mcap-ros2-support)
    "pink": None,  # pin-pink
    "dask": None,
    "distributed": None,
    "meshcat": None,
    "threadpoolctl": None,  # BLAS threads of recognize()
    "sot_sim": None,  # task_recognition's demo and benchmarks use the simulator: a package.xml cycle is not allowed
}
# resources named in config/ (package:// URLs), not imported: package -> rosdep keys
RESOURCES = {"task_recognition": {"example-robot-data"}, "sot_sim": {"example-robot-data"}}
PACKAGES = ("task_recognition", "sot_sim")


def imported_modules(package: str) -> set[str]:
    """Top-level modules imported anywhere in ``src/<package>/<package>`` (absolute imports only)."""
    found: set[str] = set()
    for path in (REPO_ROOT / "src" / package / package).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return {m for m in found if m not in sys.stdlib_module_names and m != package}


def exec_depends(package: str) -> set[str]:
    root = ET.parse(REPO_ROOT / "src" / package / "package.xml").getroot()
    return {e.text.strip() for e in root if e.tag in ("exec_depend", "depend") and e.text}


@pytest.mark.parametrize("package", PACKAGES)
def test_every_imported_module_is_classified_and_declared_with_its_rosdep_key(package: str) -> None:
    imported = imported_modules(package)
    unclassified = sorted(imported - set(ROSDEP_KEYS))
    assert not unclassified, f"{package} imports {unclassified}: give them a rosdep key (or None) here"
    needed = {ROSDEP_KEYS[m] for m in imported if ROSDEP_KEYS[m]} | RESOURCES[package]
    declared = exec_depends(package)
    assert not needed - declared, f"{package}/package.xml lacks exec_depend {sorted(needed - declared)}"
    assert not declared - needed, f"{package}/package.xml declares unused {sorted(declared - needed)}"


def test_the_resources_named_in_config_are_those_declared() -> None:
    named = set()
    for path in (REPO_ROOT / "config").glob("*.yaml"):
        text = path.read_text()
        named.update(part.split("/")[0] for part in text.split("package://")[1:])
    assert named <= RESOURCES["task_recognition"], named
