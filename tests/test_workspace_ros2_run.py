"""The workspace builds with colcon, and every executable resolves through ament_index exactly as
`ros2 run PKG EXE` resolves it (ros2cli is not available here: this is its lookup, spelled out):
package prefix from the ament resource index, then `<prefix>/lib/<package>/<executable>`.
Each one is then started from the install space, far enough to see it run; and each `ros2 run` line
of the launcher's README (src/q2p_bringup/README.md) runs as written and its node comes up with
the values its parameter files set (the nodes with a README line are started from the install
space by their line's test, not twice)."""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from q2p_runtime.node_utils import call_service

from q2p_bringup import config as cfg
from q2p_runtime import param_files

REPO = Path(__file__).resolve().parents[1]

# docs/architecture.md, "Packages": what `ros2 run` must find.
EXECUTABLES = {
    "q2p_target_model": ["target_model_node", "scenario_player"],
    "q2p_mpc_node": ["mpc_node"],
    "q2p_quad_sim": ["quad_sim_node"],
    "q2p_mavlink_bridge": ["mavlink_bridge_node", "px4_like_vehicle"],
    "q2p_bringup": ["q2p-launch"],
    "q2p_gym": ["policy_node"],  # the Gymnasium envs, and a trained policy's node
}
# The default node name each executable creates (so the test can see it join the graph).
NODE_NAMES = {
    "target_model_node": "target_model",
    "scenario_player": "scenario_player",
    "mpc_node": "mpc",
    "quad_sim_node": "quad_sim",
    "mavlink_bridge_node": "mavlink_bridge",
}
# Nodes that need an argument to come up (no README line: their input is made here).
EXTRA_NODE_NAMES = {"policy_node": "scenario_player"}  # the player's slot (q2p_gym.policy_node)


@pytest.fixture(scope="module")
def install_space(tmp_path_factory):
    """colcon build of src/ into a temporary install; returns (install dir, environment) as a
    sourced setup.sh would leave it."""
    base = tmp_path_factory.mktemp("colcon")
    colcon = Path(sys.executable).parent / "colcon"
    result = subprocess.run(
        [str(colcon), "--log-base", str(base / "log"), "build", "--base-paths", str(REPO / "src"),
         "--build-base", str(base / "build"), "--install-base", str(base / "install")],
        cwd=REPO, capture_output=True, text=True, timeout=240,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    install = base / "install"
    prefixes = sorted(p for p in install.iterdir() if (p / "share" / "ament_index").is_dir())
    env = dict(os.environ)
    venv_prefix = str(Path(sys.executable).parents[1])
    # The install space overlays the venv (where the ROS wheels put their own ament index).
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(p) for p in prefixes] + [venv_prefix])
    env["PYTHONPATH"] = os.pathsep.join(str(p / "lib/python3.11/site-packages") for p in prefixes)
    # The install space's C helpers, into its installed packages (the README's line after colcon build).
    built = subprocess.run([sys.executable, "-m", "q2p_native", "build"], env=env, capture_output=True,
                           text=True, timeout=300)
    assert built.returncode == 0, built.stderr[-3000:]
    return install, env


def resolve_like_ros2_run(package: str, executable: str, env: dict) -> Path:
    code = (
        "import sys; from ament_index_python.packages import get_package_prefix; "
        "print(get_package_prefix(sys.argv[1]))"
    )
    prefix = subprocess.run(
        [sys.executable, "-c", code, package], env=env, capture_output=True, text=True, check=True
    ).stdout.strip()
    return Path(prefix) / "lib" / package / executable


@pytest.mark.ros
def test_every_package_is_in_the_ament_index(install_space):
    install, env = install_space
    for package in sorted(p.parent.name for p in (REPO / "src").glob("q2p_*/package.xml")):
        prefix = resolve_like_ros2_run(package, "", env).parent.parent
        assert prefix.parent == install, f"{package} resolved to {prefix}, not the install space"
        assert (prefix / "share" / package / "package.xml").is_file()
    # The package data the processes' environment names (ros_env.FASTDDS_PROFILE) is installed.
    (profile,) = (install / "q2p_runtime").glob("lib/python3*/site-packages/q2p_runtime/fastdds_profile.xml")
    assert "USER_DATA_ONLY" in profile.read_text()


