"""Every package declares in its package.xml what its code imports: the other q2p packages, ROS
packages (rclpy, message packages) and Python libraries (by their rosdep key), so colcon orders
the builds and rosdep installs what a node needs."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGES = sorted(p.parent for p in SRC.glob("q2p_*/package.xml"))
# Import names whose rosdep key is not python3-<name> (underscores become dashes otherwise).
ROSDEP_KEY = {"serial": "python3-serial"}
# ROS packages imported by their own name (rclpy and the message packages).
ROS_PACKAGES = {"rclpy", "builtin_interfaces", "std_msgs", "nav_msgs", "geometry_msgs", "trajectory_msgs",
                "diagnostic_msgs", "rosgraph_msgs", "rcl_interfaces", "lifecycle_msgs", "ament_index_python"}

# Scripts another interpreter runs: their imports are that venv's (pinned in its requirements file),
# not the package's dependencies.
OTHER_INTERPRETER = {"q2p_bench/pyflyt_anchor.py"}  # the PyFlyt venv's: requirements-pyflyt.txt


def _imports(package_dir: Path) -> set[str]:
    names = set()
    for path in (package_dir / package_dir.name).rglob("*.py"):
        if f"{package_dir.name}/{path.name}" in OTHER_INTERPRETER:
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != package_dir.name and n != "__future__"}


def _key(name: str) -> str:
    if name.startswith("q2p_") or name in ROS_PACKAGES:
        return name
    return ROSDEP_KEY.get(name, "python3-" + name.replace("_", "-"))


def _declared(package_dir: Path) -> set[str]:
    root = ET.parse(package_dir / "package.xml").getroot()
    return {e.text.strip() for tag in ("exec_depend", "depend") for e in root.iter(tag)}


@pytest.mark.parametrize("package_dir", PACKAGES, ids=lambda p: p.name)
def test_every_import_is_declared(package_dir):
    missing = sorted({_key(n) for n in _imports(package_dir)} - _declared(package_dir))
    assert not missing, f"{package_dir.name}/package.xml lacks <exec_depend> for {missing}"


@pytest.mark.parametrize("package_dir", PACKAGES, ids=lambda p: p.name)
def test_no_q2p_package_is_declared_that_is_not_imported(package_dir):
    """A stale dependency orders the build wrongly and hides a layering: the controller, for one,
    needs the vehicle model, not the simulator."""
    imported = {n for n in _imports(package_dir) if n.startswith("q2p_")}
    if package_dir.name == "q2p_bringup":  # the launcher runs the node packages' executables
        imported |= {p.name for p in PACKAGES if "console_scripts" in (p / "setup.py").read_text()}
    stale = sorted(n for n in _declared(package_dir) if n.startswith("q2p_") and n not in imported)
    assert not stale, f"{package_dir.name}/package.xml declares {stale}, which its code does not import"
