"""What each node of a run declares, known before any process starts: `--set` overrides are
converted to the declared types and an unknown node or parameter is refused here.

An executable is found by its console-script entry point (setup.py); its module's
`declared_params()` lists the Params the node declares (q2p_msgs_py.params: name, default, whose
type is the parameter's, range, choices). Importing a node module imports rclpy but starts no ROS
context. An executable without `declared_params` (a user's own node) is not checked: its overrides
go to ROS as YAML values, as before.
"""

from __future__ import annotations

import difflib
import functools
import importlib
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import Any

import yaml
from q2p_msgs_py.params import Param, ParameterError, coerce_value

from . import config as cfg

# Parameters rclpy declares on every node; the launcher sets use_sim_time itself (--mode).
ROS_BUILTIN = {"use_sim_time": "set by the launcher from --mode (lockstep: true)"}


@functools.cache
def declared_params(executable: str) -> tuple[Param, ...] | None:
    """The Params the executable's node declares, None when it does not say (not a q2p node)."""
    found = entry_points(group="console_scripts", name=executable)
    for ep in found:
        module = importlib.import_module(ep.module)
        lister = getattr(module, "declared_params", None)
        if lister is not None:
            return tuple(lister())
    return None


def declared_by_node(profile: cfg.Profile) -> dict[str, dict[str, Param] | None]:
    """{node: {param name: Param}} for each process of the profile (None: not known)."""
    out: dict[str, dict[str, Param] | None] = {}
    for proc in profile.processes:
        params = declared_params(proc.executable)
        out[proc.node_name] = None if params is None else {p.name: p for p in params}
    return out


def _as_yaml(value: Any) -> Any:
    return yaml.safe_load(value) if isinstance(value, str) else value


def _unknown_param(node: str, param: str, known: Mapping[str, Param], executable: str) -> cfg.ConfigError:
    close = difflib.get_close_matches(param, list(known), n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    if param in ROS_BUILTIN:
        return cfg.ConfigError(f"--set {node}.{param}: {ROS_BUILTIN[param]}")
    return cfg.ConfigError(f"--set {node}.{param}: {node} ({executable}) declares no parameter {param!r}{hint}")


def typed_overrides(profile: cfg.Profile, overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, dict]:
    """The overrides {node or '/**': {param: value}} with each value converted to the type its
    node declares (coerce_value: lossless only). ConfigError, before anything starts, for a node
    the profile does not run, a parameter its node does not declare, or a value that does not
    convert (the message gives the parameter's type and range). A `/**` value must suit every node
    of the run that declares the name, and at least one must."""
    declared = declared_by_node(profile)
    executables = {p.node_name: p.executable for p in profile.processes}
    out: dict[str, dict] = {}
    for node, params in overrides.items():
        node = str(node)
        if node != cfg.WILDCARD and node not in declared:
            raise cfg.ConfigError(
                f"--set {node}.{next(iter(params), '')}: profile {profile.name!r} runs no node {node!r} "
                f"(its nodes: {', '.join(declared)}; '{cfg.WILDCARD}.PARAM' sets every node that declares PARAM)"
            )
        for param, value in params.items():
            if node == cfg.WILDCARD:
                owners = [(n, d[param]) for n, d in declared.items() if d is not None and param in d]
                unchecked = [n for n, d in declared.items() if d is None]
                if not owners and not unchecked:
                    raise cfg.ConfigError(
                        f"--set {node}.{param}: no node of profile {profile.name!r} declares {param!r}"
                    )
            elif declared[node] is None:
                owners, unchecked = [], [node]
            elif param not in declared[node]:
                raise _unknown_param(node, param, declared[node], executables[node])
            else:
                owners, unchecked = [(node, declared[node][param])], []
            if not owners:
                out.setdefault(node, {})[param] = _as_yaml(value)
                continue
            converted = []
            for owner, spec in owners:
                try:
                    converted.append(coerce_value(spec, value))
                except ParameterError as exc:
                    raise cfg.ConfigError(f"--set {node}.{param}={value!r} refused: {owner}'s {exc}") from None
            out.setdefault(node, {})[param] = converted[0]
    return out
