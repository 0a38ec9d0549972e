"""The vehicle constants (QuadParams) as declared ROS parameters, from q2p_quad_sim's FIELD_INFO, so
a profile's shared `vehicle` block reaches the bridge and the PX4-like vehicle as it reaches the
simulator and the MPC."""

from __future__ import annotations

from q2p_msgs_py.node_utils import Param
from q2p_quad_sim.params import FIELD_INFO, QuadParams


def vehicle_params(defaults: QuadParams | None = None) -> list[Param]:
    values = (defaults or QuadParams()).to_dict()
    return [Param(name, values[name], info[0], info[1], info[2]) for name, info in FIELD_INFO.items()]


def quad_from_values(values: dict) -> QuadParams:
    return QuadParams.from_mapping({k: values[k] for k in FIELD_INFO})
