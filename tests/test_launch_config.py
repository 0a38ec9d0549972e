"""Profiles and scenarios as data: found from the source tree and from an installed share/,
resolved into the run's parameter files, turned into the nodes' command lines. No processes."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import yaml

from q2p_bringup import config as cfg
from q2p_bringup import launch

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("pitch_disturbance", "roll_disturbance", "motor_lag_pitch", "motor_lag_roll", "climbing_turn", "real_flight",
             "autopilot", "autopilot_waypoints")


def test_source_tree_config_is_found():
    assert cfg.config_dir() == REPO / "config"
    assert "sim" in cfg.list_profiles()
    assert set(SCENARIOS) <= set(cfg.list_scenarios())


def test_installed_share_is_found_without_the_source_tree(tmp_path, monkeypatch):
    # An install as pip/colcon lays it out: <prefix>/share/q2p_bringup/config, found by ament_index.
    prefix = tmp_path / "prefix"
    share = prefix / "share" / "q2p_bringup"
    shutil.copytree(REPO / "config", share / "config")
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / "q2p_bringup").write_text("")
    monkeypatch.setattr(cfg, "source_repo", lambda: None)
    monkeypatch.delenv(cfg.CONFIG_DIR_ENV, raising=False)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert cfg.config_dir() == share / "config"
    profile = cfg.load_profile("sim")
    assert profile.path == (share / "config" / "profiles.yaml").resolve()
    assert profile.params_files == [
        (share / "config" / "sim.yaml").resolve(), (share / "config" / "vehicles" / "quad_2kg_tw2.yaml").resolve()
    ]
    monkeypatch.setenv(cfg.CONFIG_DIR_ENV, str(REPO / "config"))
    assert cfg.config_dir() == REPO / "config"


def test_setup_py_installs_profiles_and_scenarios():
    text = (REPO / "src" / "q2p_bringup" / "setup.py").read_text()
    for pattern in ("*.yaml", "scenarios/*.yaml", "vehicles/*.yaml"):
        assert f'"../../config/{pattern}"' in text, pattern


def test_setup_py_installs_every_data_file(monkeypatch):
    """Every file of data/ lands in share/q2p_bringup/data at the same relative place."""
    import setuptools

    captured = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kw: captured.update(kw))
    monkeypatch.chdir(REPO / "src" / "q2p_bringup")
    exec(compile(Path("setup.py").read_text(), "setup.py", "exec"), {"__name__": "__main__"})
    installed = {
        (Path(dst) / Path(src).name).as_posix()
        for dst, sources in captured["data_files"]
        for src in sources
        if dst.startswith("share/q2p_bringup/data")
    }
    shipped = {
        "share/q2p_bringup/" + p.relative_to(REPO).as_posix() for p in (REPO / "data").rglob("*") if p.is_file()
    }
    assert shipped and installed == shipped


def test_sim_profile_is_data():
    profile = cfg.load_profile("sim")
    assert [p.node_name for p in profile.processes] == ["quad_sim", "mpc", "target_model", "scenario_player"]
    assert profile.modes[0] == "lockstep" and profile.clock_owner == "quad_sim"
    # The vehicle is written once and reaches both the simulator and the MPC's model.
    vehicle_keys = ("mass_kg", "max_thrust_per_motor_n", "inertia_kg_m2", "linear_drag_n_per_mps")
    quad_sim, mpc = profile.params_for("quad_sim"), profile.params_for("mpc")
    for key in vehicle_keys:
        assert quad_sim[key] == mpc[key]
    # Thrust-to-weight 2, as in the paper.
    assert 4 * quad_sim["max_thrust_per_motor_n"] / (quad_sim["mass_kg"] * quad_sim["gravity_mps2"]) == pytest.approx(2.0)


def _plan(tmp_path, **kw) -> launch.RunPlan:
    return launch.plan_run(launch.RunOptions(out_dir=tmp_path / "run", **kw), env={"ROS_DOMAIN_ID": "7"})


def test_the_plan_gives_every_node_one_horizon_rate_and_trim(tmp_path):
    """Values that must agree are written once (sim.yaml's wildcard section, mpc.nodes) and reach
    every node, the launcher deriving those with another name."""
    plan = _plan(tmp_path)
    params = plan.params
    for node in ("target_model", "scenario_player"):
        assert params[node]["horizon_s"] == params["mpc"]["horizon_s"] == 1.0
        assert params[node]["control_rate_hz"] == params["mpc"]["control_rate_hz"] == 50.0
    assert params["target_model"]["reference_nodes"] == params["mpc"]["nodes"] == 20
    assert params["quad_sim"]["tick_period_s"] == pytest.approx(1 / params["mpc"]["control_rate_hz"])
    for key in ("initial_airspeed_mps", "initial_altitude_m"):
        assert params["scenario_player"][key] == params["target_model"][key]
    assert plan.derived == {"target_model": {"reference_nodes": 20}, "quad_sim": {"tick_period_s": 0.02}}
    # The derived file is on every command line; the plan wrote nothing yet.
    derived = tmp_path / "run" / "params" / "derived.yaml"
    assert all(str(derived) in p.args for p in plan.processes)
    assert plan.files[derived] == {n: {"ros__parameters": p} for n, p in plan.derived.items()}
    assert not (tmp_path / "run").exists()


def test_changing_an_owner_moves_what_follows_it(tmp_path):
    plan = _plan(tmp_path, overrides={"mpc": {"nodes": 10}, "/**": {"horizon_s": 2.0, "control_rate_hz": 25.0}})
    assert plan.params["target_model"]["reference_nodes"] == 10
    assert plan.params["quad_sim"]["tick_period_s"] == pytest.approx(0.04)
    assert plan.params["scenario_player"]["horizon_s"] == plan.params["target_model"]["horizon_s"] == 2.0
    assert plan.params["scenario_player"]["control_rate_hz"] == plan.params["mpc"]["control_rate_hz"] == 25.0


def _profile_for(rule: cfg.Rule) -> str:
    for name in cfg.list_profiles():
        if rule.nodes() <= {p.node_name for p in cfg.load_profile(name).processes}:
            return name
    raise AssertionError(f"no profile runs every node of {rule}")


def _other_value(value):
    if isinstance(value, str):  # the aircraft
        return "J3Cub" if value != "J3Cub" else "x8"
    return value + 1 if isinstance(value, int) else value * 1.5


@pytest.mark.parametrize("rule", cfg.RULES, ids=lambda r: r.param)
def test_each_rule_broken_is_refused_naming_both_parameters(rule, tmp_path):
    profile = _profile_for(rule)
    good = _plan(tmp_path, profile=profile)
    node, _, param = rule.param.partition(".")
    bad = {node: {param: _other_value(good.params[node][param])}}
    with pytest.raises(cfg.ConfigError) as refused:
        _plan(tmp_path, profile=profile, overrides=bad)
    message = str(refused.value)
    for name in (rule.param, *rule.sources):
        assert name in message, (name, message)
    # Set to the value it follows, the same parameter is fine.
    _plan(tmp_path, profile=profile, overrides={node: {param: good.params[node][param]}})


def test_a_source_changed_alone_against_its_follower_is_refused(tmp_path):
    """mpc.horizon_s set on its own: target_model and scenario_player still get the wildcard's."""
    with pytest.raises(cfg.ConfigError, match=r"target_model\.horizon_s = 1\.0 disagrees with mpc\.horizon_s = 2\.0"):
        _plan(tmp_path, overrides={"mpc": {"horizon_s": 2.0}})
    with pytest.raises(cfg.ConfigError, match="quad_sim.tick_period_s"):
        _plan(tmp_path, overrides={"quad_sim": {"tick_period_s": 0.01}})


def test_every_profile_and_scenario_plans_consistently(tmp_path, monkeypatch):
    monkeypatch.setenv(cfg.DATA_DIR_ENV, str(tmp_path / "data"))
    monkeypatch.setattr(cfg, "usable_cpus", lambda: set(range(8)))  # the profiles' CPUs, on any machine
    for profile in cfg.list_profiles():
        for scenario in cfg.list_scenarios():
            _plan(tmp_path, profile=profile, scenario=scenario)


def test_an_inconsistent_run_exits_2_before_anything_starts(tmp_path, capsys):
    environ = dict(os.environ)
    out = tmp_path / "run"
    code = launch.main(["--set", "target_model.reference_nodes=10", "--out", str(out)])
    assert code == launch.EXIT_CONFIG == 2
    err = capsys.readouterr().err
    assert "target_model.reference_nodes = 10" in err and "mpc.nodes = 20" in err, err
    assert not out.exists()  # no run directory, no process
    assert dict(os.environ) == environ  # the launcher leaves its environment as it was


def test_rules_apply_only_to_the_nodes_a_run_starts():
    rules = {r.param: r for r in cfg.RULES}
    some = (rules["target_model.reference_nodes"], rules["mavlink_bridge.mass_kg"])
    # No bridge in the run: its rule does not apply; the follower given, nothing is derived.
    params = {"mpc": {"mass_kg": 2.0, "nodes": 20}, "target_model": {"reference_nodes": 20}}
    assert cfg.check_rules(params, ["mpc", "target_model"], some) == {}
    assert cfg.check_rules({"mpc": {"nodes": 8}}, ["mpc", "target_model"], some) == {
        "target_model": {"reference_nodes": 8}
    }
    with pytest.raises(cfg.ConfigError, match="no parameter file of the run sets mpc.nodes"):
        cfg.check_rules({"target_model": {"reference_nodes": 20}}, ["mpc", "target_model"], some)


def test_effective_params_follow_rcl(tmp_path):
    """rcl keeps one entry per section name in the order it first meets it; a later file updates
    an entry; a node applies its entries in that order (test_workspace_ros2_run checks it against
    rcl itself through the README's lines)."""
    wildcard_first = {"/**": {"a": 1, "b": 1}, "n": {"a": 2}}
    later = {"n": {"b": 3}, "/**": {"a": 4}}
    assert cfg.effective_params([wildcard_first], "n") == {"a": 2, "b": 1}
    assert cfg.effective_params([wildcard_first, later], "n") == {"a": 2, "b": 3}
    node_first = {"n": {"a": 2}, "/**": {"a": 1}}
    assert cfg.effective_params([node_first], "n") == {"a": 1}  # the wildcard entry comes later
    assert cfg.effective_params([wildcard_first], "other") == {"a": 1, "b": 1}


def test_every_file_of_config_is_a_ros2_parameter_file():
    """No YAML anchors or aliases (rcl: "Will not support aliasing"), every section a node name or
    `/**` holding exactly ros__parameters. profiles.yaml is the launcher's, anchor-free too."""
    files = sorted((REPO / "config").rglob("*.yaml"))
    assert len(files) >= 10
    for path in files:
        data = cfg.load_yaml(path)  # refuses anchors and aliases
        if path.name == cfg.PROFILES_FILE:
            continue
        sections = cfg.parse_sections(data, path)
        assert sections or cfg.LAUNCH_SECTION in data, path
    anchored = REPO / "config" / "scenarios" / "pitch_disturbance.yaml"
    text = anchored.read_text().replace("duration_s: 15.0", "duration_s: &d 15.0\n    again: *d")
    bad = Path(cfg.config_dir()).parent / "tests" / "_anchored.yaml"
    try:
        bad.write_text(text)
        with pytest.raises(cfg.ConfigError, match="anchors"):
            cfg.load_yaml(bad)
    finally:
        bad.unlink(missing_ok=True)


def test_the_bridge_command_timeout_has_one_default():
    from q2p_mavlink_bridge.failsafe import FailsafeConfig

    from q2p_mavlink_bridge import node as bridge_node

    declared = next(p for p in bridge_node.declared_params() if p.name == "command_timeout_s")
    assert declared.default == FailsafeConfig.command_timeout_s
    # ...and no config file says it again (the node's default is the failsafe's).
    for name in cfg.list_profiles():
        assert "command_timeout_s" not in cfg.load_profile(name).params_for("mavlink_bridge"), name


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_loads_and_resolves(name, tmp_path, monkeypatch):
    monkeypatch.setenv(cfg.DATA_DIR_ENV, str(tmp_path / "data"))
    scenario = cfg.load_scenario(name)
    assert scenario.duration_s > 0 and scenario.description
    out = cfg.resolve_params_file(scenario.path, tmp_path / "s.yaml", cfg.substitutions(cfg.config_dir()))
    text = out.read_text()
    assert "${" not in text and "&" not in text and "*" not in text  # rcl takes no anchors
    data = yaml.safe_load(text)
    for node, section in data.items():
        assert set(section) == {"ros__parameters"}, node


def test_scenarios_say_what_the_issue_asks():
    lag = {n: cfg.load_scenario(f"motor_lag_{n}") for n in ("pitch", "roll")}
    for axis, scenario in lag.items():
        base = cfg.load_scenario(f"{axis}_disturbance")
        assert scenario.node_params["scenario_player"] == base.node_params["scenario_player"]
        assert scenario.node_params["quad_sim"]["motor_lag"] is True
        assert scenario.node_params["quad_sim"]["motor_lag_s"] == pytest.approx(1 / 30)
        assert "mpc" not in scenario.node_params  # the lag is in the simulator only
    assert cfg.load_scenario("climbing_turn").duration_s == 60.0
    real = cfg.load_scenario("real_flight")
    assert real.duration_s == 116.0
    tm = real.node_params["target_model"]
    assert tm["source"] == "flight_log" and tm["flight_log_path"].startswith("${data_dir}/")
    assert (tm["flight_log_start_s"], tm["flight_log_end_s"]) == (0.0, 116.0)


def test_data_dir_is_the_repos_data_unless_overridden(monkeypatch):
    monkeypatch.delenv(cfg.DATA_DIR_ENV, raising=False)
    assert cfg.data_dir() == REPO / "data"
    monkeypatch.setenv(cfg.DATA_DIR_ENV, "/elsewhere/data")
    assert cfg.data_dir() == Path("/elsewhere/data")


def test_installed_data_is_found_without_the_source_tree(tmp_path, monkeypatch):
    # setup.py installs data/ as <prefix>/share/q2p_bringup/data, beside the config.
    prefix = tmp_path / "prefix"
    share = prefix / "share" / "q2p_bringup"
    (share / "data" / "some-flight").mkdir(parents=True)
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / "q2p_bringup").write_text("")
    monkeypatch.setattr(cfg, "source_repo", lambda: None)
    monkeypatch.delenv(cfg.DATA_DIR_ENV, raising=False)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert cfg.data_dir() == share / "data"
    # Nothing installed and no source tree: an error that says what to set.
    monkeypatch.setattr(cfg, "_share_dir", lambda: None)
    with pytest.raises(cfg.ConfigError, match=cfg.DATA_DIR_ENV):
        cfg.data_dir()


