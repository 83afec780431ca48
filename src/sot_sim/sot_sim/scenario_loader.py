"""Loading scenario files (``config/scenarios.yaml``): the nine motions of the paper's Table I and others.

A scenario is an ordered stack of pool tasks (highest priority first; the support constraint on the left sole
is always above it, implicitly), each with an exponential-decrease gain λ [1/s] (eq. 1) and a target. It is
simulated by :class:`task_recognition.stack.StackOfTasks` (eqs. 3-4) from the robot's reference posture.

File format (``config/scenarios.yaml``)::

    pool: task_pool.yaml          # relative to this file
    defaults: {duration_s: 3.0, rate_hz: 200.0, hold_gain: 2.0}
    scenarios:
      "2a":
        description: ...
        stack:                    # priority order
          - {task: right_grab, gain: 2.0, target: {relative: {translation: [0.25, 0.05, 0.15]}}}
          - {task: com, target: {hold: true}}

Target forms:

* ``hold: true`` — the task keeps its initial value (balance, feet, chest). Its gain is ``defaults.hold_gain``
  unless given; the ground truth reports ``gain: null`` for it since its error stays ~0.
* ``absolute: [...]`` — :meth:`Task.target_from_list` of the list.
* ``relative: {...}`` — :meth:`Task.offset_target` of the initial value (``translation``/``rpy`` in the world
  frame; for gaze ``point`` [m] and optional ``image``).
* ``final_of: <id>`` (+ optional ``offset: {...}``) — the task's feature value at the end of scenario ``<id>``
  (simulated first), optionally displaced by ``offset`` as for ``relative``.

What real stacks add (optional per scenario, or in ``defaults``; absent = the paper's stack, unchanged):

* ``posture_gain: 0.5`` — a lowest-priority posture level toward the initial posture, gain [1/s]; it is
  regularisation, never part of the ground truth;
* ``joint_limits: clamp | lock`` — joint position limits handled as SoT implementations do
  (:class:`task_recognition.stack.JointLimitMode`);
* ``control_rate_hz: 1000`` — the stack runs at this rate and the motion is published at ``rate_hz`` (an
  integer divisor of it): every n-th control sample.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from task_recognition.config import load_yaml, require
from task_recognition.errors import ConfigError
from task_recognition.stack import JointLimitMode

from .scenario_model import (DEFAULT_DURATION_S, DEFAULT_HOLD_GAIN, DEFAULT_RATE_HZ, Scenario, ScenarioSet, TargetKind,
                             TargetSpec, TaskSpec)


def _parse_target(doc: Any, where: str) -> TargetSpec:
    if not isinstance(doc, dict) or len(set(doc) & {k.value for k in TargetKind}) != 1:
        msg = f"{where}: target must be a mapping with exactly one of {[k.value for k in TargetKind]}, got {doc!r}"
        raise ConfigError(msg)
    if "hold" in doc:
        if doc["hold"] is not True:
            msg = f"{where}: 'hold' must be true, got {doc['hold']!r}"
            raise ConfigError(msg)
        return TargetSpec(TargetKind.HOLD)
    if "absolute" in doc:
        values = doc["absolute"]
        try:
            arr = np.asarray(values, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            arr = np.array([np.nan])
        if arr.size == 0 or not np.all(np.isfinite(arr)):
            msg = f"{where}: 'absolute' must be a list of finite numbers, got {values!r}"
            raise ConfigError(msg)
        return TargetSpec(TargetKind.ABSOLUTE, values=tuple(float(x) for x in arr))
    offset_key = "relative" if "relative" in doc else "offset"
    offset = doc.get(offset_key, {}) or {}
    if not isinstance(offset, dict) or not set(offset) <= {"translation", "rpy", "point", "image"}:
        msg = f"{where}: '{offset_key}' must be a mapping of translation/rpy/point/image, got {offset!r}"
        raise ConfigError(msg)
    if "relative" in doc:
        return TargetSpec(TargetKind.RELATIVE, offset=dict(offset))
    return TargetSpec(TargetKind.FINAL_OF, offset=dict(offset), scenario=str(doc["final_of"]))


def _positive(value: Any, where: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not np.isfinite(number) or number <= 0.0:
        msg = f"{where}: expected a positive number, got {value!r}"
        raise ConfigError(msg)
    return number


def _controller_options(doc: dict, where: str, defaults: dict[str, Any]) -> dict[str, Any]:
    """``posture_gain``, ``joint_limits``, ``control_rate_hz`` of a scenario (or of ``defaults``)."""
    out = dict(defaults)
    if doc.get("posture_gain") is not None:
        out["posture_gain"] = _positive(doc["posture_gain"], f"{where} posture_gain")
    if doc.get("joint_limits") is not None:
        try:
            out["joint_limits"] = JointLimitMode(str(doc["joint_limits"]))
        except ValueError:
            msg = f"{where} joint_limits: must be one of {[m.value for m in JointLimitMode]}, got {doc['joint_limits']!r}"
            raise ConfigError(msg) from None
    if doc.get("control_rate_hz") is not None:
        out["control_rate_hz"] = _positive(doc["control_rate_hz"], f"{where} control_rate_hz")
    return out


def load_scenarios(path: str | Path, pool_names: list[str] | None = None) -> ScenarioSet:
    """Load and validate a scenario file (see module docstring); errors name the file, scenario and key.

    ``pool_names`` (default: the names of the file's task pool, read without loading the robot) are the
    task names a stack may use.
    """
    path = Path(path)
    doc = load_yaml(path)
    src = str(path)
    pool_file = path.parent / str(require(doc, "pool", src))
    if pool_names is None:
        pool_doc = load_yaml(pool_file)
        pool_names = [str(t.get("name")) for t in require(pool_doc, "tasks", str(pool_file)) if isinstance(t, dict)]
    defaults = doc.get("defaults", {}) or {}
    if not isinstance(defaults, dict):
        msg = f"{src}: 'defaults' must be a mapping"
        raise ConfigError(msg)
    file_defaults = {
        "duration_s": _positive(defaults.get("duration_s", DEFAULT_DURATION_S), f"{src} defaults.duration_s"),
        "rate_hz": _positive(defaults.get("rate_hz", DEFAULT_RATE_HZ), f"{src} defaults.rate_hz"),
        "hold_gain": _positive(defaults.get("hold_gain", DEFAULT_HOLD_GAIN), f"{src} defaults.hold_gain"),
        "controller": _controller_options(defaults, f"{src} defaults", {}),
    }
    entries = require(doc, "scenarios", src)
    if not isinstance(entries, dict) or not entries:
        msg = f"{src}: 'scenarios' must be a non-empty mapping of id -> scenario"
        raise ConfigError(msg)
    scenarios = {str(sid): _parse_scenario(str(sid), entry, src, pool_file, pool_names, file_defaults)
                 for sid, entry in entries.items()}
    _check_references(scenarios, src)
    return ScenarioSet(scenarios=scenarios, pool_file=pool_file, source=src)


def _parse_scenario(sid: str, entry: Any, src: str, pool_file: Path, pool_names: list[str], defaults: dict[str, Any]) -> Scenario:
    where = f"{src} scenario {sid!r}"
    if not isinstance(entry, dict):
        msg = f"{where}: must be a mapping"
        raise ConfigError(msg)
    levels = require(entry, "stack", where)
    if not isinstance(levels, list) or not levels:
        msg = f"{where}: 'stack' must be a non-empty list"
        raise ConfigError(msg)
    specs = [_parse_level(i, level, where, pool_file, pool_names, defaults["hold_gain"]) for i, level in enumerate(levels)]
    names = [s.task for s in specs]
    if len(set(names)) != len(names):
        msg = f"{where}: a task appears twice in the stack ({names})"
        raise ConfigError(msg)
    return Scenario(
        id=sid,
        stack=tuple(specs),
        duration_s=_positive(entry.get("duration_s", defaults["duration_s"]), f"{where} duration_s"),
        rate_hz=_positive(entry.get("rate_hz", defaults["rate_hz"]), f"{where} rate_hz"),
        description=str(entry.get("description", "")).strip(),
        source=src,
        **_controller_options(entry, where, defaults["controller"]),
    )


def _parse_level(i: int, level: Any, where: str, pool_file: Path, pool_names: list[str], hold_gain: float) -> TaskSpec:
    lwhere = f"{where} stack[{i}]"
    if not isinstance(level, dict):
        msg = f"{lwhere}: must be a mapping with task, gain, target"
        raise ConfigError(msg)
    name = str(require(level, "task", lwhere))
    lwhere = f"{where} task {name!r}"
    if name not in pool_names:
        msg = f"{lwhere}: not in the task pool {pool_file} (has: {', '.join(pool_names)})"
        raise ConfigError(msg)
    target = _parse_target(require(level, "target", lwhere), f"{lwhere} target")
    if "gain" in level:
        gain = _positive(level["gain"], f"{lwhere} gain")
    elif target.kind is TargetKind.HOLD:
        gain = hold_gain
    else:
        msg = f"{lwhere}: missing key 'gain' (only hold tasks may omit it)"
        raise ConfigError(msg)
    return TaskSpec(name, gain, target)


def _check_references(scenarios: dict[str, Scenario], src: str) -> None:
    """``final_of`` must name an existing scenario, that stacks the same task, without cycles."""
    for scenario in scenarios.values():
        for spec in scenario.stack:
            if spec.target.kind is not TargetKind.FINAL_OF:
                continue
            ref = scenarios.get(spec.target.scenario)
            where = f"{src} scenario {scenario.id!r} task {spec.task!r} target.final_of"
            if ref is None:
                msg = f"{where}: no scenario {spec.target.scenario!r} (has: {', '.join(scenarios)})"
                raise ConfigError(msg)
    for sid in scenarios:
        seen: list[str] = []
        stack = [sid]
        while stack:
            current = stack.pop()
            if current in seen:
                continue
            seen.append(current)
            for spec in scenarios[current].stack:
                if spec.target.kind is TargetKind.FINAL_OF:
                    if spec.target.scenario == sid:
                        msg = f"{src} scenario {sid!r}: final_of references form a cycle through {current!r}"
                        raise ConfigError(msg)
                    stack.append(spec.target.scenario)
