"""The field and rehearsal profile files name only declared parameters of the bridge's nodes, and
their values build valid configurations."""

from __future__ import annotations

import pytest
import yaml
from q2p_mavlink_bridge.px4_like import Px4LikeConfig
from q2p_mavlink_bridge.thrust_map import ThrustMap
from q2p_mpc_node.config import MpcConfig
from q2p_vehicle.params import QuadParams, vehicle_params
from ros_harness import CONFIG_DIR

from q2p_mavlink_bridge import node as bridge_node
from q2p_mavlink_bridge import px4_like_node

NODES = {"mavlink_bridge": bridge_node, "px4_like_vehicle": px4_like_node}


@pytest.mark.parametrize("profile", ["field.yaml", "rehearsal.yaml"])
def test_profile_names_only_declared_parameters(profile):
    data = yaml.safe_load((CONFIG_DIR / profile).read_text())
    assert "mavlink_bridge" in data
    for node_name, section in data.items():
        if node_name == "mpc":  # the MPC's settings for a PX4 vehicle (its estimator off)
            fields = MpcConfig().to_dict()
            for key, value in section["ros__parameters"].items():
                assert key in fields and type(value) is type(fields[key]), f"{profile}: mpc.{key}"
            continue
        module = NODES[node_name]
        declared = {p.name: p for p in module.declared_params()}
        values = {name: p.default for name, p in declared.items()}
        for key, value in section["ros__parameters"].items():
            assert key in declared, f"{profile}: {node_name}.{key} is not a declared parameter"
            assert type(value) is type(declared[key].default), f"{profile}: {node_name}.{key} type"
            values[key] = value
        module.config_from_values(values)  # raises ParameterError on a bad combination


@pytest.mark.parametrize("node_name", sorted(NODES))
def test_bridge_nodes_declare_exactly_the_vehicle_list(node_name):
    vehicle = vehicle_params()
    names = {p.name for p in vehicle}
    assert [p for p in NODES[node_name].declared_params() if p.name in names] == vehicle
    names_declared = [p.name for p in NODES[node_name].declared_params()]
    assert len(names_declared) == len(set(names_declared)), "a parameter declared twice"


def test_px4_like_parameters_are_the_config_with_its_defaults():
    """px4_like_vehicle's parameters come from Px4LikeConfig: their defaults build the default config
    (the ENU start state converted back to NED), and a changed value reaches the config."""
    values = {p.name: p.default for p in px4_like_node.declared_params()}
    assert px4_like_node.config_from_values(values) == Px4LikeConfig()
    assert QuadParams.from_values(values) == QuadParams()
    values.update(rate_gain_per_s=12.0, initial_position_enu_m=[1.0, 2.0, 3.0], initial_yaw_enu_rad=0.0,
                  ground_altitude_m=5.0)
    config = px4_like_node.config_from_values(values)
    assert config.rate_gain_per_s == 12.0
    assert config.initial_position_ned == (2.0, 1.0, -3.0)
    assert config.initial_yaw_rad == pytest.approx(0.5 * 3.141592653589793)  # ENU east = NED yaw 90 deg
    assert config.ground_down_m == -5.0
    declared = {p.name: p for p in px4_like_node.declared_params()}
    assert declared["sim_dt_s"].min == 0.0005 and declared["offboard_loss_mode"].choices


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
