"""Beyond the envelope: the closed loop (MPC core + platform core, no ROS) on targets the
quad cannot follow, per solver: max error, altitude error, max tilt, chatter (rescue.CHATTER_*),
saturated fraction, recapture time (error back under 1 m for good after the target is flyable
again), fallbacks, RTI rescues, CPU per step. Writes runs/bench/mpc_edge.json.

Cases: the X8 (JSBSim, 18 m/s, 200 m) with a full left-aileron pulse of 0.7 s (the scenario
aileron_pulse_full) and of 1.0 s; a thrust-to-weight-1.5 quad against a full-aileron pulse of
0.5 s; a 40 m/s velocity reversal in 2 s (references.velocity_reversal). MPC as config/sim.yaml.

Usage: python -m q2p_bench.mpc_edge [--solvers rti ipopt] [--cases ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from q2p_mpc_node.closed_loop import run_closed_loop
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim
from q2p_vehicle.params import QuadParams

from q2p_bench.common import BENCH_DIR, sim_yaml_config
from q2p_bench.scenarios import AIRSPEED_MPS, ALTITUDE_M, engagement_state, fly_x8
from q2p_mpc_node import references

OUT = BENCH_DIR / "mpc_edge.json"
LOST_M = 50.0  # an error beyond this, or a diverged simulation, is a lost platform


def _aileron(fraction: float, duration_s: float, flown_s: float = 22.0):
    from q2p_target_model.x8 import X8

    from q2p_target_model import scenarios

    x8 = X8.load()
    level = x8.trim(AIRSPEED_MPS, ALTITUDE_M)
    x8.set_state_ned(level.state_ned(), level.controls)
    return fly_x8(x8, scenarios.roll_disturbance(level, at_s=5.0, duration_s=duration_s, fraction=fraction), flown_s)


def cases() -> dict:
    """name -> (reference, vehicle, run duration s, time the target is flyable again s)."""
    weak = QuadParams(max_thrust_per_motor_n=1.5 * QuadParams().weight_n / 4.0)
    return {
        "aileron_full_0.7s": (_aileron(1.0, 0.7), QuadParams(), 15.0, 5.7),
        "aileron_full_1.0s": (_aileron(1.0, 1.0), QuadParams(), 20.0, 6.0),
        "twr1.5_aileron_full_0.5s": (_aileron(1.0, 0.5), weak, 15.0, 5.5),
        "reversal_40mps_2s": (references.velocity_reversal(), QuadParams(), 14.0, 5.0),
    }


def measure(solver: str, reference, params, duration_s: float, flyable_s: float) -> dict:
    controller = SafeController(make_solver(sim_yaml_config(solver), params))
    sim = QuadSim(params, x0_ned=engagement_state(reference.at(0.0)))
    try:
        r = run_closed_loop(controller, sim, reference, duration_s)
    except FloatingPointError as exc:
        return {"lost": True, "error": str(exc)}
    err = np.linalg.norm(r.position_error_m, axis=1)
    return {
        "lost": bool(err.max() > LOST_M or not np.all(np.isfinite(err))),
        "max_error_m": float(err.max()),
        "final_error_m": float(err[-1]),
        "max_altitude_error_m": float(np.abs(r.position_error_m[:, 2]).max()),
        "max_tilt_deg": float(np.degrees(r.tilt_rad.max())),
        "chatter_fraction": r.chatter_fraction,
        "saturated_fraction": r.saturated_fraction,
        "recapture_s": r.recapture_time_s(flyable_s),
        "fallbacks": r.failures,
        "rescues": int(getattr(controller.solver, "rescues", 0)),
        "cpu_ms_median": 1e3 * float(np.median(r.cpu_times_s[1:])),
        "cpu_ms_p99": 1e3 * float(np.percentile(r.cpu_times_s[1:], 99)),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--solvers", nargs="+", default=["rti", "ipopt"])
    parser.add_argument("--cases", nargs="+", help="a subset of the case names")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    results: dict = {}
    for name, (reference, params, duration_s, flyable_s) in cases().items():
        if args.cases and name not in args.cases:
            continue
        for solver in args.solvers:
            m = measure(solver, reference, params, duration_s, flyable_s)
            results.setdefault(name, {})[solver] = m
            print(f"{name:<26} {solver:<6} " + ", ".join(
                f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in m.items()), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