def test_command_lines_follow_the_mode(tmp_path):
    profile = cfg.load_profile("sim")
    files = {p.node_name: [tmp_path / "profile.yaml", tmp_path / "scenario.yaml"] for p in profile.processes}
    for mode, flag in (("lockstep", "true"), ("realtime", "false")):
        commands = dict((spec.node_name, args) for spec, args in launch.plan_commands(profile, mode, files))
        for node, args in commands.items():
            assert args[:4] == ["--ros-args", "-r", f"__node:={node}", "--params-file"]
            assert args.index(str(tmp_path / "profile.yaml")) < args.index(str(tmp_path / "scenario.yaml"))
            # Named for the node: a plain -p would lose to a node's own section of a file.
            assert f"{node}:use_sim_time:={flag}" in args
        assert f"quad_sim:lockstep:={flag}" in commands["quad_sim"]
        assert f"target_model:lockstep_wait_for_policy:={flag}" in commands["target_model"]
        assert not any("lockstep" in a for a in commands["mpc"])


def test_set_overrides_are_converted_to_the_declared_types(tmp_path):
    items = ["mpc.solver=ipopt", "quad_sim.motor_lag=true", "mpc.nodes=10", "target_model.flight_log_end_s=-1",
             "/**.horizon_s=2", "quad_sim.wind_enu_mps=[1, 0, 0]", "target_model.flight_log_path=007"]
    overrides = launch.parse_set(items)
    assert overrides["mpc"] == {"solver": "ipopt", "nodes": "10"}  # text until the plan knows the types
    with pytest.raises(cfg.ConfigError):
        launch.parse_set(["solver=ipopt"])
    plan = _plan(tmp_path, overrides=overrides)
    written = plan.files[tmp_path / "run" / "params" / "overrides.yaml"]
    got = {n: s["ros__parameters"] for n, s in written.items()}
    assert got == {
        "mpc": {"solver": "ipopt", "nodes": 10},
        "quad_sim": {"motor_lag": True, "wind_enu_mps": [1.0, 0.0, 0.0]},
        "target_model": {"flight_log_end_s": -1.0, "flight_log_path": "007"},
        "/**": {"horizon_s": 2.0},
    }
    # The types rcl checks against the declaration: a double is a float, an integer an int.
    assert type(got["target_model"]["flight_log_end_s"]) is float and type(got["mpc"]["nodes"]) is int
    assert all(type(v) is float for v in got["quad_sim"]["wind_enu_mps"])
    assert type(got["/**"]["horizon_s"]) is float
    assert plan.params["scenario_player"]["horizon_s"] == 2.0


