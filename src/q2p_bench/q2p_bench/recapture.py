"""Recapture from far behind: the closed loop (MPC core + platform core, no ROS) on a target
flying straight and level at 20 m/s, the quad starting 10, 50 and 100 m behind it at the same
altitude, at rest or at the target's velocity; the reference governor's recapture on (MpcConfig
recapture, the default) and off (the plain 3 m leash). Per case: the time to come under 1 m of the
target, the largest overshoot past it along its track, max tilt, saturated share, RTI rescues,
shaped and recapture steps, and the deadline misses of lock-step (a step's work, both phases, against the 20 ms
tick; the first step, the cold start, apart). Writes runs/bench/recapture.json.

The MPC and the vehicle are the sim profile's (q2p_bench.common.profile_config: what its mpc node
solves), one solve per 20 ms tick, the platform integrated in 5 ms RK4 steps as quad_sim does; the
target is the kinematic line (references.straight_line), so its prediction is exact.

Usage: python -m q2p_bench.recapture [--gaps 10 50 100] [--starts rest moving] [--modes off on]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from q2p_mpc_node.closed_loop import run_closed_loop
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim, level_state_from_world_velocity

from q2p_bench.common import BENCH_DIR, CONTROL_PERIOD_S, SIM_DT_S, json_safe, ms_stats, profile_config
from q2p_mpc_node import references
from q2p_msgs_py import frames

OUT = BENCH_DIR / "recapture.json"
SPEED_MPS = 20.0
ALTITUDE_M = 200.0
WITHIN_M = 1.0
GAPS_M = (10.0, 50.0, 100.0)
STARTS = ("rest", "moving")  # the quad's velocity at the start: 0, or the target's
MODES = ("off", "on")  # the governor's recapture (MpcConfig.recapture)
MISSES_LISTED = 20  # the steps of the first misses, to see where they fall
DURATION_S = 60.0  # a cap: the plain leash closes 100 m at a few m/s


def measure(gap_m: float, start: str, recapture: bool, duration_s: float = DURATION_S) -> dict:
    config, params = profile_config(overrides={"recapture": recapture})
    reference = references.straight_line(SPEED_MPS, ALTITUDE_M, duration_s=duration_s + 2.0, dt_s=CONTROL_PERIOD_S)
    v0 = (SPEED_MPS if start == "moving" else 0.0, 0.0, 0.0)
    x0 = level_state_from_world_velocity((-gap_m, 0.0, -ALTITUDE_M), 0.0, v0)
    controller = SafeController(make_solver(config, params))
    sim = QuadSim(params, substeps=int(round(CONTROL_PERIOD_S / SIM_DT_S)), x0_ned=x0)
    r = run_closed_loop(controller, sim, reference, duration_s, control_period_s=CONTROL_PERIOD_S)
    error = r.position_error_m
    distance = np.linalg.norm(error, axis=1)
    inside = np.nonzero(distance < WITHIN_M)[0]
    governor = controller.governor
    return {
        "time_to_1m_s": float(r.times_s[inside[0]] - r.times_s[0]) if inside.size else None,
        "back_for_good_s": r.recapture_time_s(r.times_s[0], WITHIN_M),
        "overshoot_m": max(0.0, float(error[:, 0].max())),  # north: past the target along its track
        "max_altitude_error_m": float(np.abs(error[:, 2]).max()),
        "max_tilt_deg": float(np.degrees(r.tilt_rad.max())),
        "max_speed_mps": float(np.linalg.norm(frames.velocity_world_from_state_ned(r.states_ned), axis=1).max()),
        "saturated_fraction": r.saturated_fraction,
        "fallbacks": r.failures,
        "rescues": int(getattr(controller.solver, "rescues", 0)),
        "shaped_steps": int(governor.shaped_steps),
        "recapture_steps": int(governor.recapture_steps),
        "steps": int(len(r.commands)),
        # The first step is the cold start (rti_cold_iterations), before the run's first tick.
        "deadline_misses": int(np.sum(r.solve_times_s[1:] > CONTROL_PERIOD_S)),
        "deadline_misses_cpu": int(np.sum(r.cpu_times_s[1:] > CONTROL_PERIOD_S)),
        "deadline_miss_steps": np.nonzero(r.solve_times_s > CONTROL_PERIOD_S)[0][:MISSES_LISTED].tolist(),
        "first_step_ms": 1e3 * float(r.solve_times_s[0]),
        "step_ms": ms_stats(r.solve_times_s),
        "feedback_ms": ms_stats(r.feedback_times_s),
        "cpu_ms": ms_stats(r.cpu_times_s),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--gaps", nargs="+", type=float, default=list(GAPS_M), help="start distances behind [m]")
    parser.add_argument("--starts", nargs="+", choices=STARTS, default=list(STARTS),
                        help="rest: the quad at rest; moving: at the target's velocity")
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES),
                        help="off: the plain leash (recapture false); on: the recapture")
    parser.add_argument("--duration", type=float, default=DURATION_S, help="cap of each run [s]")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    results: dict = {"target_speed_mps": SPEED_MPS, "control_period_s": CONTROL_PERIOD_S, "cases": {}}
    for gap_m in args.gaps:
        for start in args.starts:
            name = f"{gap_m:g}m_{start}"
            for mode in args.modes:
                m = measure(gap_m, start, mode == "on", args.duration)
                results["cases"].setdefault(name, {})[f"recapture_{mode}"] = m
                shown = {k: v for k, v in m.items() if not k.endswith("_ms") and k != "deadline_miss_steps"}
                print(f"{name:<14} recapture {mode:<3} " + ", ".join(
                    f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in shown.items()), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(json_safe(results), indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
