"""Profiles and scenarios as data: found from the source tree and from an installed share/,
resolved into the run's parameter files, turned into the nodes' command lines. No processes."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from q2p_bringup import config as cfg
from q2p_bringup import launch

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("pitch_disturbance", "roll_disturbance", "motor_lag_pitch", "motor_lag_roll", "climbing_turn", "real_flight")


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
    assert profile.params_files == [(share / "config" / "sim.yaml").resolve()]
    monkeypatch.setenv(cfg.CONFIG_DIR_ENV, str(REPO / "config"))
    assert cfg.config_dir() == REPO / "config"


def test_setup_py_installs_profiles_and_scenarios():
    text = (REPO / "src" / "q2p_bringup" / "setup.py").read_text()
    assert '"../../config/*.yaml"' in text and '"../../config/scenarios/*.yaml"' in text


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
    for key in vehicle_keys:
        assert profile.node_params["quad_sim"][key] == profile.node_params["mpc"][key]
    # Thrust-to-weight 2, as in the paper.
    p = profile.node_params["quad_sim"]
    assert 4 * p["max_thrust_per_motor_n"] / (p["mass_kg"] * p["gravity_mps2"]) == pytest.approx(2.0)
    # The horizon the target predicts is the one the MPC plans over, on the same nodes.
    assert profile.node_params["target_model"]["horizon_s"] == profile.node_params["mpc"]["horizon_s"]
    assert profile.node_params["target_model"]["reference_nodes"] == profile.node_params["mpc"]["nodes"]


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
            assert f"use_sim_time:={flag}" in args
        assert f"lockstep:={flag}" in commands["quad_sim"]
        assert f"lockstep_wait_for_policy:={flag}" in commands["target_model"]
        assert not any(a.startswith("lockstep") for a in commands["mpc"])


def test_set_overrides_parse_yaml_values():
    assert launch.parse_set(["mpc.solver=ipopt", "quad_sim.motor_lag=true", "mpc.nodes=10"]) == {
        "mpc": {"solver": "ipopt", "nodes": 10},
        "quad_sim": {"motor_lag": True},
    }
    with pytest.raises(cfg.ConfigError):
        launch.parse_set(["solver=ipopt"])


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
    assert field.node_params["target_model"]["engage_from_platform"] is True
    rehearsal = cfg.load_profile("rehearsal")
    names = [p.node_name for p in rehearsal.processes]
    assert names[0] == "px4_like_vehicle" and "mavlink_bridge" in names
    # The same vehicle for the MPC's model and the vehicles that fly.
    for node in ("mavlink_bridge", "px4_like_vehicle"):
        assert rehearsal.node_params[node]["mass_kg"] == rehearsal.node_params["mpc"]["mass_kg"]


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
    assert launch._missed_start(ok, _AliveSupervisor(), lambda: False, timeout_s=1.0) == []
    late_odom = _FakeRecorder({**ok.first_stamp_ns, "/q2p/platform/odom": 620_000_000}, clock_ns=800_000_000)
    assert launch._missed_start(late_odom, _AliveSupervisor(), lambda: False, 1.0) == ["/q2p/platform/odom"]
    late_clock = _FakeRecorder({"/clock": 620_000_000}, clock_ns=800_000_000)
    assert launch._missed_start(late_clock, _AliveSupervisor(), lambda: False, 1.0) == ["/clock"]