@pytest.mark.parametrize(("item", "words"), [
    ("target_model.flight_log_end_s=soon", ["double in [-1.0, 1000000.0]", "'soon' is not a number"]),
    ("target_model.flight_log_end_s=-2", ["double in [-1.0, 1000000.0]", "below its minimum -1.0"]),
    ("target_model.flight_log_end_s=true", ["double", "'true' is not a number"]),
    ("mpc.nodes=2.5", ["integer in [", "2.5 is not a whole number"]),
    ("mpc.nodes=1e30", ["integer in [", "above its maximum"]),
    ("mpc.solver=sqp", ["string, one of [", "'sqp' is not one of"]),
    ("quad_sim.motor_lag=1", ["bool", "'1' is not true or false"]),
    ("quad_sim.wind_enu_mps=[1, east, 0]", ["double[]", "'east' is not a number"]),
    ("quad_sim.wind_enu_mps=3", ["double[]", "is not a list"]),
    ("/**.horizon_s=long", ["double", "'long' is not a number"]),
])
def test_a_value_that_does_not_convert_is_refused_with_type_and_range(tmp_path, item, words):
    with pytest.raises(cfg.ConfigError) as refused:
        _plan(tmp_path, overrides=launch.parse_set([item]))
    message = str(refused.value)
    assert item.partition("=")[0] in message
    for word in words:
        assert word in message, (word, message)


