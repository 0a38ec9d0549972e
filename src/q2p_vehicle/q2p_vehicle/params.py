"""QuadParams: the platform's constants, with units, loadable from a YAML mapping or ROS parameters.

No ROS import. The defaults size the quad to the X8's flight envelope (paper, "Simulation"):

* thrust-to-weight 2.0: max_thrust_per_motor_n = 2 m g / 4 = 9.81 N for m = 2.0 kg, so hover is
  at u_i = 0.5 and there is as much authority above hover as below it.
* 18 m/s level flight (the X8's cruise). Drag is linear in the air-relative body velocity,
  F = -k * v_air_body, with k = (0.40, 0.40, 0.60) N/(m/s). In steady level flight at V the body-x
  balance m g sin(tilt) = k_x V cos(tilt) gives tan(tilt) = k_x V / (m g) = 0.40 * 18 / 19.62, so a
  tilt of 20.1 deg, and the body-z balance T = m g cos(tilt) + k_z V sin(tilt) = 22.1 N = 1.13 m g,
  that is u_i = 0.56: it leaves 0.44 of each motor for climbing and manoeuvring. At the MPC's
  larger excursions (the X8 at 25 m/s) the tilt is 27 deg and u_i = 0.61, still unsaturated.
* arm 0.25 m (centre to motor) and inertia (0.03, 0.03, 0.05) kg m^2: a typical 2 kg, 500 mm quad.
* yaw_moment_per_thrust_m = 0.016: reaction torque of a prop per newton of its thrust.
* angular_drag_nm_per_radps = 0.01 each axis: a small rate damping (props' in-plane drag).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

from q2p_msgs_py.frames import G_MPS2
from q2p_msgs_py.params import Param, ParamConfig, dataclass_param_names, dataclass_params, param_field

_VECTOR_FIELDS = ("inertia_kg_m2", "linear_drag_n_per_mps", "angular_drag_nm_per_radps", "quadratic_drag_n_per_mps2")
_DEFAULT_MASS_KG = 2.0
_DEFAULT_GRAVITY_MPS2 = G_MPS2  # the vehicle's own value, standard by default
_DEFAULT_THRUST_TO_WEIGHT = 2.0


@dataclass(frozen=True)
class QuadParams(ParamConfig):
    """The vehicle's constants. Vectors are body FRD (x, y, z) tuples."""

    # Each field is also a ROS parameter (name, default, description, range): vehicle_params()
    # is the one list quad_sim, mpc, mavlink_bridge and px4_like_vehicle declare.
    mass_kg: float = param_field(_DEFAULT_MASS_KG, "vehicle mass [kg]", 0.05, 100.0)
    # centre to each motor (an X: motors at +-45 deg from body x)
    arm_length_m: float = param_field(0.25, "centre-to-motor distance, quad X [m]", 0.01, 5.0)
    inertia_kg_m2: tuple[float, float, float] = param_field(
        (0.03, 0.03, 0.05), "principal inertia Ixx, Iyy, Izz, body FRD [kg m^2]"
    )
    max_thrust_per_motor_n: float = param_field(
        _DEFAULT_THRUST_TO_WEIGHT * _DEFAULT_MASS_KG * _DEFAULT_GRAVITY_MPS2 / 4.0,
        "thrust of one motor at u = 1 [N] (default: thrust-to-weight 2)", 0.01, 1000.0,
    )
    yaw_moment_per_thrust_m: float = param_field(
        0.016, "rotor reaction torque per newton of thrust [m]", 0.0, 1.0
    )
    linear_drag_n_per_mps: tuple[float, float, float] = param_field(
        (0.40, 0.40, 0.60), "linear drag on the air-relative body FRD velocity, x y z [N/(m/s)]"
    )
    angular_drag_nm_per_radps: tuple[float, float, float] = param_field(
        (0.01, 0.01, 0.01), "rate damping, body p q r [N m/(rad/s)]"
    )
    gravity_mps2: float = param_field(_DEFAULT_GRAVITY_MPS2, "gravity [m/s^2]", 0.1, 100.0)
    # Parasitic drag -c_i v_i |v_i| on the air-relative body velocity; 0 (the default): none, the
    # model is the linear drag alone. Set in quad_sim's own section it is a plant the MPC does not know.
    quadratic_drag_n_per_mps2: tuple[float, float, float] = param_field(
        (0.0, 0.0, 0.0), "quadratic (parasitic) drag, body FRD x y z [N/(m/s)^2]"
    )

    def __post_init__(self):
        # Normalise vectors to float tuples (YAML and ROS give lists) and check ranges once here.
        for name in _VECTOR_FIELDS:
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 3:
                raise ValueError(f"{name} needs 3 entries (body x, y, z), got {len(value)}")
            object.__setattr__(self, name, value)
        for field in dataclasses.fields(self):
            if field.name not in _VECTOR_FIELDS:
                object.__setattr__(self, field.name, float(getattr(self, field.name)))
        positive = ("mass_kg", "arm_length_m", "max_thrust_per_motor_n", "gravity_mps2")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not math.isfinite(self.yaw_moment_per_thrust_m) or self.yaw_moment_per_thrust_m < 0.0:
            raise ValueError(f"yaw_moment_per_thrust_m must be >= 0, got {self.yaw_moment_per_thrust_m}")
        if not all(math.isfinite(v) and v > 0.0 for v in self.inertia_kg_m2):
            raise ValueError(f"inertia_kg_m2 entries must be > 0, got {self.inertia_kg_m2}")
        for name in ("linear_drag_n_per_mps", "angular_drag_nm_per_radps", "quadratic_drag_n_per_mps2"):
            if not all(math.isfinite(v) and v >= 0.0 for v in getattr(self, name)):
                raise ValueError(f"{name} entries must be >= 0, got {getattr(self, name)}")

    @property
    def weight_n(self) -> float:
        return self.mass_kg * self.gravity_mps2

    @property
    def hover_fraction(self) -> float:
        """u_i that holds hover with all four motors equal: m g / (4 T_max)."""
        return self.weight_n / (4.0 * self.max_thrust_per_motor_n)

    @property
    def thrust_to_weight(self) -> float:
        return 4.0 * self.max_thrust_per_motor_n / self.weight_n

    @classmethod
    def from_mapping(cls, values: Mapping) -> QuadParams:
        """Builds from a dict (YAML, ROS params); missing keys keep defaults, unknown keys raise."""
        known = {f.name for f in dataclasses.fields(cls)}
        for key in values:
            if key not in known:
                raise ValueError(f"unknown QuadParams key {key!r} (known: {', '.join(sorted(known))})")
        return cls(**dict(values))

    @classmethod
    def from_values(cls, values: Mapping) -> QuadParams:
        """From a node's declared values: the vehicle's keys only (a node has others too)."""
        return cls.from_mapping({name: values[name] for name in VEHICLE_PARAM_NAMES if name in values})

    @classmethod
    def from_yaml(cls, path, node_name: str | None = None) -> QuadParams:
        """From a YAML file: a flat mapping of QuadParams keys, or a ROS parameter file
        (`node: ros__parameters: ...`), from which the section of `node_name` (else `/**`) is read
        and only QuadParams keys are taken (a node's other parameters are not vehicle constants)."""
        import yaml

        with open(path, encoding="utf-8") as handle:
            data = yaml.safe_load(handle) or {}
        sections = {k: v for k, v in data.items() if isinstance(v, dict) and "ros__parameters" in v}
        if not sections:
            return cls.from_mapping(data)
        for key in ([node_name, "/" + node_name] if node_name else []) + ["/**"]:
            if key in sections:
                section = sections[key]["ros__parameters"]
                known = {f.name for f in dataclasses.fields(cls)}
                return cls.from_mapping({k: v for k, v in section.items() if k in known})
        raise ValueError(f"{path}: no ros__parameters section for {node_name!r} or '/**'")



VEHICLE_PARAM_NAMES = dataclass_param_names(QuadParams)


def vehicle_params(defaults: QuadParams | None = None) -> list[Param]:
    """The vehicle as ROS parameters, the same list in every node that carries it (so one
    `vehicle` block of a profile reaches the simulator, the MPC's model, the bridge's thrust map
    and the PX4-like vehicle alike); defaults are `defaults`' values (else QuadParams())."""
    return dataclass_params(defaults or QuadParams)
