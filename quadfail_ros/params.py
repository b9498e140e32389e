"""Declaring node parameters with full descriptors (type, range, description) in one call each."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

if TYPE_CHECKING:
    from rclpy.node import Node

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


@dataclass(frozen=True)
class Param:
    """One parameter: name, default (its type is the parameter's type), description, optional range."""

    name: str
    default: Any
    description: str
    low: float | int | None = None
    high: float | int | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        ptype = ParameterType.PARAMETER_DOUBLE_ARRAY if isinstance(self.default, list) else _TYPES[type(self.default)]
        d = ParameterDescriptor(name=self.name, type=ptype, description=self.description, read_only=self.read_only)
        if self.choices:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        if self.low is not None:
            assert self.high is not None, f"{self.name}: a range needs high as well as low"
            if isinstance(self.default, int) and not isinstance(self.default, bool):
                d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)]
            else:
                d.floating_point_range = [FloatingPointRange(from_value=float(self.low), to_value=float(self.high),
                                                             step=0.0)]
        return d


def declare(node: Node, params: tuple[Param, ...]) -> None:
    node.declare_parameters("", [(p.name, p.default, p.descriptor()) for p in params])


def value(node: Node, name: str) -> Any:
    return node.get_parameter(name).value


def check_choice(params: tuple[Param, ...], name: str, new_value: Any) -> str | None:
    """A reason to refuse new_value for a parameter with choices, or None."""
    for p in params:
        if p.name == name and p.choices and new_value not in p.choices:
            return f"{name} must be one of {', '.join(p.choices)}, got {new_value!r}"
    return None