def test_an_unknown_node_or_parameter_is_refused_before_any_process_starts(tmp_path, monkeypatch, capsys):
    for item, words in [
        ("planner.horizon_s=1", ["runs no node 'planner'", "quad_sim, mpc, target_model, scenario_player"]),
        ("mpc.horizon=1", ["mpc (mpc_node) declares no parameter 'horizon'", "did you mean horizon_s"]),
        ("/**.no_such_param=1", ["no node of profile 'sim' declares 'no_such_param'"]),
        ("quad_sim.use_sim_time=true", ["set by the launcher from --mode"]),
        ("mavlink_bridge.connection=udpin:127.0.0.1:1", ["runs no node 'mavlink_bridge'"]),  # not in sim
    ]:
        with pytest.raises(cfg.ConfigError) as refused:
            _plan(tmp_path, overrides=launch.parse_set([item]))
        for word in words:
            assert word in str(refused.value), (word, str(refused.value))
    # Through the command line: exit 2, nothing started (no process, no run directory).
    from q2p_bringup import supervisor

    monkeypatch.setattr(supervisor.Supervisor, "start", lambda *a, **k: pytest.fail("a process was started"))
    out = tmp_path / "cli"
    assert launch.main(["--out", str(out), "--set", "mpc.horizon=1"]) == launch.EXIT_CONFIG
    assert "declares no parameter 'horizon'" in capsys.readouterr().err
    assert not out.exists()


