"""RTI timing alone (the must-hold figures: whole step and feedback), quick enough to repeat on a shared machine:
`python -m q2p_bench.mpc_rti [--duration 20] [--repeat 1]`. Prints wall and CPU
solve-time statistics with the load average of each repeat; writes runs/bench/mpc_rti.json."""

from __future__ import annotations

import argparse
import json
import os

import numpy as np
from q2p_vehicle.params import QuadParams

from q2p_bench.common import BENCH_DIR, ms_stats, run_scenario
from q2p_bench.scenarios import x8_scenarios

OUT = BENCH_DIR / "mpc_rti.json"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--qp-solver", default="hpipm")
    args = parser.parse_args(argv)
    params = QuadParams()
    scenarios = x8_scenarios(args.duration)
    repeats = []
    for i in range(args.repeat):
        load = os.getloadavg()[0]
        runs = [run_scenario(params, s, args.duration, solver="rti", qp_solver=args.qp_solver) for s in scenarios]
        wall = ms_stats(np.concatenate([r.solve_times_s[1:] for r in runs]))
        cpu = ms_stats(np.concatenate([r.cpu_times_s[1:] for r in runs]))
        fb = ms_stats(np.concatenate([r.feedback_times_s[1:] for r in runs]))
        fb_cpu = ms_stats(np.concatenate([r.feedback_cpu_times_s[1:] for r in runs]))
        failures = sum(r.failures for r in runs)
        repeats.append({"load_average_1min": load, "solve_ms": wall, "solve_cpu_ms": cpu, "feedback_ms": fb,
                        "feedback_cpu_ms": fb_cpu, "failures": failures})
        print(f"repeat {i}: load {load:.2f}  step wall median {wall['median']:.2f} p99 {wall['p99']:.2f} "
              f"max {wall['max']:.2f} ms | step cpu median {cpu['median']:.2f} p99 {cpu['p99']:.2f} "
              f"max {cpu['max']:.2f} ms | feedback wall median {fb['median']:.2f} p99 {fb['p99']:.2f} "
              f"max {fb['max']:.2f} ms, cpu median {fb_cpu['median']:.2f} | failures {failures}", flush=True)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({"qp_solver": args.qp_solver, "duration_s": args.duration, "repeats": repeats}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
