"""One JSBSim instance of the X8, addressed in SI units and the local NED frame (no ROS).

The aircraft files ship in this package (jsbsim_root/aircraft/x8/x8.xml) and load through
importlib.resources. The full dynamic state of the model is the rigid body (position, attitude,
velocities, rates) plus the actuator outputs and the commands; `FullState` carries all of it, so one
instance can be set exactly to the state of another (that is how the predictor works).
"""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass, field

import jsbsim
import numpy as np

from q2p_msgs_py import contract, frames

from .geodesy import GeodeticOrigin, LocalNed

# JSBSim prints a banner for every instance unless the shared debug level is 0 before creation.
jsbsim.FGJSBBase().debug_lvl = 0

FT_PER_M = 1.0 / 0.3048
M_PER_FT = 0.3048
SURFACE_LIMIT_RAD = np.radians(30.0)  # +-1 normalized <-> +-30 deg of equivalent elevator/aileron
N_CONTROLS = 4  # [ail, elev, tla, rud]
# The normalized ranges are the policy command's (the topic contract), as arrays for the model.
CONTROL_LOWER = np.array(contract.X8_CONTROL_LOWER)
CONTROL_UPPER = np.array(contract.X8_CONTROL_UPPER)

_CMD_PROPS = ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/throttle-cmd-norm", "fcs/rudder-cmd-norm")
# Actuator outputs in the order of the controls: aileron rad, elevator rad, throttle 0..1, rudder rad.
_POS_PROPS = ("fcs/x8/aileron-pos-rad", "fcs/x8/elevator-pos-rad", "fcs/x8/throttle-pos-norm", "fcs/x8/rudder-pos-rad")
_ACCEL_PROPS = (
    "accelerations/udot-ft_sec2",
    "accelerations/vdot-ft_sec2",
    "accelerations/wdot-ft_sec2",
    "accelerations/pdot-rad_sec2",
    "accelerations/qdot-rad_sec2",
    "accelerations/rdot-rad_sec2",
)


def jsbsim_root() -> importlib.resources.abc.Traversable:
    return importlib.resources.files("q2p_target_model") / "jsbsim_root"


def actuator_steady_state(controls) -> np.ndarray:
    """The actuator outputs that hold still under constant `controls` (clipped, in model units)."""
    c = np.clip(np.asarray(controls, dtype=float), CONTROL_LOWER, CONTROL_UPPER)
    return np.array([c[0] * SURFACE_LIMIT_RAD, c[1] * SURFACE_LIMIT_RAD, c[2], c[3] * SURFACE_LIMIT_RAD])


@dataclass
class FullState:
    """Everything that determines the X8's future: 12-state NED/FRD, actuator outputs, commands."""

    x_ned: np.ndarray
    actuators: np.ndarray  # [ail_rad, elev_rad, throttle, rud_rad]
    controls: np.ndarray = field(default_factory=lambda: np.zeros(N_CONTROLS))

    def copy(self) -> FullState:
        return FullState(self.x_ned.copy(), self.actuators.copy(), self.controls.copy())


