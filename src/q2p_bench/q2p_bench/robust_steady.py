"""The MPC's steady error against mismatched plants, with and without estimate_disturbance: the sim
profile's position weight, closed loop at 20 Hz (run_closed_loop), pitch disturbance and climbing
turn, 20 s, steady = RMS of |error| over 15-20 s.

Usage: python -m q2p_bench.robust_steady   (prints the table; writes nothing)
"""

from __future__ import annotations

import argparse

import numpy as np
from q2p_mpc_node.closed_loop import run_closed_loop
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim, plant_params
from q2p_vehicle.params import QuadParams

from q2p_bench.scenarios import x8_scenarios

POSITION_ONLY_WEIGHTS = (10.0,) * 3 + (0.0,) * 9
WIND_NED_MPS = (0.0, 5.0, 0.0)
# name -> plant_params scales (None: the nominal plant in a steady wind)
PLANTS = {
    "nominal": {}, "drag1.5": {"drag_scale": 1.5}, "mass1.2": {"mass_scale": 1.2}, "mass0.8": {"mass_scale": 0.8},
    "thrust-10%": {"thrust_loss_fraction": 0.1}, "wind5": None,
}


def main(argv=None) -> int:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args(argv)
    params = QuadParams()
    scenarios = x8_scenarios(20.0)[:2]  # the pitch disturbance and the climbing turn
    for estimate in (False, True):
        controller = SafeController(make_solver(MpcConfig(state_weights=POSITION_ONLY_WEIGHTS,
                                                          estimate_disturbance=estimate), params))
        for name, scales in PLANTS.items():
            out = []
            for scenario in scenarios:
                controller.reset()
                if scales is None:
                    sim = QuadSim(params, x0_ned=scenario.x0_ned, wind_ned_mps=WIND_NED_MPS)
                else:
                    sim = QuadSim(plant_params(params, **scales), x0_ned=scenario.x0_ned)
                r = run_closed_loop(controller, sim, scenario.reference, 20.0)
                err_m = np.linalg.norm(r.position_error_m, axis=1)
                steady = r.times_s >= 15.0
                out.append(f"{scenario.name[:5]} fail {r.failures} max {err_m.max():.3f} "
                           f"steady {np.sqrt(np.mean(err_m[steady] ** 2)):.4f}")
            print(estimate, name, " | ".join(out), "d=", np.round(controller.disturbance, 3))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
