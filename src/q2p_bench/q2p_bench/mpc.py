"""`make bench`: the t2p-MPC closed loop (MPC core + platform core, no ROS) for each solver on the
X8 pitch disturbance, the X8 climbing turn and a start 5 m off the reference. Prints a table and
writes runs/bench/mpc.json:

  solvers.<name>.solve_ms.{median,p99,max}  steady-state wall time of a control step's work, both
                                            phases of the RTI (each run's first, cold solve is
                                            excluded and reported as cold_start_ms); solve_cpu_ms:
                                            the same in thread CPU time (the machine is shared: wall
                                            time includes waiting for a core)
  solvers.<name>.feedback_ms.{median,p99,max}  state in -> command out (RTI: the feedback phase;
                                            the preparation runs after the command); feedback_cpu_ms
  solvers.<name>.rmse_m                     3-D position RMSE over all scenarios
  solvers.<name>.failures                   solves that fell back (shifted plan or hover)
  slsqp_over_rti_time_ratio                 median SLSQP / median RTI solve time, identical problems
  (and per scenario: RMSE per axis, saturation, divergence; the QP solver comparison; machine load)

SLSQP (the paper's method) takes about a second per step, so it runs on a window of each scenario
(from the RTI's state at the window start); RTI then solves exactly the same sequence of problems
(same states, same references), which is what the time ratio compares.

Usage: python -m q2p_bench.mpc [--duration 20] [--slsqp-steps 12] [--no-qp-compare]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.solvers import make_solver
from q2p_vehicle.params import QuadParams

from q2p_bench.common import BENCH_DIR, make_controller, ms_stats, run_scenario
from q2p_bench.scenarios import x8_scenarios

OUT = BENCH_DIR / "mpc.json"
DIVERGED_M = 20.0  # a position error beyond this is a divergence, not a tracking error
QP_SOLVERS_COMPARED = ("hpipm", "qrqp", "osqp", "piqp", "daqp")


def _replay(params, scenario, states, t0_s, **config):
    """Solves the problems a closed loop saw (state k, reference at t0 + k dt) in order."""
    controller = make_controller(params, **config)
    dt = controller.ocp.dt_s
    times = []
    for k, x in enumerate(states):
        solution = controller.step(x, scenario.reference.horizon(t0_s + k * dt, controller.ocp.N, dt))
        controller.prepare()
        times.append(solution.solve_time_s)
    return np.array(times)


def _summary(results: dict) -> dict:
    """Pools one solver's runs (name -> ClosedLoopResult) into the JSON entry."""
    errors = np.vstack([r.position_error_m for r in results.values()])
    steady = np.concatenate([r.solve_times_s[1:] for r in results.values()])
    entry = {
        "solve_ms": ms_stats(steady),
        "solve_cpu_ms": ms_stats(np.concatenate([r.cpu_times_s[1:] for r in results.values()])),
        "feedback_ms": ms_stats(np.concatenate([r.feedback_times_s[1:] for r in results.values()])),
        "feedback_cpu_ms": ms_stats(np.concatenate([r.feedback_cpu_times_s[1:] for r in results.values()])),
        "cold_start_ms": ms_stats([r.solve_times_s[0] for r in results.values()]),
        "rmse_m": float(np.sqrt(np.mean(np.sum(errors**2, axis=1)))),
        "failures": int(sum(r.failures for r in results.values())),
        "solves": int(sum(len(r.solve_times_s) for r in results.values())),
        "scenarios": {},
    }
    for name, r in results.items():
        err = np.linalg.norm(r.position_error_m, axis=1)
        entry["scenarios"][name] = {
            "duration_s": float(r.times_s[-1] - r.times_s[0]),
            "rmse_m": float(np.sqrt(np.mean(err**2))),
            "rmse_m_per_axis_ned": [float(v) for v in r.rmse_m()],
            "max_error_m": float(err.max()),
            "final_error_m": float(err[-1]),
            "diverged": bool(err.max() > DIVERGED_M or not np.all(np.isfinite(err))),
            "saturated_fraction": r.saturated_fraction,
            "failures": r.failures,
            "solve_ms": ms_stats(r.solve_times_s[1:]),
            "solve_cpu_ms": ms_stats(r.cpu_times_s[1:]),
            "feedback_ms": ms_stats(r.feedback_times_s[1:]),
            "feedback_cpu_ms": ms_stats(r.feedback_cpu_times_s[1:]),
            "iterations_median": float(np.median(r.iterations)),
        }
    return entry


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=20.0, help="closed loop per scenario [s]")
    parser.add_argument("--slsqp-steps", type=int, default=12, help="SLSQP window per scenario [control steps]")
    parser.add_argument("--no-qp-compare", action="store_true", help="skip the QP solver comparison")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    if args.slsqp_steps < 2:
        # Each run's first solve is the cold start, reported apart: one step leaves no timing.
        parser.error(f"--slsqp-steps {args.slsqp_steps}: at least 2 (the first solve of a window is its cold start)")

    params = QuadParams()
    base = MpcConfig()
    load_before = os.getloadavg()
    started = time.perf_counter()
    scenarios = x8_scenarios(args.duration)
    print(f"t2p-MPC bench: N={base.nodes}, T={base.horizon_s} s, {len(scenarios)} scenarios of {args.duration} s, "
          f"load average {load_before[0]:.2f} on {os.cpu_count()} cores", flush=True)

    # Build (and compile, on a cold cache) once before timing anything.
    t_build = time.perf_counter()
    make_solver(base, params)
    build_s = time.perf_counter() - t_build

    solvers = {}
    runs = {}
    for name in ("rti", "ipopt"):
        runs[name] = {s.name: run_scenario(params, s, args.duration, solver=name) for s in scenarios}
        solvers[name] = _summary(runs[name])
        print(f"  {name}: done", flush=True)

    # SLSQP (the paper's method) on a window, then RTI on exactly the same problems.
    window_s = args.slsqp_steps * base.dt_s
    slsqp_runs, rti_same = {}, {}
    replay_rti, replay_fast = [], []
    for s in scenarios:
        k0 = int(round(s.window_start_s / base.dt_s))
        x_start = runs["rti"][s.name].states_ned[k0]
        slsqp_runs[s.name] = run_scenario(params, s, window_s, x0=x_start, t0_s=s.window_start_s, solver="slsqp")
        states = slsqp_runs[s.name].states_ned[:-1]
        replay_rti.append(_replay(params, s, states, s.window_start_s, solver="rti")[1:])
        replay_fast.append(
            _replay(params, s, states, s.window_start_s, solver="slsqp", slsqp_backend="casadi_exact")[1:]
        )
        rti_same[s.name] = run_scenario(params, s, window_s, x0=x_start, t0_s=s.window_start_s, solver="rti")
        print(f"  slsqp {s.name}: done", flush=True)
    solvers["slsqp"] = _summary(slsqp_runs)
    solvers["slsqp"]["window_steps_per_scenario"] = args.slsqp_steps
    solvers["slsqp"]["backend"] = "numpy_fd (the paper: NumPy model, finite-difference gradient)"
    solvers["rti"]["same_window_as_slsqp"] = _summary(rti_same)
    slsqp_steady = np.concatenate([r.solve_times_s[1:] for r in slsqp_runs.values()])
    rti_replay = np.concatenate(replay_rti)
    ratio = float(np.median(slsqp_steady) / np.median(rti_replay))
    ratio_fast = float(np.median(np.concatenate(replay_fast)) / np.median(rti_replay))

    qp_compare = {}
    if not args.no_qp_compare:
        turn = next(s for s in scenarios if s.name == "climbing_turn")
        for qp in QP_SOLVERS_COMPARED:
            r = run_scenario(params, turn, min(args.duration, 5.0), solver="rti", qp_solver=qp)
            qp_compare[qp] = {"solve_ms": ms_stats(r.solve_times_s[1:]), "failures": r.failures,
                              "rmse_m": float(np.sqrt(np.mean(np.sum(r.position_error_m**2, axis=1))))}
            print(f"  qp {qp}: done", flush=True)

    rti, ipopt = solvers["rti"], solvers["ipopt"]
    checks = {
        "rti_median_le_2ms": rti["solve_ms"]["median"] <= 2.0,
        "rti_p99_le_4ms": rti["solve_ms"]["p99"] <= 4.0,
        # The feedback (state in -> command out), and both phases in CPU time (acados SQP-RTI + HPIPM
        # on this machine, same problem: 0.80 ms mean).
        "rti_feedback_median_le_0.5ms": rti["feedback_ms"]["median"] <= 0.5,
        "rti_feedback_p99_le_1ms": rti["feedback_ms"]["p99"] <= 1.0,
        "rti_step_cpu_median_le_0.8ms": rti["solve_cpu_ms"]["median"] <= 0.8,
        "rti_no_failures": rti["failures"] == 0,
        "rti_no_divergence": not any(v["diverged"] for v in rti["scenarios"].values()),
        "slsqp_over_rti_ge_300": ratio >= 300.0,
        "rti_rmse_within_10pct_of_ipopt": rti["rmse_m"] <= 1.1 * ipopt["rmse_m"],
    }
    load_after = os.getloadavg()
    report = {
        "config": {**base.to_dict(), "duration_s": args.duration},
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform(),
                    "load_average_before": list(load_before), "load_average_after": list(load_after)},
        "build_s": build_s,
        "solvers": solvers,
        "slsqp_over_rti_time_ratio": ratio,
        "slsqp_casadi_exact_over_rti_time_ratio": ratio_fast,
        "qp_solvers": qp_compare,
        "checks": checks,
        "wall_s": time.perf_counter() - started,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))

    print()
    print(f"{'solver':<8} {'scenario':<18} {'median':>8} {'p99':>8} {'max':>8} {'rmse_m':>8} "
          f"{'n/e/d rmse_m':>22} {'sat':>6} {'fail':>5}")
    for name, entry in solvers.items():
        for sc, v in entry["scenarios"].items():
            ms = v["solve_ms"]
            axes = "/".join(f"{a:.3f}" for a in v["rmse_m_per_axis_ned"])
            print(f"{name:<8} {sc:<18} {ms['median']:8.2f} {ms['p99']:8.2f} {ms['max']:8.2f} {v['rmse_m']:8.3f} "
                  f"{axes:>22} {v['saturated_fraction']:6.3f} {v['failures']:5d}")
        ms = entry["solve_ms"]
        cpu = entry["solve_cpu_ms"]
        print(f"{name:<8} {'ALL':<18} {ms['median']:8.2f} {ms['p99']:8.2f} {ms['max']:8.2f} {entry['rmse_m']:8.3f} "
              f"{'':>22} {'':>6} {entry['failures']:5d}   (cold start max {entry['cold_start_ms']['max']:.1f} ms)")
        print(f"{name:<8} {'ALL, CPU time':<18} {cpu['median']:8.2f} {cpu['p99']:8.2f} {cpu['max']:8.2f}")
        fb, fb_cpu = entry["feedback_ms"], entry["feedback_cpu_ms"]
        if name == "rti":
            print(f"{name:<8} {'ALL, feedback':<18} {fb['median']:8.2f} {fb['p99']:8.2f} {fb['max']:8.2f}   "
                  f"(CPU {fb_cpu['median']:.2f}/{fb_cpu['p99']:.2f}/{fb_cpu['max']:.2f})")
    same = solvers["rti"]["same_window_as_slsqp"]
    print(f"rti on the SLSQP windows: rmse {same['rmse_m']:.3f} m vs slsqp {solvers['slsqp']['rmse_m']:.3f} m")
    print(f"SLSQP (paper, numpy_fd) / RTI time on identical problems: {ratio:.0f}x; "
          f"SLSQP with CasADi exact gradients / RTI: {ratio_fast:.1f}x")
    if qp_compare:
        print("QP solvers (RTI, climbing turn): " + ", ".join(
            f"{qp} {v['solve_ms']['median']:.2f}/{v['solve_ms']['p99']:.2f} ms fail {v['failures']}"
            for qp, v in qp_compare.items()))
    print("checks: " + ", ".join(f"{k}={'PASS' if v else 'FAIL'}" for k, v in checks.items()))
    print(f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
