"""How fast this machine runs Python right now: a fixed workload timed beside a speed figure.

On a shared (virtual) machine the same code runs at different speeds from one minute to the next:
on a 2-core development machine a fixed pure-Python loop took 321-613 ms in eight
consecutive runs, with no steal time accounted. A real-time factor or an env's steps per second
is only comparable between runs beside the speed the machine had while it was measured: the
benchmarks and the demo print this probe with their figures.

    probe_ms()      # the workload's best time of `repeats` [ms]: lower is a faster machine
"""

from __future__ import annotations

import time

import numpy as np

# Tuned to ~50 ms on the machine above in its fast phase: a loop of Python float arithmetic and
# small-array NumPy calls, the mix the mimicry loop's glue is made of.
_PY_ITERATIONS = 200_000
_NUMPY_CALLS = 6_000


def _workload() -> float:
    x = 0.0
    for i in range(_PY_ITERATIONS):
        x += (i % 7) * 0.5 - x * 1e-6
    a = np.arange(12, dtype=float)
    for _ in range(_NUMPY_CALLS):
        a = np.sin(a) + a * 0.5
    return x + float(a[0])


def probe_ms(repeats: int = 3) -> float:
    """The fixed workload's best wall time of `repeats` runs [ms] (the best: the machine's speed
    at the moment, not whatever else ran during one of the runs)."""
    best = float("inf")
    for _ in range(max(1, int(repeats))):
        started = time.perf_counter()
        _workload()
        best = min(best, time.perf_counter() - started)
    return 1e3 * best
