"""Seeded turbulence for the simulator: a Dryden-form gust velocity added to the mean wind. No ROS.

Each world NED axis gets the Dryden longitudinal spectrum (MIL-F-8785C), whose shaping filter is
first order: H(s) = sigma sqrt(2 L / (pi V)) / (1 + (L / V) s), frozen turbulence carried past the
vehicle at its airspeed V. Its output is the Gauss-Markov process with time constant tau = L / V and
stationary standard deviation sigma, sampled here exactly (no discretisation error at any step):
    g_{k+1} = phi g_k + sigma sqrt(1 - phi^2) n_k,   phi = exp(-h / tau),   n_k ~ N(0, 1).
Isotropic (the same sigma and L on every axis: the specification's form above 2000 ft); the
lateral and vertical second-order Dryden filters are not modelled. V is floored at MIN_AIRSPEED_MPS
so a hovering quad still sees turbulence that changes.
"""

from __future__ import annotations

import math

import numpy as np

MIN_AIRSPEED_MPS = 1.0


class DrydenGusts:
    """gust_ned(h, airspeed) advances the gust by h seconds and returns it (3,) [m/s]."""

    def __init__(self, std_mps: float, length_m: float, seed: int = 0):
        if not (math.isfinite(std_mps) and std_mps >= 0.0):
            raise ValueError(f"gust_std_mps must be finite and >= 0, got {std_mps}")
        if not (math.isfinite(length_m) and length_m > 0.0):
            raise ValueError(f"gust_length_m must be finite and > 0, got {length_m}")
        self.std_mps = float(std_mps)
        self.length_m = float(length_m)
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        # Start in the stationary distribution: no warm-up transient in a short run.
        self._g = self.std_mps * self._rng.standard_normal(3)

    @property
    def value_ned(self) -> np.ndarray:
        return self._g.copy()

    def step(self, h_s: float, airspeed_mps: float) -> np.ndarray:
        tau_s = self.length_m / max(float(airspeed_mps), MIN_AIRSPEED_MPS)
        phi = math.exp(-h_s / tau_s)
        self._g = phi * self._g + self.std_mps * math.sqrt(1.0 - phi * phi) * self._rng.standard_normal(3)
        return self._g.copy()
