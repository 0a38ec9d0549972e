"""ROS 2 parameter files as rcl reads them, without ROS: the sections of a file and what a node gets
from a list of files. The launcher, the MPC's prebuild and the tests resolve files through this one
merge, so a wildcard (`/**`) value is never dropped by a reader that looks at one section only.

A file is `node_name: ros__parameters: {...}` sections (or `/**:` for every node that declares the
name); no YAML anchors or aliases, which rcl refuses."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import yaml

WILDCARD = "/**"  # a ROS 2 parameter-file section for every node that declares the name
PARAMS_KEY = "ros__parameters"

Sections = dict[str, dict]  # {node name or WILDCARD: {flat parameter name: value}}


class ConfigError(ValueError):
    """A parameter file (or a profile or scenario built on them) that cannot be used, with where."""


def load_yaml(path: Path) -> dict:
    """A YAML mapping, refused if it uses anchors or aliases: rcl's parser does not take them
    ("Will not support aliasing"), and every file of config/ must work with `ros2 run` as it is."""
    text = Path(path).read_text()
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
            line = event.start_mark.line + 1
            raise ConfigError(f"{path}:{line}: YAML anchors and aliases are not ROS 2 parameter files")
    data = yaml.safe_load(text) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of node names")
    return data


def flat_params(params: dict, prefix: str = "") -> dict:
    """Nested parameter dicts as ROS names: {"a": {"b": 1}} -> {"a.b": 1}."""
    out = {}
    for k, v in params.items():
        if isinstance(v, dict):
            out.update(flat_params(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def parse_sections(data: dict, path: Path, ignore: Iterable[str] = ()) -> Sections:
    """The sections of a parsed parameter file; names in `ignore` are left out (sections a tool
    reads itself and no node declares)."""
    ignored = set(ignore)
    out: Sections = {}
    for name, section in data.items():
        if name in ignored:
            continue
        name = str(name)
        key = name if name == WILDCARD else name.removeprefix("/")
        if key != WILDCARD and (not key or "/" in key or "*" in key):
            raise ConfigError(f"{path}: section {name!r}: expected a node name (root namespace) or {WILDCARD!r}")
        if not isinstance(section, dict) or set(section) != {PARAMS_KEY}:
            raise ConfigError(f"{path}: section {name!r} must hold exactly {PARAMS_KEY!r}")
        params = section[PARAMS_KEY] or {}
        if not isinstance(params, dict):
            raise ConfigError(f"{path}: {name}.{PARAMS_KEY} must be a mapping")
        out[key] = flat_params(params)
    return out


def load_sections(path: Path, ignore: Iterable[str] = ()) -> Sections:
    """The parameter sections of a ROS 2 parameter file."""
    return parse_sections(load_yaml(path), path, ignore)


def effective_params(layers: list[Sections], node_name: str) -> dict:
    """What a node named node_name gets from parameter files given in this order, as rcl decides:
    rcl keeps one entry per section name, in the order it first meets the name over all files; a
    later file updates that entry; a node applies the entries that match it (its name, `/**`) in
    that order. So a node's own section beats the wildcard when `/**` comes first (as in sim.yaml),
    and a later file wins within one section name."""
    entries: Sections = {}
    for sections in layers:
        for name, params in sections.items():
            entries.setdefault(name, {}).update(params)
    out: dict = {}
    for name, params in entries.items():
        if name in (WILDCARD, node_name):
            out.update(params)
    return out


def node_params(paths: Iterable[Path], node_name: str) -> dict:
    """What `ros2 run ... --params-file A --params-file B ...` gives the node from these files."""
    return effective_params([load_sections(Path(p)) for p in paths], node_name)


def own_keys(layers: list[Sections], node_name: str) -> list[str]:
    """The parameters set in sections named after the node (not the wildcard), in order."""
    keys: dict[str, None] = {}
    for sections in layers:
        keys.update(dict.fromkeys(sections.get(node_name, {})))
    return list(keys)


def wildcard_keys(layers: list[Sections]) -> list[str]:
    """The parameters set in `/**` sections, in order."""
    keys: dict[str, None] = {}
    for sections in layers:
        keys.update(dict.fromkeys(sections.get(WILDCARD, {})))
    return list(keys)