@pytest.mark.ros
@pytest.mark.parametrize(
    "package,executable", [(p, e) for p, exes in EXECUTABLES.items() for e in exes]
)
def test_executable_resolves_and_runs(install_space, package, executable, ros_env, tmp_path):
    install, env = install_space
    env = {**env, **{k: ros_env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}}
    path = resolve_like_ros2_run(package, executable, env)
    assert path.is_file() and os.access(path, os.X_OK), f"{path} is not an executable file"
    assert path.is_relative_to(install)
    if executable == "q2p-launch":
        result = subprocess.run([str(path), "--help"], env=env, capture_output=True, text=True, timeout=60)
        assert result.returncode == 0 and "--profile" in result.stdout, result.stdout + result.stderr
        return
    if executable in {shlex.split(line)[3] for line in NODE_LINES}:
        # This path, resolved the same way, is started and comes up (answers get_parameters) in
        # test_readme_ros2_run_line_comes_up_with_the_values_its_files_set with its README line.
        return
    args = []
    if executable == "policy_node":  # it flies a policy: a tiny exported one
        from policy_fixtures import write_tiny_policy

        args = ["--ros-args", "-p", f"policy_path:={write_tiny_policy(tmp_path / 'p.onnx')}"]
    names_of = {**NODE_NAMES, **EXTRA_NODE_NAMES}
    proc = subprocess.Popen([str(path), *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        if executable in names_of:
            from ros_harness import Probe

            with Probe(env=ros_env) as probe:
                deadline = time.monotonic() + 40.0
                while time.monotonic() < deadline and proc.poll() is None:
                    if names_of[executable] in probe.node.get_node_names():
                        break
                    time.sleep(0.2)
                names = probe.node.get_node_names()
            assert proc.poll() is None, f"{executable} exited early:\n{proc.communicate()[0][-3000:]}"
            assert names_of[executable] in names, f"{executable} never joined the graph: {names}"
        else:
            time.sleep(3.0)
            assert proc.poll() is None, f"{executable} exited early:\n{proc.communicate()[0][-3000:]}"
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


# --- the README's `ros2 run` lines, verbatim ---------------------------------------------------
ROS2_RUN_README = REPO / "src" / "q2p_bringup" / "README.md"


def _readme_ros2_run_lines() -> list[str]:
    """The `ros2 run ...` lines of the code block under "Running one node with `ros2 run`" in the
    launcher's README."""
    text = ROS2_RUN_README.read_text()
    section = text.split("## Running one node with `ros2 run`", 1)[1]
    block = section.split("```", 2)[1]
    return [line.strip() for line in block.splitlines() if line.strip().startswith("ros2 run ")]


README_LINES = _readme_ros2_run_lines()
NODE_LINES = [line for line in README_LINES if shlex.split(line)[3] in NODE_NAMES]


def _ros_args(args: list[str]) -> tuple[list[Path], list[tuple[str | None, str, object]], str | None]:
    """--params-file paths, -p rules as (node or None, name, value) and a -r __node:= remap."""
    files, rules, node_name = [], [], None
    tail = args[args.index("--ros-args") + 1:] if "--ros-args" in args else []
    for flag, value in zip(tail[::2], tail[1::2], strict=True):
        if flag == "--params-file":
            files.append(REPO / value)
        elif flag in ("-p", "--param"):
            key, _, raw = value.partition(":=")
            node, _, name = key.rpartition(":")
            rules.append((node or None, name, yaml.safe_load(raw)))
        elif flag in ("-r", "--remap") and value.startswith("__node:="):
            node_name = value.split(":=", 1)[1]
        else:
            raise AssertionError(f"the test does not know {flag} {value}")
    return files, rules, node_name


def _expected(files: list[Path], rules, node_name: str) -> tuple[dict, set[str]]:
    """What the line means the node to get: the files' values for it (its sections and `/**`, as
    rcl orders them: q2p_runtime.param_files.effective_params), then the -p values. And the keys set in
    the node's own sections (it must declare each; a `/**` key may be another node's)."""
    layers = [cfg.load_sections(f) for f in files]
    values = param_files.effective_params(layers, node_name)
    for node, name, value in rules:
        if node in (None, node_name):
            values[name] = value
    own = set(param_files.own_keys(layers, node_name)) | {name for node, name, _ in rules if node == node_name}
    return values, own


def _call(node, srv_type, service: str, request, timeout_s: float):
    # The service is up once the node exists; it answers once the node spins, which a node that
    # builds its solver first (the MPC) does later on a loaded machine: the same bound.
    response = call_service(node, srv_type, service, request, timeout_s)
    assert response is not None, f"{service} not answered in {timeout_s} s"
    return response


def _get_parameters(node, node_name: str, names: list[str], timeout_s: float) -> dict:
    """{name: value} over the node's parameter services, None for a name it does not declare
    (rclpy answers get_parameters with nothing at all if one name is undeclared: ask those declared)."""
    from rcl_interfaces.srv import GetParameters, ListParameters
    from rclpy.parameter import parameter_value_to_python

    listed = _call(node, ListParameters, f"/{node_name}/list_parameters", ListParameters.Request(), timeout_s)
    declared = [n for n in names if n in set(listed.result.names)]
    got = _call(node, GetParameters, f"/{node_name}/get_parameters", GetParameters.Request(names=declared), 10.0)
    values = dict(zip(declared, (parameter_value_to_python(v) for v in got.values), strict=True))
    return {n: values.get(n) for n in names}


def _same(value, expected) -> bool:
    if isinstance(expected, list):
        return len(list(value)) == len(expected) and all(_same(v, e) for v, e in zip(value, expected, strict=True))
    if isinstance(expected, float) and not isinstance(expected, bool):
        return value == pytest.approx(expected, rel=1e-12)
    return value == expected


def test_the_readme_has_a_line_for_every_node_and_the_launcher():
    executables = [shlex.split(line)[3] for line in README_LINES]
    assert sorted(executables) == sorted([*NODE_NAMES, "q2p-launch"])
    assert all(shlex.split(line)[:2] == ["ros2", "run"] for line in README_LINES)


@pytest.mark.ros
@pytest.mark.parametrize("line", NODE_LINES, ids=lambda line: shlex.split(line)[3])
def test_readme_ros2_run_line_comes_up_with_the_values_its_files_set(install_space, line, ros_env):
    """The line as written, `ros2 run PKG EXE` resolved as ros2 run resolves it, run from the
    repository root: the node answers get_parameters with every value its files and -p set.
    The bridge's line: field.yaml's connection is loopback (checked); it is moved to a free port
    with one -p after the verbatim arguments, so parallel runs on this machine never share it."""
    install, env = install_space
    env = {**env, **{k: ros_env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}}
    _, _, package, executable, *args = shlex.split(line)
    path = resolve_like_ros2_run(package, executable, env)
    assert path.is_relative_to(install)
    files, rules, remap = _ros_args(args)
    node_name = remap or NODE_NAMES[executable]
    expected, own = _expected(files, rules, node_name)
    if executable == "mavlink_bridge_node":
        host = expected["connection"].split(":")[1]
        assert host == "127.0.0.1", f"field.yaml's connection {expected['connection']!r} is not loopback"
        port = cfg.free_udp_port()
        connection = f"udpin:127.0.0.1:{port}"
        args += ["-p", f"{node_name}:connection:={connection}"]  # a node's own section: name it
        expected["connection"] = connection
    proc = subprocess.Popen([str(path), *args], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        from ros_harness import Probe

        with Probe(env=ros_env) as probe:
            got = _get_parameters(probe.node, node_name, sorted(expected), timeout_s=120.0)
        assert proc.poll() is None, f"{executable} exited early:\n{proc.communicate()[0][-3000:]}"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            output = proc.communicate(timeout=15)[0]
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            output = proc.communicate()[0]
    undeclared = sorted(k for k in own if got[k] is None)
    assert undeclared == [], f"{node_name} does not declare {undeclared}\n{output[-2000:]}"
    wrong = {k: (got[k], v) for k, v in expected.items() if got[k] is not None and not _same(got[k], v)}
    assert wrong == {}, f"{node_name}: (got, the files say) {wrong}"
    print(f"{executable}: {sum(v is not None for v in got.values())} parameters as the files set them")


def test_readme_q2p_launch_line_plans_a_consistent_run(tmp_path):
    """The launcher's line, planned as its main would run it (the whole run is test_launch_e2e's):
    the profile, scenario and rules hold; the plan writes nothing and starts nothing."""
    from q2p_bringup import launch

    line = next(line for line in README_LINES if shlex.split(line)[3] == "q2p-launch")
    args = launch.build_parser().parse_args(shlex.split(line)[4:])
    opts = launch.RunOptions(profile=args.profile, scenario=args.scenario, mode=args.mode,
                             out_dir=REPO / args.out, duration_s=args.duration, overrides=launch.parse_set(args.set))
    plan = launch.plan_run(opts, env={"ROS_DOMAIN_ID": "1"})
    assert (plan.profile, plan.scenario, plan.out_dir) == ("sim", "pitch_disturbance", (REPO / "runs" / "pitch"))
    assert {p.node_name for p in plan.processes} == {"quad_sim", "mpc", "target_model", "scenario_player"}
