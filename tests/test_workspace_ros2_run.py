"""The workspace builds with colcon, and every executable resolves through ament_index exactly as
`ros2 run PKG EXE` resolves it (ros2cli is not available here: this is its lookup, spelled out):
package prefix from the ament resource index, then `<prefix>/lib/<package>/<executable>`.
Each one is then started from the install space, far enough to see it run."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# docs/architecture.md, "Packages": what `ros2 run` must find.
EXECUTABLES = {
    "q2p_target_model": ["target_model_node", "scenario_player"],
    "q2p_mpc_node": ["mpc_node"],
    "q2p_quad_sim": ["quad_sim_node"],
    "q2p_mavlink_bridge": ["mavlink_bridge_node", "px4_like_vehicle"],
    "q2p_bringup": ["q2p-launch"],
}
# The default node name each executable creates (so the test can see it join the graph).
NODE_NAMES = {
    "target_model_node": "target_model",
    "scenario_player": "scenario_player",
    "mpc_node": "mpc",
    "quad_sim_node": "quad_sim",
    "mavlink_bridge_node": "mavlink_bridge",
}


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


def test_every_package_is_in_the_ament_index(install_space):
    install, env = install_space
    for package in ["q2p_msgs_py", *EXECUTABLES]:
        prefix = resolve_like_ros2_run(package, "", env).parent.parent
        assert prefix.parent == install, f"{package} resolved to {prefix}, not the install space"
        assert (prefix / "share" / package / "package.xml").is_file()


@pytest.mark.ros
@pytest.mark.parametrize(
    "package,executable", [(p, e) for p, exes in EXECUTABLES.items() for e in exes]
)
def test_executable_resolves_and_runs(install_space, package, executable, ros_env):
    install, env = install_space
    env = {**env, **{k: ros_env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}}
    path = resolve_like_ros2_run(package, executable, env)
    assert path.is_file() and os.access(path, os.X_OK), f"{path} is not an executable file"
    assert path.is_relative_to(install)
    if executable == "q2p-launch":
        result = subprocess.run([str(path), "--help"], env=env, capture_output=True, text=True, timeout=60)
        assert result.returncode == 0 and "--profile" in result.stdout, result.stdout + result.stderr
        return
    proc = subprocess.Popen([str(path)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        if executable in NODE_NAMES:
            from ros_harness import Probe

            with Probe() as probe:
                deadline = time.monotonic() + 40.0
                while time.monotonic() < deadline and proc.poll() is None:
                    if NODE_NAMES[executable] in probe.node.get_node_names():
                        break
                    time.sleep(0.2)
                names = probe.node.get_node_names()
            assert proc.poll() is None, f"{executable} exited early:\n{proc.communicate()[0][-3000:]}"
            assert NODE_NAMES[executable] in names, f"{executable} never joined the graph: {names}"
        else:
            time.sleep(3.0)
            assert proc.poll() is None, f"{executable} exited early:\n{proc.communicate()[0][-3000:]}"
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
