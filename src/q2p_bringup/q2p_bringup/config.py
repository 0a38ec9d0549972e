"""Profiles and scenarios as data: where config/ is, what a profile starts, what a scenario sets.

No ROS import. A profile (config/<profile>.yaml) and a scenario (config/scenarios/<name>.yaml) are
ROS 2 parameter files (`node_name: ros__parameters: ...`) that every process of the run is given.
Both may hold a section for the pseudo-node `q2p_launch` that only the launcher reads (ROS nodes
ignore sections of other node names):

profile:
    q2p_launch:
      ros__parameters:
        modes: [lockstep, realtime]      # the first is the default
        clock_owner: quad_sim            # node that publishes /clock in lock-step (omit: none)
        default_scenario: pitch_disturbance
        lockstep_params: [quad_sim.lockstep, target_model.lockstep_wait_for_policy]
        processes:                       # started in this order, one process each
          mpc: {executable: mpc_node}                  # node name: executable
          quad_sim: {executable: quad_sim_node, params_files: [extra.yaml]}
scenario:
    q2p_launch:
      ros__parameters:
        duration_s: 15.0
        description: "..."

`lockstep_params` are booleans the launcher sets to (mode == lockstep) with `-p`, as it sets
use_sim_time. String parameter values may contain `${data_dir}` (Q2P_DATA_DIR, or ../shared/data
beside the repo) and `${config_dir}`; the launcher writes the resolved files into the run directory.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

LAUNCH_SECTION = "q2p_launch"
PARAMS_KEY = "ros__parameters"
MODES = ("lockstep", "realtime")
DATA_DIR_ENV = "Q2P_DATA_DIR"
CONFIG_DIR_ENV = "Q2P_CONFIG_DIR"
PACKAGE = "q2p_bringup"


class ConfigError(ValueError):
    pass


# --- where things are -----------------------------------------------------------------------
def source_repo() -> Path | None:
    """The repository root when this module runs from the source tree (editable install)."""
    repo = Path(__file__).resolve().parents[3]
    if (repo / "src" / PACKAGE / "setup.py").is_file() and (repo / "config").is_dir():
        return repo
    return None


def _share_dir() -> Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, OSError, ValueError):
        pass
    # pip installs data_files under the interpreter's prefix even without AMENT_PREFIX_PATH.
    candidate = Path(sys.prefix) / "share" / PACKAGE
    return candidate if candidate.is_dir() else None


def config_dir() -> Path:
    """Q2P_CONFIG_DIR, else the source tree's config/ (so edits apply without reinstalling),
    else the installed share/q2p_bringup/config."""
    if os.environ.get(CONFIG_DIR_ENV):
        return Path(os.environ[CONFIG_DIR_ENV]).resolve()
    repo = source_repo()
    if repo is not None:
        return repo / "config"
    share = _share_dir()
    if share is not None and (share / "config").is_dir():
        return share / "config"
    raise ConfigError(
        f"no config directory: set {CONFIG_DIR_ENV}, run from the source tree, or install {PACKAGE}"
    )


def data_dir() -> Path:
    """Q2P_DATA_DIR, else ../shared/data beside the repository. Data is never copied into the repo."""
    if os.environ.get(DATA_DIR_ENV):
        return Path(os.environ[DATA_DIR_ENV]).resolve()
    repo = source_repo()
    if repo is not None:
        return (repo.parent / "shared" / "data").resolve()
    raise ConfigError(f"set {DATA_DIR_ENV} to the directory holding the flight logs")


def list_profiles(cfg_dir: Path | None = None) -> list[str]:
    cfg_dir = cfg_dir or config_dir()
    return sorted(p.stem for p in cfg_dir.glob("*.yaml") if LAUNCH_SECTION in _load_yaml(p))


def list_scenarios(cfg_dir: Path | None = None) -> list[str]:
    cfg_dir = cfg_dir or config_dir()
    return sorted(p.stem for p in (cfg_dir / "scenarios").glob("*.yaml"))


# --- the data -------------------------------------------------------------------------------
@dataclass(frozen=True)
class ProcessSpec:
    node_name: str
    executable: str
    params_files: tuple[Path, ...] = ()


@dataclass
class Profile:
    name: str
    path: Path
    processes: list[ProcessSpec]
    modes: list[str]
    clock_owner: str | None
    lockstep_params: list[str]
    default_scenario: str | None
    node_params: dict[str, dict] = field(default_factory=dict)  # node -> parameters

    def process(self, node_name: str) -> ProcessSpec:
        for p in self.processes:
            if p.node_name == node_name:
                return p
        raise KeyError(node_name)


@dataclass
class Scenario:
    name: str
    path: Path
    duration_s: float
    description: str
    node_params: dict[str, dict] = field(default_factory=dict)


def _load_yaml(path: Path) -> dict:
    with open(path) as handle:
        data = yaml.safe_load(handle) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of node names")
    return data


def _node_params(data: dict, path: Path) -> dict[str, dict]:
    out = {}
    for node, section in data.items():
        if node == LAUNCH_SECTION:
            continue
        if not isinstance(section, dict) or set(section) != {PARAMS_KEY}:
            raise ConfigError(f"{path}: section {node!r} must hold exactly {PARAMS_KEY!r}")
        out[node] = dict(section[PARAMS_KEY] or {})
    return out


def _launch_params(data: dict, path: Path) -> dict:
    section = data.get(LAUNCH_SECTION)
    if section is None:
        return {}
    if not isinstance(section, dict) or PARAMS_KEY not in section:
        raise ConfigError(f"{path}: section {LAUNCH_SECTION!r} must hold {PARAMS_KEY!r}")
    return dict(section[PARAMS_KEY] or {})


def load_profile(name_or_path: str | Path, cfg_dir: Path | None = None) -> Profile:
    cfg_dir = cfg_dir or config_dir()
    path = Path(name_or_path)
    if path.suffix != ".yaml":
        path = cfg_dir / f"{name_or_path}.yaml"
    if not path.is_file():
        raise ConfigError(f"no profile {name_or_path!r}: {path} does not exist (have: {list_profiles(cfg_dir)})")
    data = _load_yaml(path)
    launch = _launch_params(data, path)
    if not launch.get("processes"):
        raise ConfigError(f"{path}: {LAUNCH_SECTION}.processes lists no process, so it is not a profile")
    processes = []
    for node_name, spec in launch["processes"].items():
        if not isinstance(spec, dict) or "executable" not in spec:
            raise ConfigError(f"{path}: process {node_name!r} needs an executable")
        extra = tuple((path.parent / f).resolve() for f in spec.get("params_files", []) or [])
        processes.append(ProcessSpec(str(node_name), str(spec["executable"]), extra))
    modes = list(launch.get("modes", ["realtime"]))
    bad = [m for m in modes if m not in MODES]
    if bad:
        raise ConfigError(f"{path}: unknown modes {bad}, expected some of {list(MODES)}")
    clock_owner = launch.get("clock_owner") or None
    names = [p.node_name for p in processes]
    if clock_owner is not None and clock_owner not in names:
        raise ConfigError(f"{path}: clock_owner {clock_owner!r} is not one of the processes {names}")
    lockstep_params = list(launch.get("lockstep_params", []) or [])
    for item in lockstep_params:
        node, _, param = str(item).partition(".")
        if node not in names or not param:
            raise ConfigError(f"{path}: lockstep_params entry {item!r} is not <process node>.<parameter>")
    return Profile(
        name=path.stem,
        path=path.resolve(),
        processes=processes,
        modes=modes,
        clock_owner=clock_owner,
        lockstep_params=lockstep_params,
        default_scenario=launch.get("default_scenario"),
        node_params=_node_params(data, path),
    )


def load_scenario(name_or_path: str | Path, cfg_dir: Path | None = None) -> Scenario:
    cfg_dir = cfg_dir or config_dir()
    path = Path(name_or_path)
    if path.suffix != ".yaml":
        path = cfg_dir / "scenarios" / f"{name_or_path}.yaml"
    if not path.is_file():
        raise ConfigError(
            f"no scenario {name_or_path!r}: {path} does not exist (have: {list_scenarios(cfg_dir)})"
        )
    data = _load_yaml(path)
    launch = _launch_params(data, path)
    duration_s = float(launch.get("duration_s", 0.0))
    if not duration_s > 0.0:
        raise ConfigError(f"{path}: {LAUNCH_SECTION}.duration_s must be > 0")
    return Scenario(
        name=path.stem,
        path=path.resolve(),
        duration_s=duration_s,
        description=str(launch.get("description", "")),
        node_params=_node_params(data, path),
    )


# --- resolved files for one run ---------------------------------------------------------------
def substitutions(cfg_dir: Path) -> dict[str, str]:
    subs = {"${config_dir}": str(cfg_dir)}
    try:
        subs["${data_dir}"] = str(data_dir())
    except ConfigError:
        pass
    return subs


def substitute(value, subs: dict[str, str], where: str):
    if isinstance(value, str):
        for key, repl in subs.items():
            value = value.replace(key, repl)
        if "${" in value:
            raise ConfigError(f"{where}: unresolved substitution in {value!r} (set {DATA_DIR_ENV}?)")
        return value
    if isinstance(value, list):
        return [substitute(v, subs, where) for v in value]
    if isinstance(value, dict):
        return {k: substitute(v, subs, f"{where}.{k}") for k, v in value.items()}
    return value


def resolve_params_file(src: Path, dst: Path, subs: dict[str, str]) -> Path:
    """Writes src with substitutions applied to dst (the run's copy, kept for provenance)."""
    data = substitute(_load_yaml(src), subs, src.name)
    dst.parent.mkdir(parents=True, exist_ok=True)
    with open(dst, "w") as handle:
        yaml.dump(data, handle, Dumper=_PlainDumper, sort_keys=False)
    return dst


class _PlainDumper(yaml.SafeDumper):
    """No anchors or aliases in the output: rcl's parameter parser does not take them."""

    def ignore_aliases(self, data):
        return True


def flatten_params(params: dict, prefix: str = "") -> list[str]:
    """Nested parameter dicts as ROS names: {"a": {"b": 1}} -> ["a.b"]."""
    keys = []
    for k, v in params.items():
        if isinstance(v, dict):
            keys += flatten_params(v, f"{prefix}{k}.")
        else:
            keys.append(f"{prefix}{k}")
    return keys


def merged_node_params(profile: Profile, scenario: Scenario | None) -> dict[str, dict]:
    """What each node gets from the files, later files winning (the order of --params-file)."""
    out = {node: dict(params) for node, params in profile.node_params.items()}
    if scenario is not None:
        for node, params in scenario.node_params.items():
            out.setdefault(node, {}).update(params)
    return out
