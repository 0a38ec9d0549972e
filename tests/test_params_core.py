"""The ROS-free parameter description (q2p_msgs_py.params): the check of a value against its Param,
and Params generated from a dataclass's fields. No rclpy here: the module must not need it."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest
from q2p_msgs_py.params import (
    Param,
    ParameterError,
    check_value,
    check_values,
    dataclass_param_names,
    dataclass_params,
    param_field,
)


def test_range_is_checked_and_names_the_parameter():
    p = Param("rate_hz", 50.0, "rate [Hz]", 1.0, 100.0)
    assert check_value(p, 1.0) == 1.0
    assert check_value(p, 100.0) == 100.0
    with pytest.raises(ParameterError, match=r"'rate_hz' = 0.5 is below its minimum 1.0"):
        check_value(p, 0.5)
    with pytest.raises(ParameterError, match=r"'rate_hz' = 100.5 is above its maximum 100.0"):
        check_value(p, 100.5)
    with pytest.raises(ParameterError, match="'rate_hz' = nan is not a number"):
        check_value(p, float("nan"))


def test_one_sided_range():
    low = Param("gain", 1.0, "gain", min=0.0)
    assert check_value(low, 1e9) == 1e9
    with pytest.raises(ParameterError):
        check_value(low, -1e-9)


def test_int_is_widened_for_a_float_parameter_only():
    as_float = check_value(Param("t_s", 1.0, "time [s]", 0.0, 10.0), 3)
    assert as_float == 3.0 and type(as_float) is float
    as_int = check_value(Param("n", 3, "count", 1, 10), 4)
    assert as_int == 4 and type(as_int) is int
    flag = check_value(Param("on", False, "switch"), True)
    assert flag is True


def test_choices_are_checked():
    p = Param("solver", "rti", "solver", choices=("rti", "ipopt"))
    assert check_value(p, "ipopt") == "ipopt"
    with pytest.raises(ParameterError, match=r"'solver' = 'sqp' is not one of \['rti', 'ipopt'\]"):
        check_value(p, "sqp")


def test_vectors_pass_a_param_without_range():
    p = Param("position_enu_m", [0.0, 0.0, 1.0], "position [m]")
    assert check_value(p, [1.0, 2.0, 3.0]) == [1.0, 2.0, 3.0]


def test_check_values_fills_defaults_and_checks_every_one():
    params = [Param("a", 1.0, "a", 0.0, 2.0), Param("b", 2, "b", 0, 5)]
    assert check_values(params, {"a": 2}) == {"a": 2.0, "b": 2}
    with pytest.raises(ParameterError, match="'b'"):
        check_values(params, {"b": 6})


def test_parameter_error_is_a_value_error():
    assert issubclass(ParameterError, ValueError)


@dataclasses.dataclass(frozen=True)
class _Example:
    rate_hz: float = param_field(50.0, "rate [Hz]", 1.0, 100.0)
    internal: int = 7  # not a parameter: no param_field
    offsets_m: tuple = param_field((0.0, 1.0), "offsets [m]")
    mode: str = param_field("a", "mode", choices=("a", "b"))


def test_dataclass_params_take_the_fields_metadata_and_defaults():
    assert dataclass_param_names(_Example) == ("rate_hz", "offsets_m", "mode")
    assert dataclass_params(_Example) == [
        Param("rate_hz", 50.0, "rate [Hz]", 1.0, 100.0),
        Param("offsets_m", [0.0, 1.0], "offsets [m]"),  # a tuple default is declared as a list
        Param("mode", "a", "mode", choices=("a", "b")),
    ]
    # An instance gives its own values as the defaults.
    assert [p.default for p in dataclass_params(_Example(rate_hz=20.0, mode="b"))] == [20.0, [0.0, 1.0], "b"]
    assert _Example().rate_hz == 50.0 and _Example().internal == 7


def test_the_module_imports_without_ros():
    code = (
        "import sys; import q2p_msgs_py.params, q2p_vehicle.params; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces')]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_coerce_converts_only_where_nothing_is_lost():
    from q2p_msgs_py.params import coerce_value

    end = Param("end_s", -1.0, "end [s]", -1.0, 1e6)
    for given in (-1, "-1", "-1.0", -1.0):
        value = coerce_value(end, given)
        assert value == -1.0 and type(value) is float, given
    assert coerce_value(end, "1e-3") == 0.001  # YAML 1.1 reads 1e-3 as a string
    n = Param("n", 20, "count", 1, 1000)
    assert coerce_value(n, 3.0) == 3 and type(coerce_value(n, "3.0")) is int
    flag = Param("on", False, "switch")
    assert coerce_value(flag, "True") is True and coerce_value(flag, "off") is False
    vec = Param("w", [0.0, 0.0, 0.0], "wind [m/s]")
    assert coerce_value(vec, [1, 2, 3]) == [1.0, 2.0, 3.0]
    assert coerce_value(Param("name", "x", "a name"), "007") == "007"  # a string keeps its text
    for param, bad in [(end, "soon"), (end, True), (end, 2**60), (n, 2.5), (n, float("inf")), (n, False),
                       (flag, 1), (flag, "maybe"), (vec, "[1, a]"), (vec, 1.0), (Param("s", "x", "s"), 1)]:
        with pytest.raises(ParameterError, match=rf"parameter '{param.name}' is an? "):
            coerce_value(param, bad)


def test_refusal_gives_type_and_range():
    from q2p_msgs_py.params import coerce_value, describe_type, type_name

    rate = Param("rate_hz", 50.0, "rate [Hz]", 1.0, 100.0)
    assert describe_type(rate) == "double in [1.0, 100.0]"
    assert type_name(Param("v", [1, 2], "ints")) == "integer[]"
    assert describe_type(Param("g", 1.0, "gain", min=0.0)) == "double >= 0.0"
    with pytest.raises(ParameterError, match=r"'rate_hz' is a double in \[1.0, 100.0\]: 0.5 is below its minimum 1.0"):
        coerce_value(rate, "0.5")
    with pytest.raises(ParameterError, match=r"'n' is an integer in \[1, 9\]: 2.5 is not a whole number"):
        coerce_value(Param("n", 3, "count", 1, 9), "2.5")


def test_a_node_config_is_its_declared_parameters_written_once():
    """ParamConfig: the declared list is the config's fields (its parts' too, one flat namespace),
    from_values checks each against its range, and values() gives back what built it."""
    from q2p_mavlink_bridge.bridge import BridgeConfig
    from q2p_msgs_py.params import ParameterError
    from q2p_quad_sim.config import QuadSimConfig
    from q2p_target_model.config import TargetConfig

    for config_type in (TargetConfig, QuadSimConfig, BridgeConfig):
        declared = config_type.params()
        names = [p.name for p in declared]
        assert len(names) == len(set(names)), f"{config_type.__name__} declares a name twice"
        defaults = config_type()
        assert config_type.from_values({}) == defaults
        assert config_type.from_values(defaults.values()) == defaults
        assert set(defaults.values()) == set(names)
    target = TargetConfig.from_values({"shield": True, "initial_airspeed_mps": 20, "initial_position_enu_m": [1, 2, 3]})
    assert target.shield_config.shield and target.initial_airspeed_mps == 20.0
    assert target.initial_position_enu_m == (1, 2, 3)
    sim = QuadSimConfig.from_values({"mass_kg": 2.5})
    assert sim.vehicle.mass_kg == 2.5
    bridge = BridgeConfig.from_values({"failsafe_mode": "land", "max_command_attempts": 3})
    assert bridge.failsafe.failsafe_mode == "land" and bridge.handshake.max_command_attempts == 3
    with pytest.raises(ParameterError, match="'initial_airspeed_mps' = 400.0 is above its maximum 300.0"):
        TargetConfig.from_values({"initial_airspeed_mps": 400.0})
    with pytest.raises(ParameterError, match="'failsafe_mode'"):
        BridgeConfig.from_values({"failsafe_mode": "crash"})
    with pytest.raises(KeyError, match="no parameter 'airspeed'"):
        TargetConfig.param("airspeed")
    assert TargetConfig.param("initial_airspeed_mps").max == 300.0