def _profile_file(tmp_path, spec: dict) -> Path:
    path = tmp_path / "profiles_test.yaml"
    path.write_text(yaml.safe_dump({"profiles": {"test": spec}}))
    return path


def test_bad_profiles_are_refused_with_the_reason(tmp_path):
    procs = {"mpc": {"executable": "mpc_node"}}
    with pytest.raises(cfg.ConfigError, match="clock_owner"):
        cfg.load_profile(_profile_file(tmp_path, {"processes": procs, "clock_owner": "quad_sim"}))
    with pytest.raises(cfg.ConfigError, match="lock-step needs a clock_owner"):
        cfg.load_profile(_profile_file(tmp_path, {"processes": procs, "modes": ["lockstep"]}))
    with pytest.raises(cfg.ConfigError, match="does not exist"):
        cfg.load_profile(_profile_file(tmp_path, {"processes": procs, "params_files": ["nope.yaml"]}))
    with pytest.raises(cfg.ConfigError, match="no profile"):
        cfg.load_profile("no_such_profile")
    with pytest.raises(cfg.ConfigError, match="no scenario"):
        cfg.load_scenario("no_such_scenario")
    realtime_only = _profile_file(tmp_path, {"processes": procs, "modes": ["realtime"], "default_scenario": "pitch_disturbance"})
    with pytest.raises(cfg.ConfigError, match="not 'lockstep'"):
        launch.run(launch.RunOptions(profile=str(realtime_only), mode="lockstep", out_dir=tmp_path / "run"))


