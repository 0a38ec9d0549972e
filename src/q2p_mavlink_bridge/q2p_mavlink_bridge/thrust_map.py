"""The MPC's four motor thrust fractions -> PX4's normalized collective thrust (SET_ATTITUDE_TARGET).

No ROS import. The MPC commands u_i in [0, 1], motor i giving u_i * T_max newtons, so the collective
thrust is sum(u_i) * T_max and, normalized by the vehicle's full thrust 4 * T_max, it is
    f = sum(u_i) * T_max / (4 * T_max) = mean(u_i).
PX4 does not take newtons: its multicopter thrust setpoint is normalized, with hover at its own hover
thrust h_px4 (MPC_THR_HOVER, or the hover-thrust estimator's value), and how it maps that to motor
signals depends on THR_MDL_FAC and the real motors. The map anchors both at hover: the MPC model
hovers at f_hover = m g / (4 T_max) (QuadParams.hover_fraction), PX4 at h_px4, and
    linear: t = f * h_px4 / f_hover           (PX4's thrust linear in its setpoint: THR_MDL_FAC set
                                               to the motors, or the PX4-like vehicle)
    sqrt:   t = h_px4 * sqrt(f / f_hover)     (thrust ~ signal^2: THR_MDL_FAC = 0 on real props)
then t is clipped to [thrust_min, thrust_max] (a floor keeps PX4's idle, a ceiling keeps headroom for
its attitude control). A wrong h_px4 shows up as a constant vertical force error that the MPC, which
closes the loop on position, takes out as an offset in its commanded thrust.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.params import ParamConfig, param_field

THRUST_MAP_KINDS = ("linear", "sqrt")


@dataclass(frozen=True)
class ThrustMap:
    model_hover_fraction: float = 0.5
    px4_hover_thrust: float = 0.5
    kind: str = "linear"
    thrust_min: float = 0.05
    thrust_max: float = 0.95

    def __post_init__(self):
        if self.kind not in THRUST_MAP_KINDS:
            raise ValueError(f"thrust map kind {self.kind!r} is not one of {THRUST_MAP_KINDS}")
        if not 0.0 < self.model_hover_fraction < 1.0 or not 0.0 < self.px4_hover_thrust < 1.0:
            raise ValueError("hover fractions must be in (0, 1)")
        if not 0.0 <= self.thrust_min < self.thrust_max <= 1.0:
            raise ValueError("need 0 <= thrust_min < thrust_max <= 1")

    def collective_fraction(self, motor_fractions) -> float:
        """mean(u_i) = sum(u_i) T_max / (4 T_max)."""
        return float(np.mean(np.asarray(motor_fractions, dtype=float)))

    def normalized_thrust(self, motor_fractions) -> float:
        f = max(0.0, self.collective_fraction(motor_fractions))
        ratio = f / self.model_hover_fraction
        t = self.px4_hover_thrust * (ratio if self.kind == "linear" else math.sqrt(ratio))
        return float(np.clip(t, self.thrust_min, self.thrust_max))

    @property
    def hover_thrust(self) -> float:
        return float(np.clip(self.px4_hover_thrust, self.thrust_min, self.thrust_max))


@dataclass(frozen=True)
class ThrustMapConfig(ParamConfig):
    """The map's parameters; its anchor, the model's hover fraction, is the vehicle's (for_vehicle)."""

    thrust_map: str = param_field("linear", "motor fractions -> PX4 thrust: linear or sqrt (thrust_map.py)",
                                  choices=THRUST_MAP_KINDS)
    px4_hover_thrust: float = param_field(0.5, "PX4's normalized hover thrust (MPC_THR_HOVER)", 0.05, 0.95)
    thrust_min: float = param_field(0.05, "lowest normalized thrust sent", 0.0, 1.0)
    thrust_max: float = param_field(0.95, "highest normalized thrust sent", 0.0, 1.0)

    def for_vehicle(self, model_hover_fraction: float) -> ThrustMap:
        return ThrustMap(model_hover_fraction, self.px4_hover_thrust, self.thrust_map, self.thrust_min, self.thrust_max)
