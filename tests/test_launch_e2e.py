"""The launcher with the real nodes: lock-step determinism, the bag's contents, a node that dies,
and every key of config/*.yaml declared by the node it is meant for."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from lockstep_runs import DURATION_S
from q2p_runtime.node_utils import call_service
from ros_harness import NodeProcess, Probe

from q2p_bringup import bag, launch
from q2p_bringup import config as cfg
from q2p_msgs_py import contract, convert

pytestmark = pytest.mark.ros

TICK_NS = 20_000_000
# Metrics that depend on the physics only (not on the machine's speed).
DETERMINISTIC_KEYS = (
    "sim_time_s", "position_mse_m2", "position_rmse_m", "max_position_error_m", "altitude_departure_m",
    "saturation_fraction", "saturated_time_s", "saturation_intervals_s", "control_steps", "samples",
    "rejected_messages",
)


@pytest.fixture(scope="module")
def first_run(short_pitch_runs):
    return short_pitch_runs(0)  # exited 0 (tests/lockstep_runs.py)


def test_lockstep_runs_are_deterministic(first_run, short_pitch_runs):
    second = short_pitch_runs(1)  # the same run again, launched on its own
    # A lock-step wait that timed out (a node starved of CPU for lockstep_timeout_s) takes a step
    # without its input: that run is not the same run, whatever the code.
    for res in (first_run, second):
        misses = {n: k for n, k in res.report["deadline_misses_per_node"].items() if n != "mpc"}
        assert set(misses.values()) == {0}, misses
    for key in DETERMINISTIC_KEYS:
        assert second.report[key] == first_run.report[key], key
    assert first_run.report["control_steps"] == int(DURATION_S * 1e9 / TICK_NS) + 1
    assert first_run.report["unknown_parameters"] == {}


def test_motor_lag_tracks_within_20_percent_of_the_lag_free_run(first_run, short_pitch_runs):
    """The paper's T_lag = 1/30 s in the simulator only (the MPC's model has none)."""
    lagged = short_pitch_runs(0, lagged=True)  # exited 0 (tests/lockstep_runs.py: MOTOR_LAG)
    assert "motor lag on" in (lagged.out_dir / "logs" / "quad_sim.log").read_text()
    ratio = lagged.report["position_rmse_m"] / first_run.report["position_rmse_m"]
    print(f"motor lag: RMSE {lagged.report['position_rmse_m']:.4f} m vs {first_run.report['position_rmse_m']:.4f} m lag-free")
    assert ratio <= 1.2, ratio


def _distinct_stamps(messages, until_ns: int) -> set[int]:
    out = set()
    for m in messages:
        stamp = m.msg.clock if hasattr(m.msg, "clock") else m.msg.header.stamp
        t = convert.stamp_to_ns(stamp)
        if t <= until_ns:
            out.add(t)
    return out


def test_the_bag_holds_every_topic_with_the_expected_counts(first_run):
    bag_dir = first_run.out_dir / "bag"
    counts = bag.bag_topic_counts(bag_dir)
    assert set(counts) == {t.name for t in contract.ALL_TOPICS}
    assert bag.bag_topic_types(bag_dir) == {t.name: t.type_name for t in contract.ALL_TOPICS}
    msgs = bag.read_bag(bag_dir)
    until = int(DURATION_S * 1e9)
    ticks = set(range(0, until + 1, TICK_NS))
    # One message per lock-step tick on every stream of the loop (re-sent ticks are copies).
    for topic in (contract.CLOCK, contract.PLATFORM_ODOM, contract.MOTOR_COMMAND, contract.MPC_PLAN,
                  contract.TARGET_REFERENCE, contract.POLICY_COMMAND):
        assert _distinct_stamps(msgs[topic.name], until) == ticks, topic.name
        assert counts[topic.name] == len(msgs[topic.name]) >= len(ticks)
    # The target steps JSBSim at 120 Hz between ticks and publishes every step.
    target = _distinct_stamps(msgs[contract.TARGET_ODOM.name], until)
    assert abs(len(target) - (120 * DURATION_S + 1)) <= 2
    for topic in (contract.TARGET_STATUS, contract.PLATFORM_STATUS, contract.MPC_STATUS, contract.SCENARIO_STATUS):
        assert counts[topic.name] >= 1, topic.name
    assert counts[contract.BRIDGE_STATUS.name] == 0  # no bridge in the sim profile
    # The report counted what the bag holds.
    assert first_run.report["topic_counts"] == counts


def _clock_count(bag_dir: Path) -> int:
    try:
        info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, TypeError, KeyError, yaml.YAMLError):
        return 0
    return next(
        (t["message_count"] for t in info["topics_with_message_count"] if t["topic_metadata"]["name"] == "/clock"), 0
    )


def test_a_node_that_dies_ends_the_run_naming_it(tmp_path):
    out = tmp_path / "run"
    exe = str(Path(sys.executable).parent / "q2p-launch")
    proc = subprocess.Popen(
        [exe, "--scenario", "pitch_disturbance", "--duration", "600", "--out", str(out), "--no-plots"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while _clock_count(out / "bag") < 50:  # the loop has run 1 s of sim time
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the graph did not start stepping"
            time.sleep(0.2)
        pid = next(p["pid"] for p in json.loads((out / "run.json").read_text())["processes"] if p["node"] == "mpc")
        os.killpg(pid, signal.SIGKILL)
        t_kill = time.monotonic()
        proc.wait(10)
        elapsed = time.monotonic() - t_kill
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    _, stderr = proc.communicate()
    print(f"launcher exited {elapsed:.2f} s after the kill")
    assert proc.returncode == launch.EXIT_NODE_DIED
    rep = json.loads((out / "report.json").read_text())
    assert "node 'mpc' (mpc_node) killed by signal SIGKILL" in stderr
    assert rep["complete"] is False and rep["dead_node"] == "mpc" and "mpc" in rep["failure"]
    assert rep["sim_time_s"] >= 1.0 and rep["max_position_error_m"] is not None
    assert (out / "report.md").read_text().startswith("# q2p run")
    assert bag.bag_topic_counts(out / "bag")["/clock"] >= 50


def _union_of_config_keys() -> tuple[dict[str, dict], dict[str, str]]:
    """Every (node, key) any profile or scenario sets in a section of the node's own, and under
    "/**" every wildcard key (the first value seen), and each node's executable."""
    merged: dict[str, dict] = {}
    executables: dict[str, str] = {}

    def add(sections: dict) -> None:
        for node, params in sections.items():
            for key, value in params.items():
                merged.setdefault(node, {}).setdefault(key, value)

    for name in cfg.list_profiles():
        profile = cfg.load_profile(name)
        for proc in profile.processes:
            executables.setdefault(proc.node_name, proc.executable)
            for layer in profile.layers(proc.node_name):
                add(layer)
    for name in cfg.list_scenarios():
        add(cfg.load_scenario(name).node_params)
    return merged, executables


