"""The node declares every core setting: one ROS parameter per MpcConfig field and per vehicle
field of QuadParams (the same names quad_sim uses), each default inside its declared range."""

from __future__ import annotations

import dataclasses

from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.node import NODE_PARAMS, config_params, vehicle_params
from q2p_vehicle.params import QuadParams
from q2p_vehicle.params import vehicle_params as the_vehicle_params


def test_every_config_and_vehicle_field_is_a_parameter():
    assert [p.name for p in config_params()] == [f.name for f in dataclasses.fields(MpcConfig)]
    assert {p.name for p in vehicle_params()} == {f.name for f in dataclasses.fields(QuadParams)}


def test_the_mpc_and_quad_sim_declare_exactly_the_vehicle_list(monkeypatch):
    """Both nodes declare the vehicle's own list (q2p_vehicle.params.vehicle_params), not a copy:
    the declared lists are recorded without starting ROS."""
    from q2p_mpc_node import node as mpc_node
    from q2p_quad_sim import node as sim_node

    declared = {}

    class Stop(Exception):
        pass

    def record(name):
        def declare(node, params):
            declared[name] = list(params)
            raise Stop

        return declare

    monkeypatch.setattr(mpc_node, "declare_parameters", record("mpc"))
    monkeypatch.setattr(sim_node, "declare_parameters", record("quad_sim"))
    for cls in (mpc_node.MpcNode, sim_node.QuadSimNode):
        monkeypatch.setattr(cls.__mro__[1], "__init__", lambda self, *a, **k: None)
        try:
            cls()
        except Stop:
            pass
    vehicle = the_vehicle_params()
    for name in ("mpc", "quad_sim"):
        names = {p.name for p in vehicle}
        assert [p for p in declared[name] if p.name in names] == vehicle, name


def test_defaults_are_inside_their_ranges_and_choices():
    for p in config_params() + vehicle_params() + NODE_PARAMS:
        assert p.description
        if p.min is not None and not isinstance(p.default, (list, tuple, bool)):
            assert p.min <= p.default <= p.max, p.name
        if p.choices:
            assert p.default in p.choices, p.name


def test_parameters_round_trip_into_the_core():
    values = {p.name: p.default for p in config_params()}
    assert MpcConfig.from_mapping(values) == MpcConfig()
    assert QuadParams.from_mapping({p.name: p.default for p in vehicle_params()}) == QuadParams()


def test_prebuild_reads_the_node_parameter_file(tmp_path, capsys):
    from q2p_mpc_node import prebuild

    path = tmp_path / "mpc.yaml"
    path.write_text("mpc:\n  ros__parameters:\n    nodes: 10\n    codegen: false\n    mass_kg: 2.5\n    control_rate_hz: 50.0\n")
    assert prebuild.main([str(path)]) == 0
    assert "N=10" in capsys.readouterr().out


def test_prebuild_resolves_its_files_as_rcl_does(tmp_path, capsys):
    """The wildcard section reaches the mpc, its own section beats it, a later file wins: the
    problem built is the one the node builds from the same --params-file list."""
    from q2p_mpc_node import prebuild

    first = tmp_path / "sim.yaml"
    first.write_text("/**:\n  ros__parameters:\n    nodes: 12\n    codegen: false\n"
                     "mpc:\n  ros__parameters:\n    nodes: 10\n")
    later = tmp_path / "vehicle.yaml"
    later.write_text("/**:\n  ros__parameters:\n    nodes: 14\n")
    assert prebuild.main([str(first)]) == 0
    assert "N=10" in capsys.readouterr().out  # own section over the wildcard
    later_own = tmp_path / "scenario.yaml"
    later_own.write_text("mpc:\n  ros__parameters:\n    nodes: 8\n")
    assert prebuild.main([str(first), str(later), str(later_own)]) == 0
    assert "N=8" in capsys.readouterr().out
