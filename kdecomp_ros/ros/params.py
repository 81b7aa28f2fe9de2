"""
Node parameters from a spec table: declared with descriptions, checked at start and at run time.

Each `ParamSpec` has a name, a default, a description and a converter that returns the
checked value or raises ValueError with the reason.  Parameters are declared with dynamic
typing so that `-p rate_hz:=200` (an integer) or `learning_rate: []` (which ROS YAML turns
into an unset value) reach the converter instead of failing inside rclpy; the converter
then decides.  Only specs marked `dynamic` may change at run time; the others are declared
read-only.  A rejected change leaves the node's state as it was.
"""

from dataclasses import dataclass
import math
from typing import Any, Callable, Dict, Optional, Sequence

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from ..errors import UserInputError

__all__ = ['ParamSpec', 'ParameterError', 'as_bool', 'as_float', 'as_float_list', 'as_int',
           'as_int_or_list', 'as_str', 'as_str_list', 'declare_parameters', 'on_set_parameters']


class ParameterError(UserInputError):
    """A parameter value the node cannot start with."""


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: default, description, converter, whether settable at run time."""

    name: str
    default: Any
    description: str
    convert: Callable[[Any], Any]
    dynamic: bool = False


def as_float(low: float = -math.inf, high: float = math.inf, low_open: bool = False):
    """Convert to a finite number in [low, high] (or (low, high] with low_open)."""
    def convert(value):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'expected a number, got {value!r}')
        value = float(value)
        if (not math.isfinite(value) or value > high or value < low
                or (low_open and value == low)):
            bound = '(' if low_open else '['
            raise ValueError(f'{value} is outside {bound}{low}, {high}]')
        return value
    return convert


def as_int(low: int = -2 ** 63, high: int = 2 ** 63 - 1):
    """Convert to an integer in [low, high]."""
    def convert(value):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f'expected an integer, got {value!r}')
        if not low <= value <= high:
            raise ValueError(f'{value} is outside [{low}, {high}]')
        return int(value)
    return convert


def as_bool(value) -> bool:
    """Convert to a boolean."""
    if not isinstance(value, bool):
        raise ValueError(f'expected true or false, got {value!r}')
    return value


def as_str(choices: Optional[Sequence[str]] = None):
    """Convert to a string, one of `choices` when given."""
    def convert(value):
        if not isinstance(value, str):
            raise ValueError(f'expected a string, got {value!r}')
        if choices is not None and value not in choices:
            raise ValueError(f'{value!r} is not one of {", ".join(choices)}')
        return value
    return convert


def _sequence(value) -> list:
    if value is None:          # ROS YAML turns [] into an unset parameter
        return []
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        raise ValueError(f'expected a list, got {value!r}')
    return list(value)


def as_float_list(lengths: Optional[Sequence[int]] = None, low: float = -math.inf,
                  high: float = math.inf):
    """Convert to a list of finite numbers in [low, high], of one of `lengths` when given."""
    item = as_float(low, high)

    def convert(value):
        values = [item(v) for v in _sequence(value)]
        if lengths is not None and len(values) not in lengths:
            raise ValueError(f'expected {" or ".join(map(str, lengths))} values, '
                             f'got {len(values)}')
        return values
    return convert


def as_str_list(non_empty: bool = True, unique: bool = True):
    """Convert to a list of non-empty strings, unique when asked."""
    def convert(value):
        values = _sequence(value)
        if any(not isinstance(v, str) or not v for v in values):
            raise ValueError(f'expected non-empty strings, got {values!r}')
        if non_empty and not values:
            raise ValueError('expected at least one name')
        if unique and len(set(values)) != len(values):
            raise ValueError(f'names repeat: {values}')
        return values
    return convert


def as_int_or_list(low: int = 1):
    """Convert to a non-empty list of integers >= low; one integer gives a list of one."""
    item = as_int(low)

    def convert(value):
        if isinstance(value, int) and not isinstance(value, bool):
            return [item(value)]
        values = [item(v) for v in _sequence(value)]
        if not values:
            raise ValueError('expected an integer or a list of integers')
        return values
    return convert


def declare_parameters(node, specs: Sequence[ParamSpec]) -> Dict[str, Any]:
    """Declare every spec on `node`; return the converted values or raise ParameterError."""
    values = {}
    for spec in specs:
        descriptor = ParameterDescriptor(description=spec.description, dynamic_typing=True,
                                         read_only=not spec.dynamic)
        value = node.declare_parameter(spec.name, spec.default, descriptor).value
        try:
            values[spec.name] = spec.convert(value)
        except ValueError as exc:
            raise ParameterError(f'parameter {spec.name}: {exc}') from None
    return values


def on_set_parameters(node, specs: Sequence[ParamSpec],
                      apply: Callable[[Dict[str, Any]], Optional[str]]) -> None:
    """
    Check run-time changes with the specs, then hand them to `apply` (all or nothing).

    `apply` gets the converted changes and returns None to accept them or a reason to
    refuse; it must change no state when it refuses.
    """
    by_name = {s.name: s for s in specs}

    def callback(parameters) -> SetParametersResult:
        changes = {}
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue            # rclpy's own parameters (use_sim_time, ...)
            if not spec.dynamic:
                return SetParametersResult(successful=False,
                                           reason=f'{spec.name} cannot change at run time')
            try:
                changes[spec.name] = spec.convert(parameter.value)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=f'{spec.name}: {exc}')
        reason = apply(changes) if changes else None
        return SetParametersResult(successful=reason is None, reason=reason or '')

    node.add_on_set_parameters_callback(callback)
