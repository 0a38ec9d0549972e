"""Parameter descriptions without ROS: what a node declares (name, default, description, range,
choices) and the check of a value against it.

A core describes its own settings as a typed config, a frozen dataclass deriving from ParamConfig
whose `param_field` fields put the description and range in their metadata: each default and range
is written once, and everything that checks a value (the node, the launcher's `--set`, the gym's
episode options) reads it from there. node_utils.declare_parameters turns `Config.params()` into
ROS parameters; `Config.from_values(values)` builds the typed config from their values.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

_METADATA_KEY = "q2p_param"
_CONFIG_KEY = "q2p_config"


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


def config_field(config_type: type):
    """A dataclass field holding another ParamConfig, built from the same flat values (a node has
    one parameter namespace; its config is typed in parts, such as the target model's shield)."""
    return dataclasses.field(default_factory=config_type, metadata={_CONFIG_KEY: config_type})


class ParamConfig:
    """Base of a node's typed config (a frozen dataclass of param_field and config_field fields)."""

    @classmethod
    def params(cls) -> list[Param]:
        """Every parameter of the config, its parts' after its own, with the class's defaults."""
        out = dataclass_params(cls)
        for f in dataclasses.fields(cls):
            part = f.metadata.get(_CONFIG_KEY)
            if part is not None:
                out += [p for p in part.params() if p.name not in {q.name for q in out}]
        return out

    @classmethod
    def param(cls, name: str) -> Param:
        """The declared parameter `name` (KeyError naming the config's parameters when it has none)."""
        for p in cls.params():
            if p.name == name:
                return p
        raise KeyError(f"{cls.__name__} has no parameter {name!r} (it has: {', '.join(p.name for p in cls.params())})")

    @classmethod
    def from_values(cls, values: Mapping[str, Any]):
        """From a node's parameter values (other names ignored, a missing one its default), each
        checked against its declared range: ParameterError naming a bad one. Lists become tuples."""
        kwargs = {}
        for f in dataclasses.fields(cls):
            part = f.metadata.get(_CONFIG_KEY)
            if part is not None:
                kwargs[f.name] = part.from_values(values)
            elif _METADATA_KEY in f.metadata:
                param = Param(f.name, _plain(f.default), **f.metadata[_METADATA_KEY])
                value = check_value(param, values.get(f.name, param.default))
                kwargs[f.name] = tuple(value) if isinstance(value, list) else value
        return cls(**kwargs)

    def values(self) -> dict[str, Any]:
        """The flat {parameter: value} of this config (from_values gives it back)."""
        declared = {p.name for p in type(self).params()}
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if _CONFIG_KEY in f.metadata:
                out.update(value.values())
            elif f.name in declared:
                out[f.name] = _plain(value)
        return out


# --- a value given as text or as another type, converted to the declared one ---------------------
_MAX_EXACT_INT = 2**53  # every integer up to this is exactly a double
_TRUE = ("true", "yes", "on")
_FALSE = ("false", "no", "off")


def _kind(example: Any) -> type:
    if isinstance(example, bool):
        return bool
    if isinstance(example, int):
        return int
    if isinstance(example, float):
        return float
    if isinstance(example, (list, tuple)):
        return list
    return str


_ROS_TYPE = {bool: "bool", int: "integer", float: "double", str: "string"}


def type_name(param: Param) -> str:
    """The parameter's ROS type: bool, integer, double, string, or one of those with [] (an array)."""
    if _kind(param.default) is list:
        items = param.default
        return f"{_ROS_TYPE[_kind(items[0])]}[]" if items else "array"
    return _ROS_TYPE[_kind(param.default)]


def describe_type(param: Param) -> str:
    """"double in [-1.0, 1000000.0]", "string, one of ['rti', 'ipopt']", "integer >= 1", ..."""
    text = type_name(param)
    if param.min is not None and param.max is not None:
        text += f" in [{param.min}, {param.max}]"
    elif param.min is not None:
        text += f" >= {param.min}"
    elif param.max is not None:
        text += f" <= {param.max}"
    if param.choices:
        text += f", one of {list(param.choices)}"
    return text


class _Refused(ValueError):
    pass


def _scalar(kind: type, value: Any) -> Any:
    """value as kind where that loses nothing, else _Refused saying why."""
    if kind is str:
        if isinstance(value, str):
            return value
        raise _Refused(f"{value!r} is not a string")
    if isinstance(value, str):
        text = value.strip()
        if kind is bool:
            if text.lower() in _TRUE:
                return True
            if text.lower() in _FALSE:
                return False
            raise _Refused(f"{value!r} is not true or false")
        try:
            value = int(text)
        except ValueError:
            try:
                value = float(text)
            except ValueError:
                raise _Refused(f"{value!r} is not a number") from None
    if kind is bool:
        if isinstance(value, (bool, np.bool_)):  # numpy's too
            return bool(value)
        raise _Refused(f"{value!r} is not true or false")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise _Refused(f"{value!r} is not a number")
    # numpy scalars (a caller's np.int64, np.float32) as the Python int or float they equal
    value = int(value) if isinstance(value, numbers.Integral) else float(value)
    if kind is float:
        if isinstance(value, int):
            if abs(value) > _MAX_EXACT_INT:
                raise _Refused(f"{value} is not exactly a double")
            return float(value)
        return value
    # an integer parameter: a whole float is one (3.0), anything else would be rounded.
    if isinstance(value, float):
        if not math.isfinite(value) or value != math.floor(value):
            raise _Refused(f"{value!r} is not a whole number")
        return int(value)
    return value


def coerce_value(param: Param, value: Any) -> Any:
    """`value` (a Python value, or the text of a command line such as `--set`) as the parameter's
    declared type where that loses nothing (-1 for a double, 3.0 for an integer, "1e-3" for a
    double, [1, 2] for a double array), then checked against its range and choices (check_value).
    Anything else raises ParameterError naming the parameter, its type and its range."""
    kind = _kind(param.default)
    try:
        if kind is list:
            if isinstance(value, str):
                import yaml  # a flow sequence on a command line: [1, 2, 3]

                try:
                    value = yaml.safe_load(value)
                except yaml.YAMLError:
                    raise _Refused(f"{value!r} is not a list") from None
            if not isinstance(value, (list, tuple)):
                raise _Refused(f"{value!r} is not a list")
            items = param.default
            value = [_scalar(_kind(items[0]), v) for v in value] if items else list(value)
        else:
            value = _scalar(kind, value)
        return check_value(param, value)
    except (_Refused, ParameterError) as exc:
        why = str(exc).removeprefix(f"parameter {param.name!r} = ")  # check_value's own prefix
        kind = describe_type(param)
        article = "an" if kind[0] in "aeiou" else "a"
        raise ParameterError(f"parameter {param.name!r} is {article} {kind}: {why}") from None
