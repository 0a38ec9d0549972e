"""The field and rehearsal profile files name only declared parameters of the bridge's nodes, and
their values build valid configurations."""

from __future__ import annotations

import pytest
import yaml
from q2p_mavlink_bridge.thrust_map import ThrustMap
from ros_harness import CONFIG_DIR

from q2p_mavlink_bridge import node as bridge_node
from q2p_mavlink_bridge import px4_like_node

NODES = {"mavlink_bridge": bridge_node, "px4_like_vehicle": px4_like_node}


@pytest.mark.parametrize("profile", ["field.yaml", "rehearsal.yaml"])
def test_profile_names_only_declared_parameters(profile):
    data = yaml.safe_load((CONFIG_DIR / profile).read_text())
    assert "mavlink_bridge" in data
    for node_name, section in data.items():
        module = NODES[node_name]
        declared = {p.name: p for p in module.PARAMS}
        values = {name: p.default for name, p in declared.items()}
        for key, value in section["ros__parameters"].items():
            assert key in declared, f"{profile}: {node_name}.{key} is not a declared parameter"
            assert type(value) is type(declared[key].default), f"{profile}: {node_name}.{key} type"
            values[key] = value
        module.config_from_values(values)  # raises ParameterError on a bad combination


def test_thrust_map_anchors_hover_and_scales():
    linear = ThrustMap(model_hover_fraction=0.5, px4_hover_thrust=0.4, kind="linear")
    assert linear.normalized_thrust([0.5] * 4) == pytest.approx(0.4)
    assert linear.normalized_thrust([0.6, 0.4, 0.7, 0.3]) == pytest.approx(0.4)  # mean is hover
    assert linear.normalized_thrust([0.6] * 4) == pytest.approx(0.48)
    root = ThrustMap(model_hover_fraction=0.5, px4_hover_thrust=0.4, kind="sqrt")
    assert root.normalized_thrust([0.5] * 4) == pytest.approx(0.4)
    assert root.normalized_thrust([1.0] * 4) == pytest.approx(min(0.95, 0.4 * 2**0.5))
    assert linear.normalized_thrust([0.0] * 4) == linear.thrust_min
    assert linear.normalized_thrust([1.0] * 4) == pytest.approx(0.8)
    with pytest.raises(ValueError):
        ThrustMap(kind="cubic")