def test_every_config_key_is_a_declared_parameter(ros_env, tmp_path):
    """ROS accepts a parameter a node never declares without a word: every key of every profile
    and scenario must be one the node declares (asked over list_parameters), and every key of a
    `/**` section one that some node declares."""
    from rcl_interfaces.srv import ListParameters

    merged, executables = _union_of_config_keys()
    assert set(merged) - {cfg.WILDCARD} <= set(executables), "a config section names a node no profile starts"
    params_file = tmp_path / "all.yaml"
    data = cfg.substitute({n: {"ros__parameters": p} for n, p in merged.items()}, cfg.substitutions(cfg.config_dir()), "all")
    data.setdefault("mavlink_bridge", {"ros__parameters": {}})["ros__parameters"]["startup_heartbeat_timeout_s"] = 120.0
    params_file.write_text(yaml.safe_dump(data))
    procs = {n: NodeProcess(exe, ros_env, params_file=params_file, node_name=n) for n, exe in executables.items()}
    declared_by_any: set[str] = set()
    try:
        with Probe(env=ros_env) as probe:
            for name, proc in procs.items():
                # answered once the node spins (the MPC builds first)
                response = call_service(probe.node, ListParameters, f"/{name}/list_parameters",
                                        ListParameters.Request(), timeout_s=120.0)
                assert response is not None, f"/{name}/list_parameters not answered: " + proc.output()[-2000:]
                declared = set(response.result.names)
                declared_by_any |= declared
                keys = cfg.flatten_params(merged.get(name, {}))
                assert [k for k in keys if k not in declared] == [], name
    finally:
        for p in procs.values():
            p.stop()
    assert [k for k in merged[cfg.WILDCARD] if k not in declared_by_any] == []


def test_sigterm_stops_the_graph_cleanly_and_keeps_the_recording(tmp_path):
    # One real node is enough to see the stop: quad_sim alone in real time.
    profile = tmp_path / "profiles_one.yaml"
    profile.write_text(yaml.safe_dump({"profiles": {"one": {
        "modes": ["realtime"], "default_scenario": "pitch_disturbance",
        "node_params": {"quad_sim": {"engage_from_target": False, "initial_position_enu_m": [0.0, 0.0, 50.0]}},
        "processes": {"quad_sim": {"executable": "quad_sim_node"}},
    }}}))
    out = tmp_path / "run"
    exe = str(Path(sys.executable).parent / "q2p-launch")
    proc = subprocess.Popen(
        [exe, "--profile", str(profile), "--duration", "600", "--out", str(out), "--no-plots"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not (out / "run.json").is_file() or bag.bag_topic_counts(out / "bag").get("/q2p/platform/odom", 0) < 20:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.2)
        node_pid = json.loads((out / "run.json").read_text())["processes"][0]["pid"]
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 128 + signal.SIGTERM
    with pytest.raises(ProcessLookupError):
        os.kill(node_pid, 0)  # the node is gone too
    rep = json.loads((out / "report.json").read_text())
    assert rep["failure"] == "stopped by SIGTERM" and rep["exit_codes"] == {"quad_sim": 0}
    assert bag.bag_topic_counts(out / "bag")["/q2p/platform/odom"] >= 20
