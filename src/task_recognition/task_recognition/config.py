"""Safe YAML loading with one-line errors that say which file and which key."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import ConfigError


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Load a YAML mapping from ``path``; any failure is a one-line :class:`ConfigError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        msg = f"cannot read {path}: {err.strerror or err}"
        raise ConfigError(msg) from err
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        loc = f" line {mark.line + 1}" if mark is not None else ""
        msg = f"{path}{loc}: invalid YAML ({getattr(err, 'problem', err)})"
        raise ConfigError(msg) from err
    if not isinstance(doc, dict):
        msg = f"{path}: expected a mapping at the top level, got {type(doc).__name__}"
        raise ConfigError(msg)
    return doc


def check_fields(obj: Any, checks: list[tuple[str, bool, str]], where: str) -> None:
    """A :class:`ConfigError` naming the first field of ``obj`` whose check fails, or whose value is not finite;
    ``checks`` are ``(field, passed, rule)``."""
    for name, ok, rule in checks:
        value = getattr(obj, name)
        if not ok or not np.isfinite(value):
            msg = f"{where}: {name}={value!r} {rule}"
            raise ConfigError(msg)


def require(doc: dict[str, Any], key: str, where: str) -> Any:
    """``doc[key]``, or a :class:`ConfigError` naming ``where`` and the missing key."""
    if key not in doc:
        msg = f"{where}: missing key {key!r}"
        raise ConfigError(msg)
    return doc[key]


def typed_fields(cls: type, doc: dict[str, Any], where: str, strict: bool = True) -> dict[str, Any]:
    """Values for the fields of dataclass ``cls`` from mapping ``doc``, each coerced to its default's type.

    Missing keys keep the default; with ``strict`` an unknown key is a :class:`ConfigError` naming it.
    """
    defaults = cls()
    fields = list(defaults.__dataclass_fields__)
    unknown = sorted(set(doc) - set(fields))
    if strict and unknown:
        msg = f"{where}: unknown key {unknown[0]!r} (known: {', '.join(fields)})"
        raise ConfigError(msg)
    values: dict[str, Any] = {}
    for key in fields:
        value = doc.get(key, getattr(defaults, key))
        try:
            values[key] = type(getattr(defaults, key))(value)
        except (TypeError, ValueError) as err:
            msg = f"{where}: {key} has an invalid value {value!r}"
            raise ConfigError(msg) from err
    return values


def as_vector(value: Any, size: int, where: str) -> np.ndarray:
    """Convert a YAML list to a float vector of length ``size`` or raise a :class:`ConfigError`."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as err:
        msg = f"{where}: expected {size} numbers, got {value!r}"
        raise ConfigError(msg) from err
    if arr.size != size or not np.all(np.isfinite(arr)):
        msg = f"{where}: expected {size} finite numbers, got {value!r}"
        raise ConfigError(msg)
    return arr


REPO_CONFIG_DIR = Path(__file__).resolve().parents[3] / "config"  # the source tree's config/ (editable install)


def share_directories() -> list[Path]:
    """Directories that may hold ``share/<package>`` trees, in search order."""
    dirs: list[Path] = []
    for entry in sys.path:
        candidate = Path(entry) / "cmeel.prefix" / "share"
        if candidate.is_dir():
            dirs.append(candidate)
    for prefix in [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]:
        if prefix:
            candidate = Path(prefix) / "share"
            if candidate.is_dir():
                dirs.append(candidate)
    return dirs


def config_file(name: str, package: str = "task_recognition") -> Path:
    """``share/<package>/config/<name>`` of an install (colcon or pip, found through ``AMENT_PREFIX_PATH`` and
    the interpreter's prefix), else the source tree's ``config/<name>``."""
    for share in share_directories():
        candidate = share / package / "config" / name
        if candidate.is_file():
            return candidate
    return REPO_CONFIG_DIR / name


def resolve_config_path(value: str, package: str = "task_recognition") -> Path:
    """A user-given config file: absolute or ``~`` paths as they are; a relative one from the current directory
    if it is there, else in the config directory."""
    path = Path(value).expanduser()
    if path.is_absolute() or path.is_file():
        return path.resolve()
    return config_file(value, package)
