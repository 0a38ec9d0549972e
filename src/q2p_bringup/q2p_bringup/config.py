"""Profiles and scenarios as data: where config/ is, what a profile starts, what a scenario sets.

No ROS import. `config/profiles.yaml` (read by the launcher only) says for each profile which
processes it starts and which ROS parameter files (`node_name: ros__parameters: ...`, e.g.
config/sim.yaml, config/field.yaml) every process gets, in order, plus parameters of its own that
go after those files (one vehicle block for the simulator and the MPC, say):

    profiles:
      sim:
        modes: [lockstep, realtime]        # the first is the default
        clock_owner: quad_sim              # publishes /clock in lock-step (omit: none)
        default_scenario: pitch_disturbance
        lockstep_params: [quad_sim.lockstep]   # booleans set to (mode == lockstep) with -p
        params_files: [sim.yaml]
        node_params: {quad_sim: {...}, mpc: {...}}
        processes:                         # node name: executable, started in this order
          quad_sim: {executable: quad_sim_node, params_files: [extra.yaml]}

A scenario (config/scenarios/<name>.yaml) is a parameter file that comes after the profile's, with a
section for the pseudo-node `q2p_launch` that only the launcher reads (nodes ignore other names):

    q2p_launch:
      ros__parameters: {duration_s: 15.0, description: "..."}

String values may contain `${data_dir}` (Q2P_DATA_DIR, else the repository's data/: data_dir()),
`${config_dir}` and `${free_udp_port}` (one free loopback UDP port per run); the launcher writes
the resolved files, YAML anchors expanded, into the run directory.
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
    """Q2P_DATA_DIR (a user's own logs), else the source tree's data/ (the logs the repository
    ships), else the installed share/q2p_bringup/data."""
    if os.environ.get(DATA_DIR_ENV):
        return Path(os.environ[DATA_DIR_ENV]).resolve()
    repo = source_repo()
    if repo is not None and (repo / "data").is_dir():
        return repo / "data"
    share = _share_dir()
    if share is not None and (share / "data").is_dir():
        return share / "data"
    raise ConfigError(
        f"no data directory: set {DATA_DIR_ENV} to the directory holding the flight logs, run from "
        f"the source tree, or install {PACKAGE}"
    )


PROFILES_FILE = "profiles.yaml"


def list_profiles(cfg_dir: Path | None = None) -> list[str]:
    cfg_dir = cfg_dir or config_dir()
    path = cfg_dir / PROFILES_FILE
    return sorted((_load_yaml(path).get("profiles") or {}).keys()) if path.is_file() else []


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
    path: Path  # the profiles file it comes from
    processes: list[ProcessSpec]
    modes: list[str]
    clock_owner: str | None
    lockstep_params: list[str]
    default_scenario: str | None
    params_files: list[Path] = field(default_factory=list)  # every process gets these, in order
    inline_params: dict[str, dict] = field(default_factory=dict)  # node -> params after the files
    node_params: dict[str, dict] = field(default_factory=dict)  # what the nodes get, merged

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
    """A profile of config/profiles.yaml by name, or the only profile of another profiles file."""
    cfg_dir = cfg_dir or config_dir()
    given = Path(name_or_path)
    if given.suffix == ".yaml":
        path = given.resolve()
        profiles = (_load_yaml(path).get("profiles") or {}) if path.is_file() else {}
        if len(profiles) != 1:
            raise ConfigError(f"{path}: expected one profile under 'profiles', found {list(profiles)}")
        name, spec = next(iter(profiles.items()))
    else:
        path = cfg_dir / PROFILES_FILE
        profiles = (_load_yaml(path).get("profiles") or {}) if path.is_file() else {}
        if str(name_or_path) not in profiles:
            raise ConfigError(f"no profile {name_or_path!r} in {path} (have: {sorted(profiles)})")
        name, spec = str(name_or_path), profiles[str(name_or_path)]
    where = f"{path}: profile {name!r}"
    if not isinstance(spec, dict) or not spec.get("processes"):
        raise ConfigError(f"{where} lists no processes")
    processes = []
    for node_name, proc in spec["processes"].items():
        if not isinstance(proc, dict) or "executable" not in proc:
            raise ConfigError(f"{where}: process {node_name!r} needs an executable")
        extra = tuple((path.parent / f).resolve() for f in proc.get("params_files", []) or [])
        processes.append(ProcessSpec(str(node_name), str(proc["executable"]), extra))
    modes = list(spec.get("modes", ["realtime"]))
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        raise ConfigError(f"{where}: modes {modes}, expected some of {list(MODES)}")
    names = [p.node_name for p in processes]
    clock_owner = spec.get("clock_owner") or None
    if clock_owner is not None and clock_owner not in names:
        raise ConfigError(f"{where}: clock_owner {clock_owner!r} is not one of the processes {names}")
    if "lockstep" in modes and clock_owner is None:
        raise ConfigError(f"{where}: lock-step needs a clock_owner")
    lockstep_params = [str(x) for x in spec.get("lockstep_params", []) or []]
    for item in lockstep_params:
        node, _, param = item.partition(".")
        if node not in names or not param:
            raise ConfigError(f"{where}: lockstep_params entry {item!r} is not <process node>.<parameter>")
    params_files = []
    node_params: dict[str, dict] = {}
    for f in spec.get("params_files", []) or []:
        file_path = (path.parent / f).resolve()
        if not file_path.is_file():
            raise ConfigError(f"{where}: params file {file_path} does not exist")
        params_files.append(file_path)
        for node, params in _node_params(_load_yaml(file_path), file_path).items():
            node_params.setdefault(node, {}).update(params)
    inline = {str(n): dict(p or {}) for n, p in (spec.get("node_params") or {}).items()}
    for node, params in inline.items():
        node_params.setdefault(node, {}).update(params)
    return Profile(
        name=name,
        path=path,
        processes=processes,
        modes=modes,
        clock_owner=clock_owner,
        lockstep_params=lockstep_params,
        default_scenario=spec.get("default_scenario"),
        params_files=params_files,
        inline_params=inline,
        node_params=node_params,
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
def free_udp_port() -> int:
    """A UDP port nothing on 127.0.0.1 uses now (parallel rehearsals each get their own)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def substitutions(cfg_dir: Path) -> dict[str, str]:
    """The values of ${...} for one run (one free UDP port for the whole run)."""
    subs = {"${config_dir}": str(cfg_dir), "${free_udp_port}": str(free_udp_port())}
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
    return write_params_file(_load_yaml(src), dst, subs, src.name)


def write_params_file(data: dict, dst: Path, subs: dict[str, str], where: str = "") -> Path:
    data = substitute(data, subs, where or dst.name)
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