def test_field_and_rehearsal_are_config_only():
    field = cfg.load_profile("field")
    assert field.modes == ["realtime"] and field.clock_owner is None
    assert "mavlink_bridge" in [p.node_name for p in field.processes]
    assert "quad_sim" not in [p.node_name for p in field.processes]
    assert field.params_for("target_model")["engage_from_platform"] is True
    rehearsal = cfg.load_profile("rehearsal")
    names = [p.node_name for p in rehearsal.processes]
    assert names[0] == "px4_like_vehicle" and "mavlink_bridge" in names
    # The same vehicle for the MPC's model and the vehicles that fly.
    for node in ("mavlink_bridge", "px4_like_vehicle"):
        assert rehearsal.params_for(node)["mass_kg"] == rehearsal.params_for("mpc")["mass_kg"]


def test_rehearsal_gets_one_free_udp_port_for_both_ends(tmp_path):
    rehearsal = cfg.load_profile("rehearsal")
    subs = cfg.substitutions(cfg.config_dir())
    out = cfg.write_params_file(
        {n: {"ros__parameters": p} for n, p in rehearsal.inline_params.items()}, tmp_path / "r.yaml", subs
    )
    data = yaml.safe_load(out.read_text())
    bridge = data["mavlink_bridge"]["ros__parameters"]["connection"]
    vehicle = data["px4_like_vehicle"]["ros__parameters"]["connection"]
    port = subs["${free_udp_port}"]
    assert bridge == f"udpin:127.0.0.1:{port}" and vehicle == f"udpout:127.0.0.1:{port}"


