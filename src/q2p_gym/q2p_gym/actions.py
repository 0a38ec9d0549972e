"""Actions: the normalised Box(-1, 1) of a policy to the X8 command windows the target holds (no ROS).

An action is [aileron, elevator, throttle, rudder] in [-1, 1] (values outside are clipped),
mapped linearly onto the contract's ranges (q2p_msgs_py.contract: aileron, elevator, rudder
[-1, 1] as they are; throttle [0, 1] = (a + 1) / 2). With action_horizon H the action is (H, 4):
the paper's control trajectory, point i applying from i * T / H after the step's start (T the
prediction horizon), the last one held past T. A single action (H = 1) is held over the horizon.

The action is held for the action period (a whole number of lock-step ticks). At each tick of the
period the policy command is the action's window seen from that tick (offsets >= 0, the point in
force at the tick first): what the scenario player would publish for the same schedule.
"""

from __future__ import annotations

import numpy as np

from q2p_msgs_py import contract

LOWER = np.asarray(contract.X8_CONTROL_LOWER, dtype=float)
UPPER = np.asarray(contract.X8_CONTROL_UPPER, dtype=float)
N_CONTROLS = len(contract.X8_CONTROL_JOINTS)


def to_controls(action) -> np.ndarray:
    """(..., 4) normalised actions -> X8 controls in the contract's bounds (clipped first)."""
    a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    return LOWER + (a + 1.0) * 0.5 * (UPPER - LOWER)


def from_controls(controls) -> np.ndarray:
    """The inverse of to_controls (for baselines written in controls, e.g. the trim)."""
    u = np.asarray(controls, dtype=float)
    return 2.0 * (u - LOWER) / (UPPER - LOWER) - 1.0


def action_offsets_s(horizon_s: float, action_horizon: int) -> np.ndarray:
    """Offsets from the step's start of the H points of an action: i * T / H."""
    return np.arange(int(action_horizon)) * (float(horizon_s) / int(action_horizon))


def window_at(controls: np.ndarray, offsets_s: np.ndarray, elapsed_s: float, horizon_s: float):
    """(offsets_s, values) of the command at elapsed_s after the step's start: the point in force
    then at offset 0, the later points at their remaining offsets, closed by the last value at the
    horizon (a zero-order hold: the same schedule, seen from a later tick)."""
    controls = np.atleast_2d(np.asarray(controls, dtype=float))
    remaining = np.asarray(offsets_s, dtype=float) - float(elapsed_s)
    current = int(np.searchsorted(remaining, 1e-12, side="right")) - 1  # the last point at or before now
    current = max(current, 0)
    later = np.arange(current + 1, len(remaining))
    times = np.concatenate([[0.0], remaining[later]])
    values = np.vstack([controls[current], controls[later]]) if len(later) else controls[current:current + 1]
    if times[-1] < horizon_s:
        times = np.append(times, horizon_s)
        values = np.vstack([values, values[-1]])
    return times, values
