"""Node parameters, declared once per node as :class:`ParamSpec` (name, type, description, range or choices).

The default values come from ``config/<node>.yaml`` (``/<node>: ros__parameters:``), installed to
``share/task_recognition/config``: the YAML file is the one place defaults live. :func:`declare_parameters`
declares them with descriptors (so ranges are enforced by rclpy and shown by ``ros2 param describe``) and
rejects bad choices in an on-set callback, both at start-up (``-p``, ``--params-file``) and later
(``ros2 param set``). A string parameter also takes a value that ROS parses as a number (``-p scenario:=1``).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter

from ..config import config_file, load_yaml
from ..errors import ConfigError, TaskRecognitionError


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: its type is the type of the default in ``config/<node>.yaml``.

    Attributes:
        name: parameter name.
        kind: python type of the value: ``float``, ``int``, ``bool``, ``str`` or ``list`` (of strings).
        description: what it does, with its unit.
        low, high: inclusive range for numbers (None: unbounded on that side).
        choices: allowed values for strings.
        read_only: takes effect at start-up only (``ros2 param set`` refuses it).
    """

    name: str
    kind: type
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def constraint_text(self) -> str:
        if self.choices:
            return "one of " + "|".join(self.choices)
        if self.low is not None or self.high is not None:
            low = "-inf" if self.low is None else f"{self.low:g}"
            high = "inf" if self.high is None else f"{self.high:g}"
            return f"in [{low}, {high}]"
        return ""

    def check(self, value: Any) -> str:
        """Why ``value`` is not allowed ("" if it is)."""
        if self.kind is str:
            if isinstance(value, bool) or not isinstance(value, (str, int, float)):
                return f"{self.name}={value!r} is not a string"
            value = str(value)
        if self.choices and value not in self.choices:
            return f"{self.name}={value!r} is not {self.constraint_text()}"
        if self.kind in (int, float) and not isinstance(value, bool):
            if self.kind is float and not np.isfinite(value):
                return f"{self.name}={value!r} is not a finite number"
            if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
                return f"{self.name}={value!r} is not {self.constraint_text()}"
        return ""


def load_defaults(node_name: str, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Default values of ``node_name``'s parameters from ``config/<node_name>.yaml`` (``/<node>: ros__parameters``).

    Every spec must have a default there, of its type: the YAML file is the one place defaults live.
    """
    path = config_file(f"{node_name}.yaml")
    doc = load_yaml(path)
    section = doc.get(f"/{node_name}", doc.get(node_name, doc.get("/**")))
    if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
        msg = f"{path}: expected '/{node_name}: ros__parameters: {{...}}'"
        raise ConfigError(msg)
    values = section["ros__parameters"]
    defaults: dict[str, Any] = {}
    for spec in specs:
        if spec.name not in values:
            msg = f"{path}: /{node_name} has no default for parameter {spec.name!r}"
            raise ConfigError(msg)
        value = values[spec.name]
        if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if spec.kind is list:
            ok = isinstance(value, list) and all(isinstance(v, str) for v in value)
        else:
            ok = isinstance(value, spec.kind) and not (spec.kind is int and isinstance(value, bool))
        if not ok:
            msg = f"{path}: /{node_name} parameter {spec.name!r} must be a {spec.kind.__name__}, got {value!r}"
            raise ConfigError(msg)
        defaults[spec.name] = value
    return defaults


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    text = spec.description + (f" ({spec.constraint_text()})" if spec.constraint_text() else "")
    # a string parameter is dynamically typed so that `-p scenario:=1` (parsed as an integer) is accepted
    descriptor = ParameterDescriptor(name=spec.name, description=text, read_only=spec.read_only,
                                     dynamic_typing=spec.kind is str)
    if spec.kind is float and (spec.low is not None or spec.high is not None):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(-sys.float_info.max if spec.low is None else spec.low),
            to_value=float(sys.float_info.max if spec.high is None else spec.high), step=0.0)]
    elif spec.kind is int and (spec.low is not None or spec.high is not None):
        descriptor.integer_range = [IntegerRange(
            from_value=int(-(2**63) if spec.low is None else spec.low),
            to_value=int(2**63 - 1 if spec.high is None else spec.high), step=0)]
    if spec.choices:
        descriptor.additional_constraints = spec.constraint_text()
    return descriptor


def declare_parameters(node, specs: Sequence[ParamSpec], config_name: str | None = None) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` with their YAML defaults and descriptors; returns the effective values.

    ``config_name`` is the node's default name, which names ``config/<config_name>.yaml`` (default: the node's
    current name; pass it so that a node renamed with ``-r __node:=other`` still finds its defaults).

    Values set by ``-p``/``--params-file`` override the defaults; a value out of range, of the wrong type or
    not among the choices raises :class:`ConfigError` with one line naming the parameter.
    """
    by_name = {spec.name: spec for spec in specs}

    def on_set(params) -> SetParametersResult:
        for param in params:
            spec = by_name.get(param.name)
            reason = spec.check(param.value) if spec is not None else ""
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    defaults = load_defaults(config_name or node.get_name(), specs)
    values: dict[str, Any] = {}
    for spec in specs:
        default = defaults[spec.name]
        try:
            if spec.kind is list:
                # an empty list has no type of its own: declare it as a string array explicitly
                value = node.declare_parameter(spec.name, default if default else Parameter.Type.STRING_ARRAY,
                                               _descriptor(spec))
                values[spec.name] = list(value.value or [])
            else:
                value = node.declare_parameter(spec.name, default, _descriptor(spec)).value
                values[spec.name] = as_text(spec, value) if spec.kind is str else value
        except ParameterException as err:
            msg = f"invalid parameter {spec.name!r} of node {node.get_fully_qualified_name()}: {one_line(err)}"
            raise ConfigError(msg) from err
    return values


def as_text(spec: ParamSpec, value: Any) -> str:
    """The value of string parameter ``spec``: ROS parses ``-p scenario:=1`` as an integer, taken as ``"1"``."""
    if isinstance(value, str):
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return str(value)
    msg = f"invalid parameter {spec.name!r}: {value!r} is not a string"
    raise ConfigError(msg)


def one_line(err: Exception) -> str:
    return " ".join(str(err).split())


def help_text(summary: str, node_name: str, specs: Sequence[ParamSpec], usage: str = "") -> str:
    """``--help`` of a node: usage, then every parameter with its default (from the YAML) and constraint."""
    try:
        defaults: dict[str, Any] = load_defaults(node_name, specs)
    except TaskRecognitionError:
        defaults = {}
    lines = [usage or f"usage: {node_name} [--ros-args -p NAME:=VALUE ... | --params-file FILE]", "", summary, "",
             f"parameters (defaults from {config_file(node_name + '.yaml')}):"]
    for spec in specs:
        default = json.dumps(defaults.get(spec.name)) if spec.name in defaults else "?"
        constraint = f"; {spec.constraint_text()}" if spec.constraint_text() else ""
        lines.append(f"  {spec.name} ({spec.kind.__name__}, default {default}{constraint})")
        lines.append(f"      {spec.description}")
    return "\n".join(lines)