class _FakeRecorder:
    def __init__(self, first_stamp_ns, clock_ns):
        self.first_stamp_ns = first_stamp_ns
        self.clock_ns = clock_ns


class _AliveSupervisor:
    def first_death(self):
        return None


def test_a_recording_that_missed_the_first_tick_is_detected():
    ok = _FakeRecorder({t: 0 for t in launch._START_TOPICS}, clock_ns=200_000_000)
    assert launch.missed_start(ok, _AliveSupervisor(), lambda: False, timeout_s=1.0) == []
    late_odom = _FakeRecorder({**ok.first_stamp_ns, "/q2p/platform/odom": 620_000_000}, clock_ns=800_000_000)
    assert launch.missed_start(late_odom, _AliveSupervisor(), lambda: False, 1.0) == ["/q2p/platform/odom"]
    late_clock = _FakeRecorder({"/clock": 620_000_000}, clock_ns=800_000_000)
    assert launch.missed_start(late_clock, _AliveSupervisor(), lambda: False, 1.0) == ["/clock"]


# --- real-time scheduling per process (profiles.yaml: cpu_affinity, sched_policy, sched_priority, nice)
def _scheduling_profile(tmp_path, **proc) -> Path:
    return _profile_file(tmp_path, {"processes": {"mpc": {"executable": "mpc_node", **proc}}})


def test_the_profiles_schedule_the_control_chain_first():
    for name, link in (("sim", "quad_sim"), ("field", "mavlink_bridge"), ("rehearsal", "mavlink_bridge")):
        procs = {p.node_name: p.scheduling for p in cfg.load_profile(name).processes}
        mpc, platform = procs["mpc"], procs[link]
        assert mpc.sched_policy == "fifo" and platform.sched_policy == "fifo"
        # The MPC above the platform link above the reference above the policy; the MPC and the
        # bridge share the control CPU, the simulated vehicle has the other (as PX4 has its own);
        # each real-time entry has a niceness to fall back to.
        order = [mpc, platform, procs["target_model"], procs["scenario_player"]]
        assert [s.sched_priority for s in order] == sorted((s.sched_priority for s in order), reverse=True)
        assert mpc.cpu_affinity == (1,)
        assert platform.cpu_affinity == ((0,) if link == "quad_sim" else (1,))
        assert all(s.nice is not None and s.nice < 0 for s in procs.values())


def test_scheduling_keys_are_checked(tmp_path):
    spec = cfg.load_profile(_scheduling_profile(
        tmp_path, cpu_affinity=[0, 1], sched_policy="rr", sched_priority=42, nice=-3)).processes[0].scheduling
    assert spec == cfg.Scheduling((0, 1), "rr", 42, -3)
    assert cfg.load_profile(_scheduling_profile(tmp_path)).processes[0].scheduling.is_default()
    bad = (
        ({"cpu_affinity": []}, "cpu_affinity"),
        ({"cpu_affinity": [1, 1]}, "names a CPU twice"),
        ({"cpu_affinity": [-1]}, "cpu_affinity entry"),
        ({"sched_policy": "deadline"}, "sched_policy"),
        ({"sched_policy": "fifo"}, "needs sched_priority"),
        ({"sched_policy": "fifo", "sched_priority": 100}, r"sched_priority = 100, expected an integer in \[1, 99\]"),
        ({"sched_priority": 10}, "needs sched_policy fifo or rr"),
        ({"nice": -21}, "nice"),
        ({"priority": 10}, "unknown keys"),
    )
    for proc, match in bad:
        with pytest.raises(cfg.ConfigError, match=match):
            cfg.load_profile(_scheduling_profile(tmp_path, **proc))


def test_a_cpu_the_computer_lacks_is_refused_naming_the_process():
    field = cfg.load_profile("field")
    cfg.check_cpu_affinity(field, {0, 1, 2, 3})  # a 4-core companion computer
    with pytest.raises(cfg.ConfigError, match=r"mavlink_bridge.cpu_affinity = \[1\] names CPU 1.*CPUs \[0\]"):
        cfg.check_cpu_affinity(field, {0})  # a single core


