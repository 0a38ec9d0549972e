"""One JSBSim instance of the X8, addressed in SI units and the local NED frame (no ROS).

The aircraft files ship in this package (jsbsim_root/aircraft/x8/x8.xml) and load through
importlib.resources. The full dynamic state of the model is the rigid body (position, attitude,
velocities, rates) plus the actuator outputs and the commands; `FullState` carries all of it, so one
instance can be set exactly to the state of another (that is how the predictor works).
"""

from __future__ import annotations

import ctypes
import importlib.resources
from dataclasses import dataclass, field

import jsbsim
import numpy as np

import q2p_native as native
from q2p_msgs_py import contract, frames

from . import native_helpers
from .geodesy import WGS84_A_M, WGS84_E2, GeodeticOrigin, LocalNed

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


# The properties -> 12-state conversion in C (csrc/q2p_jsbsim_state.c, built at setup), its only
# implementation: it runs for every JSBSim step the predictor records (~30 a tick).
_C = native.load(native_helpers.JSBSIM_STATE)
_C.q2p_x_ned_from_raw.argtypes = [ctypes.c_int, native.F64_POINTER, native.F64_POINTER, native.F64_POINTER]
_C.q2p_x_ned_from_raw.restype = None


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
        self.fdm = self._load_model()
        self.fdm.set_dt(self.dt_s)
        manager = self.fdm.get_property_manager()
        self._node = lambda path: manager.get_node(path, False)
        self._cmd = [self._node(p) for p in self._cmd_props()]
        self._pos = [self._node(p) for p in self._pos_props()]
        self._accel = [self._node(p) for p in _ACCEL_PROPS]
        get = self._node
        self._lat, self._lon, self._h = get("position/lat-geod-rad"), get("position/long-gc-rad"), get("position/h-sl-ft")
        self._uvw = [get("velocities/u-fps"), get("velocities/v-fps"), get("velocities/w-fps")]
        self._pqr = [get("velocities/p-rad_sec"), get("velocities/q-rad_sec"), get("velocities/r-rad_sec")]
        # JSBSim's Euler angles, relative to the local NED (tangent to the ellipsoid at the geodetic
        # latitude) under the aircraft.
        self._euler = [get("attitude/phi-rad"), get("attitude/theta-rad"), get("attitude/psi-rad")]
        self._raw_nodes = (self._lat, self._lon, self._h, *self._euler, *self._uvw, *self._pqr)
        # Bound once: the predictor calls these per JSBSim step (~28 a lock-step tick).
        self._raw_getters = tuple(n.get_double_value for n in self._raw_nodes)
        self._run_once = self.fdm.run
        # The origin's frame as the C helper takes it (csrc/q2p_jsbsim_state.c), with the constants it
        # uses, and one step's buffers: bound once, since x_ned() runs for every recorded step (~26 a
        # tick) and a fresh array's pointer costs more than the conversion.
        frame = self.frame
        self._frame_c = np.concatenate([frame.r_ned0_from_ecef.ravel(), frame.p0_ecef_m, [WGS84_A_M, WGS84_E2, M_PER_FT]])
        self._raw_one, self._x_one = np.empty(len(self._raw_nodes)), np.empty(frames.STATE_SIZE)
        self._frame_ptr, self._raw_one_ptr, self._x_one_ptr = (
            native.pointer(a) for a in (self._frame_c, self._raw_one, self._x_one))
        for name, value in (actuator or {}).items():
            self.set_property(f"fcs/x8/{name}", value)
        self.set_full_state(FullState(np.array([0, 0, -200.0, 18, 0, 0, 0, 0, 0, 0, 0, 0]), np.zeros(len(self._pos))))

    # --- what a subclass (another aircraft: q2p_target_model.aircraft) changes ---------------
    def _load_model(self):
        with importlib.resources.as_file(jsbsim_root()) as root:
            fdm = jsbsim.FGFDMExec(str(root))
            fdm.set_debug_level(0)
            if not fdm.load_model("x8"):
                raise RuntimeError(f"JSBSim could not load the X8 from {root}")
        return fdm

    def _cmd_props(self) -> tuple[str, ...]:
        return _CMD_PROPS

    def _pos_props(self) -> tuple[str, ...]:
        return _POS_PROPS

    # --- properties -------------------------------------------------------------------------
    def get_property(self, path: str) -> float:
        return float(self.fdm[path])

    def set_property(self, path: str, value: float) -> None:
        self.fdm[path] = float(value)

    # --- state ------------------------------------------------------------------------------
    def x_ned(self) -> np.ndarray:
        """The 12-state in the origin's NED, from JSBSim's geodetic position, Euler angles (local
        NED) and body velocities and rates."""
        return self.x_ned_from_raw(self.raw_state())

    def raw_state(self) -> tuple[float, ...]:
        """The properties x_ned is computed from, as read (lat, lon [rad], h [ft], phi, theta, psi
        [rad], u, v, w [ft/s], p, q, r [rad/s]): a tenth of x_ned's cost, for a caller that may
        not need the state of every step (the reference predictor)."""
        return tuple([get() for get in self._raw_getters])

    def x_ned_from_raw(self, raw: tuple[float, ...]) -> np.ndarray:
        """x_ned() of the properties raw_state() read."""
        self._raw_one[:] = raw
        _C.q2p_x_ned_from_raw(1, self._raw_one_ptr, self._frame_ptr, self._x_one_ptr)
        return self._x_one.copy()

    def x_ned_from_raws(self, raws: list[tuple[float, ...]]) -> np.ndarray:
        """x_ned_from_raw of each of raws, (n, 12)."""
        if len(raws) == 1:  # the predictor's usual call: through the bound buffers
            return self.x_ned_from_raw(raws[0])[None, :]
        values = np.array(raws, dtype=float).reshape(len(raws), len(self._raw_nodes))
        out = np.empty((len(raws), frames.STATE_SIZE))
        _C.q2p_x_ned_from_raw(len(raws), native.argument(values), self._frame_ptr, native.argument(out))
        return out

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
        lat, lon, h_m = self.frame.geodetic_from_ned(x[frames.POS])
        r_local_from_body = self.frame.r_ned0_from_local(lat, lon).T @ frames.euler_to_rotation(x[frames.ROLL], x[frames.PITCH], x[frames.YAW])
        roll, pitch, yaw = frames.rotation_to_euler(r_local_from_body)
        f = self.fdm
        f["ic/lat-geod-rad"], f["ic/long-gc-rad"], f["ic/h-sl-ft"] = lat, lon, h_m * FT_PER_M
        # Attitude before body velocities: JSBSim's IC keeps the NED velocity when attitude changes.
        f["ic/phi-rad"], f["ic/theta-rad"], f["ic/psi-true-rad"] = roll, pitch, yaw
        f["ic/u-fps"], f["ic/v-fps"], f["ic/w-fps"] = (float(v) * FT_PER_M for v in x[frames.VEL_BODY])
        f["ic/p-rad_sec"], f["ic/q-rad_sec"], f["ic/r-rad_sec"] = (float(v) for v in x[frames.RATES_BODY])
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
        run = self._run_once
        for _ in range(int(n_steps)):
            if not run():
                raise RuntimeError("JSBSim run() failed")

    def step(self) -> None:
        """run(1) without its loop (the predictor's per-step call)."""
        if not self._run_once():
            raise RuntimeError("JSBSim run() failed")
