"""Speed figures of the platform core (printed, never asserted): `python -m q2p_bench.quad_sim`."""

from __future__ import annotations

import argparse
import time

import numpy as np
from q2p_quad_sim.sim import QuadSim
from q2p_vehicle.params import QuadParams

from q2p_vehicle import dynamics


def _per_call_us(fn, repeats: int) -> float:
    fn()  # warm-up
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats * 1e6


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__).parse_args(argv)
    params = QuadParams()
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.5, 0.5, 12)
    u = rng.uniform(0.3, 0.7, 4)

    def f(x_, u_):
        return dynamics.numeric_dynamics(x_, u_, params)

    f_sym = dynamics.casadi_dynamics(params)
    figures = {
        "numeric_dynamics [us/call]": _per_call_us(lambda: f(x, u), 20000),
        "casadi quad_dynamics numeric call [us/call]": _per_call_us(lambda: f_sym(x, u), 5000),
        "rk4_step numpy [us/step]": _per_call_us(lambda: dynamics.rk4_step(f, x, u, 0.005), 5000),
        "euler2_step numpy [us/step]": _per_call_us(lambda: dynamics.euler2_step(f, x, u, 0.005), 5000),
    }
    for integrator in ("rk4", "euler2"):
        for lag in (False, True):
            sim = QuadSim(params, integrator=integrator, motor_lag=lag)
            steps = 4000  # 20 s at 5 ms
            start = time.perf_counter()
            for _ in range(steps):
                sim.step(dynamics.hover_command(params), 0.005)
            wall_s = time.perf_counter() - start
            figures[f"QuadSim {integrator} lag={'on' if lag else 'off'}, dt 5 ms [x real time]"] = (
                steps * 0.005 / wall_s
            )
    width = max(len(k) for k in figures)
    for name, value in figures.items():
        print(f"{name:<{width}}  {value:10.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
