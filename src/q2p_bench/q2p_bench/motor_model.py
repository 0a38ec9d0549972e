"""The MPC's motor model (motor_time_constant_s) against the sim's thrust lag.

The sim profile's MPC (config/sim.yaml, its estimator on) at its 50 Hz against QuadSim with the
paper's thrust lag of 0, 33 and 50 ms, on the three references of q2p_bench.robust, with the motor
model off and on (tau = the plant's lag; on at lag 0: tau 33 ms against a lag-free plant, what a
default of 33 ms would cost there). Per run: steady error (RMS of |error| over 15-20 s), max
error, failed solves, RTI rescues, solve time (median and p99 of both phases, lock-step), and the
motor estimate against the sim's true lagged thrust (max |y_est - y_true| over the run). Max
error from 5 s on as well: from the 5 m offset the max error is the start's.

Usage: python -m q2p_bench.motor_model [--duration 20] [--jobs 2] [--out runs/bench/motor.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from q2p_bench.common import BENCH_DIR, CONTROL_PERIOD_S, STEADY_FROM_S, build_sim, profile_config

OUT = BENCH_DIR / "motor.json"
REFERENCES = ("pitch_disturbance", "climbing_turn", "offset_5m")
LAGS_S = (0.0, 1.0 / 30.0, 0.050)
DEFAULT_TAU_S = 1.0 / 30.0  # the model's tau against the lag-free plant


def fly(reference_name: str, lag_s: float, tau_s: float, duration_s: float, **overrides) -> dict:
    """One closed loop (q2p_bench.robust's plant and loop), the motor estimate checked each step."""
    from q2p_mpc_node.guard import SafeController
    from q2p_mpc_node.solvers import make_solver

    from q2p_bench.scenarios import x8_scenarios

    config, vehicle = profile_config()
    config = dataclasses.replace(config, motor_time_constant_s=tau_s, **overrides)
    scenario = {s.name: s for s in x8_scenarios(duration_s)}[reference_name]
    controller = SafeController(make_solver(config, vehicle))
    cell = {"lag_s": lag_s, "motor_model": "thrust"} if lag_s > 0.0 else {}
    sim = build_sim(vehicle, cell, scenario.x0_ned)
    steps = int(round(duration_s / CONTROL_PERIOD_S))
    times = CONTROL_PERIOD_S * np.arange(steps + 1)
    states, solve_s, feedback_s, fallbacks, motor_err = [sim.state], [], [], 0, 0.0
    for k in range(steps):
        horizon = scenario.reference.horizon(times[k], config.nodes, config.dt_s)
        horizon = controller.governor.shaped(states[-1], horizon, int(round(times[k] * 1e9)))
        solution = controller.step(states[-1], horizon, times[k])
        if controller.motors is not None:  # the estimate x0 had against what the motors produce
            motor_err = max(motor_err, float(np.max(np.abs(controller.solver.motor_state - sim.motor_output))))
        controller.prepare()
        solve_s.append(solution.solve_time_s)
        feedback_s.append(solution.feedback_time_s)
        fallbacks += bool(solution.fallback)
        states.append(sim.step(solution.u_plan[0], CONTROL_PERIOD_S))
    states = np.array(states)
    err = np.linalg.norm(states[:, :3] - scenario.reference.at(times)[:, :3], axis=1)
    steady = err[times >= min(STEADY_FROM_S, duration_s - 5.0)]  # a shorter run: its last 5 s
    return {
        "reference": reference_name, "lag_s": lag_s, "tau_s": tau_s,
        "steady_error_m": float(np.sqrt(np.mean(steady**2))), "max_error_m": float(np.max(err)),
        # From 5 s on: the offset start's recapture is over (its max error is the start's 5 m).
        "max_error_after_5s_m": float(np.max(err[times >= 5.0])),
        "failed_solves": int(fallbacks), "rescues": int(getattr(controller.solver, "rescues", 0)),
        "solve_median_ms": 1e3 * float(np.median(solve_s)), "solve_p99_ms": 1e3 * float(np.percentile(solve_s, 99)),
        "feedback_median_ms": 1e3 * float(np.median(feedback_s)),
        "motor_estimate_max_error": motor_err if controller.motors is not None else None,
        "diverged": bool(not np.all(np.isfinite(err)) or err.max() > 20.0),
    }


def run_reference(args) -> list[dict]:
    reference_name, duration_s = args
    rows = []
    for lag_s in LAGS_S:
        for tau_s in (0.0, lag_s if lag_s > 0.0 else DEFAULT_TAU_S):
            rows.append(fly(reference_name, lag_s, tau_s, duration_s))
            r = rows[-1]
            print(f"  {reference_name:18s} lag {1e3 * lag_s:4.0f} ms tau {1e3 * tau_s:4.0f} ms: steady "
                  f"{100 * r['steady_error_m']:.2f} cm, max {r['max_error_m']:.3f} m, failed {r['failed_solves']}, "
                  f"rescues {r['rescues']}, solve {r['solve_median_ms']:.2f}/{r['solve_p99_ms']:.2f} ms, "
                  f"motor est err {r['motor_estimate_max_error']}", flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--references", default=",".join(REFERENCES))
    parser.add_argument("--out", default=str(OUT))
    args = parser.parse_args(argv)
    refs = [r.strip() for r in args.references.split(",")]
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = [r for rs in pool.map(run_reference, [(ref, args.duration) for ref in refs]) for r in rs]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=1))
    print("| reference | lag [ms] | model tau [ms] | steady [cm] | max [m] | max from 5 s [m] | failed | rescues "
          "| solve median / p99 [ms] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['reference']} | {1e3 * r['lag_s']:.0f} | {1e3 * r['tau_s']:.0f} | {100 * r['steady_error_m']:.2f} | "
              f"{r['max_error_m']:.3f} | {r['max_error_after_5s_m']:.3f} | {r['failed_solves']} | {r['rescues']} | "
              f"{r['solve_median_ms']:.2f} / {r['solve_p99_ms']:.2f} |")
    return 1 if any(r["diverged"] for r in rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