class X8Fdm:
    """A loaded JSBSim X8 with fast property access."""

    def __init__(self, dt_s: float = 1.0 / 120.0, origin: GeodeticOrigin | None = None, actuator=None):
        self.dt_s = float(dt_s)
        self.frame = LocalNed(origin or GeodeticOrigin())
        with importlib.resources.as_file(jsbsim_root()) as root:
            self.fdm = jsbsim.FGFDMExec(str(root))
            self.fdm.set_debug_level(0)
            if not self.fdm.load_model("x8"):
                raise RuntimeError(f"JSBSim could not load the X8 from {root}")
        self.fdm.set_dt(self.dt_s)
        manager = self.fdm.get_property_manager()
        self._node = lambda path: manager.get_node(path, False)
        self._cmd = [self._node(p) for p in _CMD_PROPS]
        self._pos = [self._node(p) for p in _POS_PROPS]
        self._accel = [self._node(p) for p in _ACCEL_PROPS]
        get = self._node
        self._lat, self._lon, self._h = get("position/lat-geod-rad"), get("position/long-gc-rad"), get("position/h-sl-ft")
        self._uvw = [get("velocities/u-fps"), get("velocities/v-fps"), get("velocities/w-fps")]
        self._pqr = [get("velocities/p-rad_sec"), get("velocities/q-rad_sec"), get("velocities/r-rad_sec")]
        self._propagate = self.fdm.get_propagate()
        for name, value in (actuator or {}).items():
            self.set_property(f"fcs/x8/{name}", value)
        self.set_full_state(FullState(np.array([0, 0, -200.0, 18, 0, 0, 0, 0, 0, 0, 0, 0]), np.zeros(4)))

    # --- properties -------------------------------------------------------------------------
    def get_property(self, path: str) -> float:
        return float(self.fdm[path])

    def set_property(self, path: str, value: float) -> None:
        self.fdm[path] = float(value)

    # --- state ------------------------------------------------------------------------------
    def x_ned(self) -> np.ndarray:
        lat, lon, h_m = self._lat.get_double_value(), self._lon.get_double_value(), self._h.get_double_value() * M_PER_FT
        x = np.empty(frames.STATE_SIZE)
        x[0:3] = self.frame.ned_from_geodetic(lat, lon, h_m)
        x[3:6] = [n.get_double_value() * M_PER_FT for n in self._uvw]
        # Euler angles relative to the origin's NED (JSBSim's are relative to the NED under the aircraft).
        r_ned0_from_body = self.frame.r_ned0_from_ecef @ np.asarray(self._propagate.get_Tec2b()).T
        x[6], x[7], x[8] = frames.rotation_to_euler(r_ned0_from_body)
        x[9:12] = [n.get_double_value() for n in self._pqr]
        return x

    def actuators(self) -> np.ndarray:
        return np.array([n.get_double_value() for n in self._pos])

    def controls(self) -> np.ndarray:
        return np.array([n.get_double_value() for n in self._cmd])

    def full_state(self) -> FullState:
        return FullState(self.x_ned(), self.actuators(), self.controls())

    def set_controls(self, controls) -> None:
        for node, value in zip(self._cmd, controls, strict=True):
            node.set_double_value(float(value))

    def set_full_state(self, state: FullState) -> None:
        """Puts the aircraft exactly into `state` and evaluates its derivatives there (JSBSim's reset
        and run_ic, which do not advance time: the actuators hold their outputs since dt is 0)."""
        x = np.asarray(state.x_ned, dtype=float)
        lat, lon, h_m = self.frame.geodetic_from_ned(x[0:3])
        r_local_from_body = self.frame.r_ned0_from_local(lat, lon).T @ frames.euler_to_rotation(x[6], x[7], x[8])
        roll, pitch, yaw = frames.rotation_to_euler(r_local_from_body)
        f = self.fdm
        f["ic/lat-geod-rad"], f["ic/long-gc-rad"], f["ic/h-sl-ft"] = lat, lon, h_m * FT_PER_M
        # Attitude before body velocities: JSBSim's IC keeps the NED velocity when attitude changes.
        f["ic/phi-rad"], f["ic/theta-rad"], f["ic/psi-true-rad"] = roll, pitch, yaw
        f["ic/u-fps"], f["ic/v-fps"], f["ic/w-fps"] = (float(v) * FT_PER_M for v in x[3:6])
        f["ic/p-rad_sec"], f["ic/q-rad_sec"], f["ic/r-rad_sec"] = (float(v) for v in x[9:12])
        for node, value in zip(self._pos, state.actuators, strict=True):
            node.set_double_value(float(value))
        # A full reset (models re-initialized, then run_ic) rather than run_ic alone: run_ic keeps the
        # integrators' derivative history of the previous run, so a reused instance would not be
        # deterministic. The reset zeroes the commands, not the actuator outputs.
        f.reset_to_initial_conditions(0)
        self.set_controls(state.controls)
        if not f.run_ic():
            raise RuntimeError("JSBSim run_ic failed")

    def accelerations(self) -> np.ndarray:
        """[udot, vdot, wdot] m/s^2 (body axes) and [pdot, qdot, rdot] rad/s^2 at the current state."""
        a = np.array([n.get_double_value() for n in self._accel])
        a[:3] *= M_PER_FT
        return a

    def run(self, n_steps: int = 1) -> None:
        run = self.fdm.run
        for _ in range(int(n_steps)):
            if not run():
                raise RuntimeError("JSBSim run() failed")
