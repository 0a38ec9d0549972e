"""Profiles and scenarios as data: where config/ is, what a profile starts, what a scenario sets, and
the rules that keep values equal across nodes.

No ROS import. `config/profiles.yaml` (read by the launcher only) says for each profile which
processes it starts and which ROS parameter files every process gets, in order, plus parameters of
its own that go after those files:

    profiles:
      sim:
        modes: [lockstep, realtime]        # the first is the default
        clock_owner: quad_sim              # publishes /clock in lock-step (omit: none)
        platform: [quad_sim]               # real time: started last (see Profile.platform)
        default_scenario: pitch_disturbance
        lockstep_params: [quad_sim.lockstep]   # booleans set to (mode == lockstep) with -p
        params_files: [sim.yaml, vehicles/quad_2kg_tw2.yaml]
        node_params: {target_model: {...}}
        processes:                         # node name: executable, started in this order
          quad_sim: {executable: quad_sim_node, params_files: [extra.yaml]}
          mpc: {executable: mpc_node, cpu_affinity: [1], sched_policy: fifo, sched_priority: 80, nice: -10}

The scheduling keys of a process (`Scheduling`: cpu_affinity, sched_policy, sched_priority, nice)
apply in real-time mode only; `check_cpu_affinity` refuses CPUs the computer does not have.

A parameter file is a ROS 2 one (`node_name: ros__parameters: ...`, or `/**:` for every node that
declares the name); no YAML anchors or aliases, which rcl refuses. `effective_params` says what a
node gets from a list of them, as rcl decides it. A scenario (config/scenarios/<name>.yaml) is a
parameter file that comes after the profile's, with a section for the pseudo-node `q2p_launch` that
only the launcher reads (nodes ignore other names):

    q2p_launch:
      ros__parameters: {duration_s: 15.0, description: "..."}

`RULES` is the table of values that must agree across nodes: a parameter that follows another is
derived from it when no file sets it, and a run where they disagree is refused (`check_rules`).

String values may contain `${data_dir}` (Q2P_DATA_DIR, else the repository's data/: data_dir()),
`${config_dir}` and `${free_udp_port}` (one free loopback UDP port per run); the launcher writes
the resolved files into the run directory.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from q2p_runtime.param_files import (  # rcl's file merge lives in the runtime
    PARAMS_KEY,
    WILDCARD,
    ConfigError,
    Sections,
    effective_params,
    flat_params,
    load_yaml,
)

from q2p_runtime import param_files

LAUNCH_SECTION = "q2p_launch"
MODES = ("lockstep", "realtime")
DATA_DIR_ENV = "Q2P_DATA_DIR"
CONFIG_DIR_ENV = "Q2P_CONFIG_DIR"
PACKAGE = "q2p_bringup"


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
    return sorted((load_yaml(path).get("profiles") or {}).keys()) if path.is_file() else []


def list_scenarios(cfg_dir: Path | None = None) -> list[str]:
    cfg_dir = cfg_dir or config_dir()
    return sorted(p.stem for p in (cfg_dir / "scenarios").glob("*.yaml"))


# --- the data -------------------------------------------------------------------------------
# How a real-time process is scheduled (config/profiles.yaml, per process; the launcher applies it
# when it starts the process, in real-time mode only: in lock-step every node waits for its input,
# there is no deadline to hold and pinning would only take cores from the loop).
SCHED_POLICIES = ("other", "fifo", "rr")  # SCHED_OTHER (the default), SCHED_FIFO, SCHED_RR
RT_PRIORITY_RANGE = (1, 99)  # sched_priority of SCHED_FIFO / SCHED_RR on Linux
NICE_RANGE = (-20, 19)
SCHEDULING_KEYS = ("cpu_affinity", "sched_policy", "sched_priority", "nice")


@dataclass(frozen=True)
class Scheduling:
    """cpu_affinity: the CPUs (indices, as os.sched_setaffinity takes them) the process may run on;
    sched_policy/sched_priority: a real-time class (fifo or rr, priority 1-99: it runs before every
    ordinary process of its CPU); nice: the niceness with policy other, and what the launcher falls
    back to where the real-time class is not permitted (no CAP_SYS_NICE, RLIMIT_RTPRIO too low)."""

    cpu_affinity: tuple[int, ...] | None = None
    sched_policy: str = "other"
    sched_priority: int = 0
    nice: int | None = None

    @property
    def realtime(self) -> bool:
        return self.sched_policy in ("fifo", "rr")

    def is_default(self) -> bool:
        return self == Scheduling()

    def describe(self) -> str:
        parts = []
        if self.cpu_affinity is not None:
            parts.append(f"CPUs {list(self.cpu_affinity)}")
        if self.realtime:
            parts.append(f"SCHED_{self.sched_policy.upper()} {self.sched_priority}")
        if self.nice is not None:
            parts.append(f"nice {self.nice}" + (" (fallback)" if self.realtime else ""))
        return ", ".join(parts) or "default"


def _int(value, where: str, key: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(f"{where}: {key} = {value!r}, expected an integer in [{lo}, {hi}]")
    return value


def parse_scheduling(proc: dict, where: str) -> Scheduling:
    """The scheduling keys of one process entry of profiles.yaml (absent: the OS default)."""
    affinity = proc.get("cpu_affinity")
    if affinity is not None:
        if not isinstance(affinity, list) or not affinity:
            raise ConfigError(f"{where}: cpu_affinity = {affinity!r}, expected a non-empty list of CPU indices")
        affinity = tuple(_int(c, where, "cpu_affinity entry", 0, 4095) for c in affinity)
        if len(set(affinity)) != len(affinity):
            raise ConfigError(f"{where}: cpu_affinity = {list(affinity)} names a CPU twice")
    policy = str(proc.get("sched_policy", "other")).lower()
    if policy not in SCHED_POLICIES:
        raise ConfigError(f"{where}: sched_policy = {policy!r}, expected one of {list(SCHED_POLICIES)}")
    priority = proc.get("sched_priority")
    if policy == "other":
        if priority not in (None, 0):
            raise ConfigError(f"{where}: sched_priority = {priority!r} needs sched_policy fifo or rr")
        priority = 0
    else:
        if priority is None:
            raise ConfigError(f"{where}: sched_policy {policy} needs sched_priority (1-99)")
        priority = _int(priority, where, "sched_priority", *RT_PRIORITY_RANGE)
    nice = proc.get("nice")
    if nice is not None:
        nice = _int(nice, where, "nice", *NICE_RANGE)
    return Scheduling(affinity, policy, priority, nice)


def usable_cpus() -> set[int]:
    """The CPUs this process may run on (a container's cpuset can be smaller than os.cpu_count())."""
    try:
        return set(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return set(range(os.cpu_count() or 1))


def check_cpu_affinity(profile: Profile, cpus: set[int] | None = None) -> None:
    """Every process's cpu_affinity names CPUs this computer has (the field profile runs on
    companion computers with other core counts): ConfigError naming the process otherwise."""
    cpus = usable_cpus() if cpus is None else set(cpus)
    for spec in profile.processes:
        affinity = spec.scheduling.cpu_affinity
        missing = sorted(set(affinity or ()) - cpus)
        if missing:
            raise ConfigError(
                f"{profile.path}: profile {profile.name!r}: {spec.node_name}.cpu_affinity = {list(affinity)} "
                f"names CPU {', '.join(map(str, missing))}, but this computer lets the launcher use CPUs "
                f"{sorted(cpus)} (os.cpu_count() = {os.cpu_count()}): change cpu_affinity for this computer, "
                f"or run with --no-scheduling"
            )


@dataclass(frozen=True)
class ProcessSpec:
    node_name: str
    executable: str
    params_files: tuple[Path, ...] = ()
    scheduling: Scheduling = field(default_factory=Scheduling)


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
    file_sections: list[Sections] = field(default_factory=list)  # of params_files, in order
    # Real time: the platform link's processes, started (in order) once the recorder has matched
    # every other node's publishers. The flight starts at the MPC's first command, which answers the
    # platform's first odometry: started last, the platform cannot start the flight before the bag
    # records it.
    platform: tuple[str, ...] = ()

    def process(self, node_name: str) -> ProcessSpec:
        for p in self.processes:
            if p.node_name == node_name:
                return p
        raise KeyError(node_name)

    def layers(self, node_name: str) -> list[Sections]:
        """What a process gets, in --params-file order: the files, the inline params, its own files."""
        out = [*self.file_sections, {n: flat_params(p) for n, p in self.inline_params.items()}]
        for spec in self.processes:
            if spec.node_name == node_name:
                out += [load_sections(f) for f in spec.params_files]
        return out

    def params_for(self, node_name: str) -> dict:
        """The parameters the profile's files give this node, as rcl resolves them."""
        return effective_params(self.layers(node_name), node_name)


@dataclass
class Scenario:
    name: str
    path: Path
    duration_s: float
    description: str
    node_params: Sections = field(default_factory=dict)  # its sections, q2p_launch left out


def flatten_params(params: dict, prefix: str = "") -> list[str]:
    """Nested parameter dicts as ROS names: {"a": {"b": 1}} -> ["a.b"]."""
    return list(flat_params(params, prefix))


def load_sections(path: Path) -> Sections:
    """The parameter sections of a ROS 2 parameter file (the q2p_launch section left out)."""
    return param_files.load_sections(path, ignore=(LAUNCH_SECTION,))


def parse_sections(data: dict, path: Path) -> Sections:
    """The sections of a parsed parameter file (the q2p_launch section left out)."""
    return param_files.parse_sections(data, path, ignore=(LAUNCH_SECTION,))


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
        profiles = (load_yaml(path).get("profiles") or {}) if path.is_file() else {}
        if len(profiles) != 1:
            raise ConfigError(f"{path}: expected one profile under 'profiles', found {list(profiles)}")
        name, spec = next(iter(profiles.items()))
    else:
        path = cfg_dir / PROFILES_FILE
        profiles = (load_yaml(path).get("profiles") or {}) if path.is_file() else {}
        if str(name_or_path) not in profiles:
            raise ConfigError(f"no profile {name_or_path!r} in {path} (have: {sorted(profiles)})")
        name, spec = str(name_or_path), profiles[str(name_or_path)]
    where = f"{path}: profile {name!r}"
    if not isinstance(spec, dict) or not spec.get("processes"):
        raise ConfigError(f"{where} lists no processes")

    def params_file(f) -> Path:
        file_path = (path.parent / f).resolve()
        if not file_path.is_file():
            raise ConfigError(f"{where}: params file {file_path} does not exist")
        return file_path

    processes = []
    for node_name, proc in spec["processes"].items():
        if not isinstance(proc, dict) or "executable" not in proc:
            raise ConfigError(f"{where}: process {node_name!r} needs an executable")
        unknown = sorted(set(proc) - {"executable", "params_files", *SCHEDULING_KEYS})
        if unknown:
            raise ConfigError(
                f"{where}: process {node_name!r}: unknown keys {unknown} "
                f"(expected executable, params_files, {', '.join(SCHEDULING_KEYS)})"
            )
        extra = tuple(params_file(f) for f in proc.get("params_files", []) or [])
        scheduling = parse_scheduling(proc, f"{where}: process {node_name!r}")
        processes.append(ProcessSpec(str(node_name), str(proc["executable"]), extra, scheduling))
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
    platform = tuple(str(p) for p in spec.get("platform", []) or [])
    if any(p not in names for p in platform):
        raise ConfigError(f"{where}: platform {list(platform)} names a node that is not one of the processes {names}")
    lockstep_params = [str(x) for x in spec.get("lockstep_params", []) or []]
    for item in lockstep_params:
        node, _, param = item.partition(".")
        if node not in names or not param:
            raise ConfigError(f"{where}: lockstep_params entry {item!r} is not <process node>.<parameter>")
    params_files = [params_file(f) for f in spec.get("params_files", []) or []]
    inline = {str(n): dict(p or {}) for n, p in (spec.get("node_params") or {}).items()}
    return Profile(
        name=name,
        path=path,
        processes=processes,
        modes=modes,
        clock_owner=clock_owner,
        platform=platform,
        lockstep_params=lockstep_params,
        default_scenario=spec.get("default_scenario"),
        params_files=params_files,
        inline_params=inline,
        file_sections=[load_sections(f) for f in params_files],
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
    data = load_yaml(path)
    launch = _launch_params(data, path)
    duration_s = float(launch.get("duration_s", 0.0))
    if not duration_s > 0.0:
        raise ConfigError(f"{path}: {LAUNCH_SECTION}.duration_s must be > 0")
    return Scenario(
        name=path.stem,
        path=path.resolve(),
        duration_s=duration_s,
        description=str(launch.get("description", "")),
        node_params=parse_sections(data, path),
    )


# --- values that must agree across nodes ------------------------------------------------------
@dataclass(frozen=True)
class Rule:
    """`param` follows `sources`: param = derive(*sources). Both ends are NODE.PARAM."""

    param: str
    sources: tuple[str, ...]
    formula: str  # what derive computes, for messages
    why: str
    derive: Callable = lambda value: value

    def nodes(self) -> set[str]:
        return {name.partition(".")[0] for name in (self.param, *self.sources)}


def _period_s(rate_hz):
    return 1.0 / float(rate_hz)


def _hover_fraction(mass_kg, max_thrust_per_motor_n, gravity_mps2):
    from q2p_vehicle.params import QuadParams  # no ROS import: the vehicle's own definition

    return QuadParams(
        mass_kg=mass_kg, max_thrust_per_motor_n=max_thrust_per_motor_n, gravity_mps2=gravity_mps2
    ).hover_fraction


_BRIDGE_ANCHOR = "the bridge's thrust map is anchored at the MPC model's hover fraction"
_SHIELD_LIMITS = "the target model's shield judges the policy's command by the quad the MPC flies"
_LINEAR_PX4 = "the PX4-like vehicle's motors are linear: its hover thrust is its hover fraction"

# The one table of cross-node rules. A rule holds in a run that starts every node it names. The
# first parameter files set the sources (sim.yaml, the vehicle file); the launcher derives a
# following parameter no file sets, and refuses a run where one is set against its source.
RULES: tuple[Rule, ...] = (
    Rule("target_model.horizon_s", ("mpc.horizon_s",), "mpc.horizon_s",
         "the target predicts over the horizon the MPC plans over"),
    Rule("target_model.reference_nodes", ("mpc.nodes",), "mpc.nodes",
         "the reference has one state per MPC shooting node"),
    Rule("target_model.control_rate_hz", ("mpc.control_rate_hz",), "mpc.control_rate_hz",
         "one reference per MPC step"),
    Rule("quad_sim.tick_period_s", ("mpc.control_rate_hz",), "1 / mpc.control_rate_hz",
         "a lock-step tick is one MPC step", _period_s),
    Rule("scenario_player.horizon_s", ("target_model.horizon_s",), "target_model.horizon_s",
         "the player's command window covers the target's prediction"),
    Rule("scenario_player.control_rate_hz", ("target_model.control_rate_hz",), "target_model.control_rate_hz",
         "one command window per reference"),
    Rule("scenario_player.aircraft", ("target_model.aircraft",), "target_model.aircraft",
         "the player trims the aircraft the target flies"),
    Rule("scenario_player.initial_airspeed_mps", ("target_model.initial_airspeed_mps",),
         "target_model.initial_airspeed_mps", "the player trims the X8 as the target does"),
    Rule("scenario_player.initial_altitude_m", ("target_model.initial_altitude_m",),
         "target_model.initial_altitude_m", "the player trims the X8 as the target does"),
    Rule("target_model.mass_kg", ("mpc.mass_kg",), "mpc.mass_kg", _SHIELD_LIMITS),
    Rule("target_model.max_thrust_per_motor_n", ("mpc.max_thrust_per_motor_n",), "mpc.max_thrust_per_motor_n",
         _SHIELD_LIMITS),
    Rule("target_model.gravity_mps2", ("mpc.gravity_mps2",), "mpc.gravity_mps2", _SHIELD_LIMITS),
    Rule("mavlink_bridge.mass_kg", ("mpc.mass_kg",), "mpc.mass_kg", _BRIDGE_ANCHOR),
    Rule("mavlink_bridge.max_thrust_per_motor_n", ("mpc.max_thrust_per_motor_n",),
         "mpc.max_thrust_per_motor_n", _BRIDGE_ANCHOR),
    Rule("mavlink_bridge.gravity_mps2", ("mpc.gravity_mps2",), "mpc.gravity_mps2", _BRIDGE_ANCHOR),
    Rule("mavlink_bridge.px4_hover_thrust",
         ("px4_like_vehicle.mass_kg", "px4_like_vehicle.max_thrust_per_motor_n", "px4_like_vehicle.gravity_mps2"),
         "hover fraction of px4_like_vehicle (m g / (4 T_max))", _LINEAR_PX4, _hover_fraction),
)


def _agree(value, expected) -> bool:
    if isinstance(value, bool) or isinstance(expected, bool):
        return value == expected
    if isinstance(value, (int, float)) and isinstance(expected, (int, float)):
        return math.isclose(value, expected, rel_tol=1e-9, abs_tol=1e-12)
    return value == expected


def check_rules(params: dict[str, dict], nodes, rules: tuple[Rule, ...] = RULES) -> dict[str, dict]:
    """Checks every rule whose nodes all run (params: node -> what it gets). Returns the derived
    parameters {node: {param: value}} of the rules whose following parameter no file sets (later
    rules see them: chains); raises ConfigError naming both parameters when one disagrees."""
    running = set(nodes)
    values = {n: dict(params.get(n, {})) for n in running}
    derived: dict[str, dict] = {}
    for rule in rules:
        if not rule.nodes() <= running:
            continue
        sources = []
        for name in rule.sources:
            node, _, param = name.partition(".")
            if param not in values[node]:
                raise ConfigError(
                    f"{rule.param} follows {name} ({rule.why}), but no parameter file of the run sets {name}"
                )
            sources.append(values[node][param])
        expected = rule.derive(*sources)
        node, _, param = rule.param.partition(".")
        if param not in values[node]:
            values[node][param] = expected
            derived.setdefault(node, {})[param] = expected
        elif not _agree(values[node][param], expected):
            given = ", ".join(f"{s} = {v!r}" for s, v in zip(rule.sources, sources, strict=True))
            shared = {s.partition(".")[2] for s in rule.sources} == {param}
            raise ConfigError(
                f"{rule.param} = {values[node][param]!r} disagrees with {given}: {rule.why} "
                f"({rule.param} must be {rule.formula} = {expected!r}); change them together"
                + (f" (one value for every node: --set '{WILDCARD}.{param}=VALUE')" if shared else
                   f", or leave {rule.param} unset: the launcher derives it")
            )
    return derived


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
    return write_params_file(load_yaml(src), dst, subs, src.name)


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
