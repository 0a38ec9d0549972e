"""States and references the MPC tests share (NED/FRD, the 12-state layout of q2p_msgs_py.frames)."""

from __future__ import annotations

import numpy as np
from q2p_quad_sim.sim import level_state_from_world_velocity

from q2p_msgs_py import frames


def hover_state(altitude_m: float = 10.0) -> np.ndarray:
    """At rest, level, facing north, altitude_m above the origin."""
    return level_state_from_world_velocity((0.0, 0.0, -altitude_m), 0.0, (0.0, 0.0, 0.0))


def climb_reference(ocp, x0, climb_mps: float = 1.0) -> np.ndarray:
    """A reference (N+1 states of the OCP's grid) climbing away from x0 at climb_mps: it asks for
    more than hover thrust at once."""
    ref = np.tile(np.asarray(x0, dtype=float), (ocp.N + 1, 1))
    ref[:, frames.DOWN] -= climb_mps * ocp.dt_s * np.arange(ocp.N + 1)
    return ref
