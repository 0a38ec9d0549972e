"""Parameter descriptions without ROS: what a node declares (name, default, description, range,
choices) and the check of a value against it.

A core describes its own settings here, next to its dataclass (`param_field` puts the description
and range in a field's metadata, `dataclass_params` lists them with the dataclass's defaults), so
each default and range is written once; node_utils.declare_parameters turns the list into ROS
parameters and checks the start-up values with `check_value`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

_METADATA_KEY = "q2p_param"


class ParameterError(ValueError):
    pass


@dataclass(frozen=True)
class Param:
    """One declared parameter: name, default (its type is the parameter's), description, range."""

    name: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    choices: Sequence[str] | None = None


def check_value(param: Param, value: Any) -> Any:
    """`value` for `param`, an int widened to float for a float parameter; raises ParameterError
    naming the parameter when it is outside the range or not one of the choices."""
    if isinstance(param.default, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        # NaN compares false with everything: say so instead of letting it through a range.
        if param.min is not None or param.max is not None:
            if isinstance(value, float) and math.isnan(value):
                raise ParameterError(f"parameter {param.name!r} = {value} is not a number")
        if param.min is not None and value < param.min:
            raise ParameterError(f"parameter {param.name!r} = {value} is below its minimum {param.min}")
        if param.max is not None and value > param.max:
            raise ParameterError(f"parameter {param.name!r} = {value} is above its maximum {param.max}")
    if param.choices and value not in param.choices:
        raise ParameterError(f"parameter {param.name!r} = {value!r} is not one of {list(param.choices)}")
    return value


def check_values(params: Iterable[Param], values: Mapping[str, Any]) -> dict[str, Any]:
    """{name: checked value} for every param, a missing name taking the param's default."""
    return {p.name: check_value(p, values.get(p.name, p.default)) for p in params}


def param_field(
    default: Any,
    description: str,
    min: float | None = None,  # noqa: A002 - the Param field names
    max: float | None = None,  # noqa: A002
    choices: Sequence[str] | None = None,
):
    """A dataclass field whose metadata describes it as a parameter (see dataclass_params)."""
    info = {"description": description, "min": min, "max": max, "choices": choices}
    return dataclasses.field(default=default, metadata={_METADATA_KEY: info})


def _plain(value: Any) -> Any:
    # ROS parameters are lists, not tuples (and YAML gives lists back).
    return list(value) if isinstance(value, tuple) else value


def dataclass_params(instance_or_class: Any) -> list[Param]:
    """The Params of a dataclass's param_field fields, in field order, with the instance's values
    as defaults (a class: its own defaults)."""
    instance = instance_or_class() if isinstance(instance_or_class, type) else instance_or_class
    out = []
    for f in dataclasses.fields(instance):
        info = f.metadata.get(_METADATA_KEY)
        if info is not None:
            out.append(Param(f.name, _plain(getattr(instance, f.name)), **info))
    return out


def dataclass_param_names(cls: type) -> tuple[str, ...]:
    """The names of a dataclass's param_field fields."""
    return tuple(f.name for f in dataclasses.fields(cls) if _METADATA_KEY in f.metadata)
