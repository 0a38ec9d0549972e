"""The simulator's integration step as compiled C: dynamics.state_derivative (the one set of
equations) through the chosen integrator, built with CasADi and called on NumPy buffers. No ROS.

The same step in Python (numeric_dynamics on floats, four times per RK4 step) costs ~60-120 us;
compiled it is ~3 us, and the simulator takes 4-16 of them per 20 ms tick on the critical path of
every lock-step tick. The numbers are the Python step's to the last bit but for
CasADi's reordering of a few sums (<= 1e-15 relative, tests/test_quad_compiled_step.py).

Without a C compiler the same CasADi function runs interpreted (q2p_vehicle.compiled): the same
numbers, about the Python step's speed.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames
from q2p_vehicle import compiled, dynamics

# One step function per vehicle and integrator, built once per process: a QuadSim is rebuilt at
# every reset of an episode, its step is not (building and loading it takes ~50 ms).
_STEPS: dict[tuple[QuadParams, str], StepCall] = {}


def integrator_step_function(params: QuadParams, integrator: str) -> ca.Function:
    """casadi.Function("quad_sim_step", [x (12), u (4), wind_ned (3), h (1)], [x_next (12)]): one
    step of `integrator` over h seconds with u held, in the wind wind_ned (m/s, NED; zeros for
    still air: the wind terms then add exact zeros)."""
    x = ca.SX.sym("x", frames.STATE_SIZE)
    u = ca.SX.sym("u", dynamics.CONTROL_SIZE)
    wind_ned = ca.SX.sym("wind_ned", 3)
    h = ca.SX.sym("h")
    xdot = dynamics.casadi_dynamics(params, with_wind=True)  # SX: called on SX, it is inlined

    def f(x_, u_):
        return xdot(x_, u_, wind_ned)

    x_next = dynamics.INTEGRATORS[integrator](f, x, u, h)
    return ca.Function("quad_sim_step", [x, u, wind_ned, h], [x_next], ["x", "u", "wind_ned", "h"], ["x_next"])


class StepCall:
    """step(x, u, wind_ned, h) -> x_next (a new array), on the compiled function's buffers."""

    def __init__(self, fn: ca.Function):
        self._call = compiled.DirectCall(fn, None, compiled=True)
        self._x, self._u, self._wind, self._h = self._call.inputs
        self._out = self._call.outputs[0]

    @property
    def compiled(self) -> bool:
        return self._call.compiled

    def __call__(self, x, u, wind_ned, h_s: float) -> np.ndarray:
        self._x[:] = x
        self._u[:] = u
        if wind_ned is None:
            self._wind.fill(0.0)
        else:
            self._wind[:] = wind_ned
        self._h[0] = h_s
        self._call()
        return self._out.copy()


def step_for(params: QuadParams, integrator: str) -> StepCall:
    """The (cached) compiled step of a vehicle and integrator."""
    key = (params, integrator)
    step = _STEPS.get(key)
    if step is None:
        step = _STEPS[key] = StepCall(integrator_step_function(params, integrator))
    return step
