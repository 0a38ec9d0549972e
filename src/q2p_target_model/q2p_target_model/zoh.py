"""Zero-order hold lookup shared by the live aircraft, the predictor and the scenario schedules, so
that all three pick the same command for the same instant (no ROS)."""

from __future__ import annotations

import numpy as np

# A time within this of a breakpoint counts as at or after it: step start times k*dt are computed
# in floating point and must not miss a breakpoint placed exactly on a step.
TIME_EPS_S = 1e-9


def zoh_index(times_s: np.ndarray, t_s) -> np.ndarray | int:
    """Index of the point with the largest time <= t (clamped to 0 before the first point)."""
    i = np.searchsorted(times_s, np.asarray(t_s) + TIME_EPS_S, side="right") - 1
    return np.maximum(i, 0)


def zoh_values(times_s: np.ndarray, values: np.ndarray, t_s) -> np.ndarray:
    """values at t by zero-order hold; the last value is held past the end."""
    return np.asarray(values)[zoh_index(np.asarray(times_s, dtype=float), t_s)]
