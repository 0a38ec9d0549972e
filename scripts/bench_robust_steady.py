"""The steady-error table of src/q2p_mpc_node/README.md ("Robustness"): the sim profile's position
weight, closed loop at 20 Hz (run_closed_loop), pitch disturbance and climbing turn, 20 s, steady =
RMS of |error| over 15-20 s, with and without estimate_disturbance.

Usage: .venv/bin/python scripts/bench_robust_steady.py
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_mpc_scenarios import x8_scenarios
from q2p_mpc_node.closed_loop import run_closed_loop
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.params import QuadParams
from q2p_quad_sim.sim import QuadSim, plant_params

W = (10.0,) * 3 + (0.0,) * 9
p = QuadParams()
scs = x8_scenarios(20.0)
cases = {"nominal": dict(), "drag1.5": dict(drag_scale=1.5), "mass1.2": dict(mass_scale=1.2), "mass0.8": dict(mass_scale=0.8), "thrust-10%": dict(thrust_loss_fraction=0.1), "wind5": "wind"}
for est in [False, True]:
  ctrl = SafeController(make_solver(MpcConfig(state_weights=W, estimate_disturbance=est), p))
  for name, c in cases.items():
    out=[]
    for sc in scs[:2]:
      ctrl.reset()
      if c == "wind":
        sim = QuadSim(p, x0_ned=sc.x0_ned, wind_ned_mps=(0, 5.0, 0))
      else:
        sim = QuadSim(plant_params(p, **c), x0_ned=sc.x0_ned)
      r = run_closed_loop(ctrl, sim, sc.reference, 20.0)
      e = np.linalg.norm(r.position_error_m, axis=1)
      m = r.times_s >= 15
      out.append(f"{sc.name[:5]} fail {r.failures} max {e.max():.3f} steady {np.sqrt(np.mean(e[m] ** 2)):.4f}")
    print(est, name, " | ".join(out), "d=", np.round(ctrl.disturbance, 3))
