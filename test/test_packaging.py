"""What ``ros2 run <pkg> <exe>`` and the venv rely on, checked against the build of ``make build``.

``ros2 run`` finds the package prefix with ``ament_index_python.get_package_prefix(pkg)`` and runs
``<prefix>/lib/<pkg>/<exe>``; nodes load their parameter files from ``<prefix>/share/<pkg>/config``.
"""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
WS_INSTALL = REPO_ROOT / 'ros2_ws' / 'install'  # colcon install space of `make build`
PACKAGES = ('task_recognition', 'sot_sim')

# (package, executable, module providing main): the console_scripts of the two setup.py files.
EXECUTABLES = [
    ('task_recognition', 'task-recognition', 'task_recognition.cli'),
    ('task_recognition', 'recognizer', 'task_recognition.nodes.recognizer'),
    ('task_recognition', 'mocap_ik', 'task_recognition.nodes.mocap_ik'),
    ('task_recognition', 'replay', 'task_recognition.nodes.replay'),
    ('task_recognition', 'analyze', 'task_recognition.cli'),
    ('sot_sim', 'sot_sim', 'sot_sim.nodes.sot_sim_node'),
    ('sot_sim', 'mocap_sim', 'sot_sim.nodes.mocap_sim_node'),
    ('sot_sim', 'record', 'sot_sim.nodes.record'),
]
EXE_IDS = [f'{pkg}/{exe}' for pkg, exe, _ in EXECUTABLES]


@pytest.mark.parametrize(('pkg', 'exe', 'module'), EXECUTABLES, ids=EXE_IDS)
def test_every_executable_module_is_in_the_source_tree_and_defines_main(pkg: str, exe: str, module: str) -> None:
    """The module behind each console script exists in ``src/<pkg>`` and defines ``main``."""
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None, f'{exe}: module {module} not found'
    origin = Path(spec.origin).resolve()
    assert origin.is_relative_to((REPO_ROOT / 'src' / pkg).resolve()), f'{exe}: {module} is {origin}'
    assert 'def main(' in origin.read_text(encoding='utf-8'), f'{exe}: {origin} defines no main()'


@pytest.fixture(scope='module', autouse=True)
def _built() -> None:
    if not (WS_INSTALL / 'setup.bash').exists():
        pytest.fail(f'{WS_INSTALL} does not exist: run `make build` first')


@pytest.mark.parametrize('pkg', PACKAGES)
def test_package_prefix_is_the_colcon_install(pkg: str, ros_env: dict[str, str]) -> None:
    """ament_index resolves each package to its own prefix in ros2_ws/install, as ``ros2 run`` does."""
    code = 'import sys; from ament_index_python import get_package_prefix; print(get_package_prefix(sys.argv[1]))'
    result = subprocess.run([sys.executable, '-c', code, pkg], env=ros_env, capture_output=True, text=True,
                            timeout=60, check=False)
    assert result.returncode == 0, result.stderr
    assert Path(result.stdout.strip()).resolve() == (WS_INSTALL / pkg).resolve()


@pytest.mark.parametrize(('pkg', 'exe'), [(p, e) for p, e, _ in EXECUTABLES], ids=EXE_IDS)
def test_executable_installed_where_ros2_run_looks(pkg: str, exe: str) -> None:
    """Every console script is an executable file in ``<prefix>/lib/<pkg>/``."""
    path = WS_INSTALL / pkg / 'lib' / pkg / exe
    assert path.is_file(), f'{path} missing'
    assert os.access(path, os.X_OK), f'{path} is not executable'


@pytest.mark.parametrize(('pkg', 'exe'), [(p, e) for p, e, _ in EXECUTABLES], ids=EXE_IDS)
def test_console_script_on_venv_path(pkg: str, exe: str) -> None:
    """The editable pip install puts every console script in the venv's bin/ (no sourcing needed)."""
    path = Path(sys.prefix) / 'bin' / exe
    assert path.is_file() and os.access(path, os.X_OK), f'{path} missing: run `make venv`'


@pytest.mark.parametrize('pkg', PACKAGES)
def test_share_holds_package_xml_and_every_config_file(pkg: str) -> None:
    """``share/<pkg>`` holds package.xml and a config/ directory with every top-level config/*.yaml."""
    share = WS_INSTALL / pkg / 'share' / pkg
    assert (share / 'package.xml').is_file()
    assert (share / 'config').is_dir()
    expected = {p.name for p in (REPO_ROOT / 'config').glob('*.yaml')}
    installed = {p.name for p in (share / 'config').glob('*.yaml')}
    assert expected <= installed, f'not installed (re-run `make build`): {sorted(expected - installed)}'


@pytest.mark.parametrize('pkg', PACKAGES)
def test_import_resolves_to_source_tree(pkg: str) -> None:
    """The venv imports the packages from src/ (editable install): code edits take effect immediately."""
    code = f'import {pkg}; print({pkg}.__file__)'
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}  # the venv alone, no colcon overlay
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True, timeout=60,
                            check=False)
    assert result.returncode == 0, result.stderr
    assert Path(result.stdout.strip()).resolve().is_relative_to((REPO_ROOT / 'src' / pkg).resolve())


@pytest.mark.parametrize(('pkg', 'exe'), [(p, e) for p, e, _ in EXECUTABLES], ids=EXE_IDS)
def test_executable_starts_with_help(pkg: str, exe: str, ros_env: dict[str, str]) -> None:
    """``<exe> --help`` exits 0 within 60 s and prints a usage text."""
    path = WS_INSTALL / pkg / 'lib' / pkg / exe
    result = subprocess.run([str(path), '--help'], env=ros_env, capture_output=True, text=True, timeout=60,
                            check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip(), 'no output on stdout'
