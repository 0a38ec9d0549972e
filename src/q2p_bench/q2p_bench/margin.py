"""The mimicry margin's warning time and false alarms over a set of runs, ROS-free: the
in-process loop (q2p_bringup.mimicry_loop, the graph's cores in lock-step) on aileron_pulse_full,
roll_disturbance, pitch_disturbance and real_flight (60 s), and the closed loop (MPC core +
platform core) on q2p_bench.mpc_edge's 40 m/s velocity reversal, which is no X8 flight. Per run: max
error, the margin's minimum, alarms (margin <= 0 episodes), false alarms (no error > 1 m within
3 s after), the warning time (report.margin_warning). Writes runs/bench/margin.json.

Usage: python -m q2p_bench.margin [--runs NAME ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from q2p_bringup.report import json_safe

from q2p_bench.common import BENCH_DIR

OUT = BENCH_DIR / "margin.json"
LOOP_RUNS = {"aileron_pulse_full": None, "roll_disturbance": None, "pitch_disturbance": None, "real_flight": 60.0}
KEYS = ("max_position_error_m", "margin_min", "margin_alarms", "margin_false_alarms", "margin_warning_time_s",
        "margin_warning_times_s", "margin_missed", "margin_alarm_intervals_s", "error_excursions_s", "mpc_rescues")


def loop_run(scenario: str, duration_s: float | None) -> dict:
    from q2p_bringup import mimicry_loop as ml

    loop = ml.MimicryLoop.from_config("sim", scenario)
    run = loop.run(duration_s or ml.scenario_duration_s("sim", scenario))
    report = run.report(scenario=scenario)
    return {k: report.get(k) for k in KEYS}


def reversal_run() -> dict:
    """q2p_bench.mpc_edge's velocity reversal, each solve's margin from the same core as the node's."""
    from q2p_mpc_node.guard import SafeController
    from q2p_mpc_node.margin import MarginMonitor
    from q2p_mpc_node.solvers import make_solver
    from q2p_quad_sim.sim import QuadSim

    from q2p_bench.common import sim_yaml_config
    from q2p_bench.mpc_edge import cases
    from q2p_bench.scenarios import engagement_state
    from q2p_bringup import metrics

    reference, params, duration_s, _flyable = cases()["reversal_40mps_2s"]
    config = sim_yaml_config("rti")
    controller = SafeController(make_solver(config, params))
    monitor = MarginMonitor(params, config)
    sim = QuadSim(params, x0_ned=engagement_state(reference.at(0.0)))
    steps = int(round(duration_s / config.dt_s))
    times = config.dt_s * np.arange(steps + 1)
    states, margins = [sim.state], []
    for k in range(steps):
        horizon = reference.horizon(times[k], config.nodes, config.dt_s)
        solution = controller.step(states[-1], horizon)
        margins.append(monitor.evaluate(horizon, solution).margin)
        states.append(sim.step(solution.u_plan[0], config.dt_s))
    t_ns = np.round(times * 1e9).astype(np.int64)
    err = np.linalg.norm(np.array(states)[:, :3] - reference.at(times)[:, :3], axis=1)
    out = metrics.margin_warning(t_ns[:-1], np.array(margins), t_ns, err)
    out["max_position_error_m"] = float(err.max())
    out["mpc_rescues"] = int(controller.solver.rescues)
    return {k: out.get(k) for k in KEYS}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", nargs="+", help="a subset of: " + " ".join([*LOOP_RUNS, "velocity_reversal"]))
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    results = {}
    for name in [*LOOP_RUNS, "velocity_reversal"]:
        if args.runs and name not in args.runs:
            continue
        results[name] = json_safe(reversal_run() if name == "velocity_reversal" else loop_run(name, LOOP_RUNS[name]))
        print(name, json.dumps(results[name]), flush=True)
    totals = {
        "runs": len(results),
        "false_alarms": sum(r["margin_false_alarms"] or 0 for r in results.values()),
        "excursions": sum(len(r["error_excursions_s"] or []) for r in results.values()),
        "missed": sum(r["margin_missed"] or 0 for r in results.values()),
    }
    print("totals", json.dumps(totals))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"runs": results, "totals": totals}, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