def test_scheduling_is_planned_for_real_time_only(tmp_path, monkeypatch):
    monkeypatch.setattr(cfg, "usable_cpus", lambda: {0, 1})
    realtime = {p.node_name: p.scheduling for p in _plan(tmp_path, profile="sim", mode="realtime").processes}
    assert realtime["mpc"] == cfg.load_profile("sim").process("mpc").scheduling
    lockstep = _plan(tmp_path, profile="sim", mode="lockstep").processes
    assert all(p.scheduling.is_default() for p in lockstep)  # lock-step: nodes wait, no deadline
    off = _plan(tmp_path, profile="sim", mode="realtime", scheduling=False).processes
    assert all(p.scheduling.is_default() for p in off)
    monkeypatch.setattr(cfg, "usable_cpus", lambda: {0})
    with pytest.raises(cfg.ConfigError, match="--no-scheduling"):
        _plan(tmp_path, profile="sim", mode="realtime")
    _plan(tmp_path, profile="sim", mode="realtime", scheduling=False)  # the way out on that computer


def test_the_platform_link_starts_last_in_real_time(tmp_path, monkeypatch):
    # The flight starts at the MPC's answer to the platform's first odometry: started once the
    # recorder hears every other node, the platform cannot start it before the bag records it.
    monkeypatch.setattr(cfg, "usable_cpus", lambda: {0, 1})
    assert _plan(tmp_path, profile="sim", mode="realtime").start_last == ("quad_sim",)
    assert _plan(tmp_path, profile="sim", mode="lockstep").start_last == ("quad_sim",)  # the clock owner
    # The PX4-like vehicle publishes no q2p topic (MAVLink only): it is the platform's too.
    assert _plan(tmp_path, profile="rehearsal").start_last == ("px4_like_vehicle", "mavlink_bridge")
    assert cfg.load_profile("field").platform == ("mavlink_bridge",)
    with pytest.raises(cfg.ConfigError, match="names a node that is not one of the processes"):
        cfg.load_profile(_profile_file(tmp_path, {"processes": {"mpc": {"executable": "mpc_node"}}, "platform": ["nope"]}))


class _SilentRecorder:
    def __init__(self, last_seen_wall_s):
        self.last_seen_wall_s = last_seen_wall_s

    def counts(self):
        return {t: 1 for t in self.last_seen_wall_s}


def test_a_real_time_stream_silent_past_its_limit_is_a_stall():
    """A hung node is alive: the run ends as stalled (exit 5) instead of "completing" without flight."""
    odom, command = "/q2p/platform/odom", "/q2p/platform/motor_command"
    now = 100.0
    fresh = _SilentRecorder({odom: now - 0.02, command: now - 0.02})
    assert launch.stalled_stream(fresh, now) is None
    assert launch.stalled_stream(_SilentRecorder({}), now) is None  # nothing seen yet: the start-up's business
    rescue_pause = _SilentRecorder({odom: now - 0.02, command: now - 1.2})  # a cold restart: within its limit
    assert launch.stalled_stream(rescue_pause, now) is None
    hung = _SilentRecorder({odom: now - 0.02, command: now - launch.STALL_S[command] - 0.1})
    why = launch.stalled_stream(hung, now)
    assert why.startswith(f"the loop stalled: no {command} for 2.6 s (limit 2.5 s)")
    assert "stalled: no /q2p/platform/odom" in launch.stalled_stream(_SilentRecorder({odom: now - 1.5}), now)
    # A command never seen: silent since the loop started (the platform's first odometry).
    never = _SilentRecorder({odom: now - 0.02})
    assert launch.stalled_stream(never, now, since=now - 1.0) is None  # the cold start's time
    why = launch.stalled_stream(never, now, since=now - 3.0)
    assert why.startswith(f"the loop stalled: no {command} since the loop started 3.0 s ago (limit 2.5 s)")
