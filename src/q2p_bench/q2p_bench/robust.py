"""`make bench-robust`: the MPC of the sim profile against quads it does not know.

The closed loop (MPC core + platform core, no ROS, deterministic) at the sim profile's rate (50 Hz,
the platform integrated in 5 ms RK4 steps) on the benchmark's three X8 references (the pitch
disturbance, the climbing turn, the pitch disturbance from 5 m off: q2p_bench.scenarios)
against a grid of plants: linear drag x0.5-2, mass +-20 %, thrust -10 %, rotor-speed lag 0-50 ms
(and the paper's thrust lag of 1/30 s), a steady wind of 5 m/s, 8 m/s with seeded gusts, and "the
other quad" (quadratic drag of 45 % of the model's at 18 m/s and a 30 ms rotor lag).
The MPC is the sim profile's (config/sim.yaml: its weights and estimate_disturbance), its model
the vehicle's; only the plant changes.

Per cell: position RMSE over the run, steady error (RMS of |error| from STEADY_FROM_S to the end),
max error, failed solves (fallbacks), RTI rescues, and a divergence verdict (error past
DIVERGED_M or a non-finite state). Writes runs/bench/robust.json and prints a Markdown table.

Usage: python -m q2p_bench.robust [--duration 20] [--jobs 2] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml
from q2p_mpc_node.config import MpcConfig

from q2p_bench.common import BENCH_DIR, CONTROL_PERIOD_S, SIM_DT_S, STEADY_FROM_S, build_sim, profile_config

OUT = BENCH_DIR / "robust.json"
DIVERGED_M = 20.0
QUADRATIC_OTHER_QUAD = (0.01, 0.01, 0.015)  # 45 % of the linear drag's 7.2 N (x) at 18 m/s

# name -> QuadSim / plant_params arguments (what changes from the MPC's model)
CELLS: dict[str, dict] = {
    "nominal": {},
    "drag x0.5": {"plant": {"drag_scale": 0.5}},
    "drag x1.5": {"plant": {"drag_scale": 1.5}},
    "drag x2": {"plant": {"drag_scale": 2.0}},
    "mass -20 %": {"plant": {"mass_scale": 0.8}},
    "mass +20 %": {"plant": {"mass_scale": 1.2}},
    "inertia +30 %": {"plant": {"inertia_scale": 1.3}},
    "thrust -10 %": {"plant": {"thrust_loss_fraction": 0.1}},
    "rotor lag 10 ms": {"lag_s": 0.010, "motor_model": "rotor_speed"},
    "rotor lag 20 ms": {"lag_s": 0.020, "motor_model": "rotor_speed"},
    "rotor lag 33 ms": {"lag_s": 0.0333333333, "motor_model": "rotor_speed"},
    "rotor lag 50 ms": {"lag_s": 0.050, "motor_model": "rotor_speed"},
    "thrust lag 33 ms": {"lag_s": 0.0333333333, "motor_model": "thrust"},
    "wind 5 m/s": {"wind_ned_mps": (0.0, 5.0, 0.0)},
    "wind 8 m/s + gusts": {"wind_ned_mps": (-8.0, 0.0, 0.0), "gust_std_mps": 1.5},
    "other quad": {"quadratic_drag": QUADRATIC_OTHER_QUAD, "lag_s": 0.030, "motor_model": "rotor_speed"},
    # Every worst case at once: thrust-to-weight 1.5, and at 26 m/s of air speed the drag (20.8 N)
    # needs 31.4 N of the 35.3 N the motors have, at 42 deg of tilt. Beyond the grid (one mismatch
    # at a time): reported, not part of the verdict.
    "all worst at once": {"plant": {"drag_scale": 2.0, "mass_scale": 1.2, "thrust_loss_fraction": 0.1},
                          "lag_s": 0.050, "motor_model": "rotor_speed", "wind_ned_mps": (-8.0, 0.0, 0.0),
                          "gust_std_mps": 1.5, "beyond_grid": True},
}
QUICK_CELLS = ("nominal", "drag x2", "rotor lag 50 ms", "wind 8 m/s + gusts")


def run_reference(args) -> list[dict]:
    """Every cell on one reference (one controller, built once, reset per cell)."""
    reference_name, cell_names, duration_s, yaw_weight, overrides = args
    from q2p_mpc_node.closed_loop import run_closed_loop
    from q2p_mpc_node.guard import SafeController
    from q2p_mpc_node.solvers import make_solver

    from q2p_bench.scenarios import x8_scenarios

    config, vehicle = profile_config(yaw_weight, overrides)
    scenario = {s.name: s for s in x8_scenarios(duration_s)}[reference_name]
    controller = SafeController(make_solver(config, vehicle))
    rows = []
    for name in cell_names:
        controller.reset()
        rescues0 = getattr(controller.solver, "rescues", 0)
        sim = build_sim(vehicle, CELLS[name], scenario.x0_ned)
        diverged = ""
        try:
            r = run_closed_loop(controller, sim, scenario.reference, duration_s, control_period_s=CONTROL_PERIOD_S)
        except FloatingPointError as exc:
            rows.append({"reference": reference_name, "cell": name, "diverged": True, "why": str(exc),
                         "beyond_grid": bool(CELLS[name].get("beyond_grid"))})
            continue
        err = np.linalg.norm(r.position_error_m, axis=1)
        steady_from = min(STEADY_FROM_S, duration_s - 5.0)  # a shorter run: its last 5 s
        steady = err[r.times_s >= steady_from]
        yaw_err = np.degrees(np.abs(np.angle(np.exp(1j * (r.states_ned[:, 8] - r.reference_ned[:, 8])))))
        if not np.all(np.isfinite(err)) or err.max() > DIVERGED_M:
            diverged = f"error {np.nanmax(err):.1f} m"
        rows.append({
            "reference": reference_name, "cell": name,
            "rmse_m": float(np.sqrt(np.mean(err**2))),
            "steady_error_m": float(np.sqrt(np.mean(steady**2))),
            "max_error_m": float(err.max()),
            "failed_solves": int(r.failures),
            "rescues": int(getattr(controller.solver, "rescues", 0) - rescues0),
            "steady_yaw_error_max_deg": float(yaw_err[r.times_s >= steady_from].max()),
            "diverged": bool(diverged), "why": diverged, "beyond_grid": bool(CELLS[name].get("beyond_grid")),
            "disturbance_estimate": controller.disturbance.tolist(),
        })
        print(f"  {reference_name:18s} {name:20s} steady {rows[-1]['steady_error_m']:.4f} m, max "
              f"{rows[-1]['max_error_m']:.3f} m, failed {r.failures}, rescues {rows[-1]['rescues']}", flush=True)
    return rows


def table(rows: list[dict]) -> str:
    refs = list(dict.fromkeys(r["reference"] for r in rows))
    head = "| plant | " + " | ".join(f"{ref}: steady / max [cm], failed" for ref in refs) + " |"
    lines = [head, "| --- |" + " --- |" * len(refs)]
    for cell in dict.fromkeys(r["cell"] for r in rows):
        parts = []
        for ref in refs:
            r = next(x for x in rows if x["cell"] == cell and x["reference"] == ref)
            if r["diverged"]:
                parts.append(f"DIVERGED ({r['why']})")
            else:
                parts.append(f"{100 * r['steady_error_m']:.1f} / {100 * r['max_error_m']:.0f}, {r['failed_solves']}")
        beyond = any(x.get("beyond_grid") for x in rows if x["cell"] == cell)
        lines.append(f"| {cell}{' (beyond the grid)' if beyond else ''} | " + " | ".join(parts) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--jobs", type=int, default=min(3, os.cpu_count() or 1))
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK_CELLS)}")
    parser.add_argument("--cells", help="comma-separated cell names (default: all)")
    parser.add_argument("--out", default=str(OUT))
    parser.add_argument("--yaw-weight", type=float, help="the MPC's yaw weight instead of the profile's")
    parser.add_argument("--set", action="append", default=[], metavar="PARAM=VALUE",
                        help="an MPC parameter instead of the profile's (YAML value), e.g. rti_prepare_iterations=1")
    args = parser.parse_args(argv)
    cells = list(QUICK_CELLS if args.quick else CELLS)
    if args.cells:
        cells = [c.strip() for c in args.cells.split(",")]
        unknown = [c for c in cells if c not in CELLS]
        if unknown:
            parser.error(f"unknown cells {unknown} (known: {', '.join(CELLS)})")
    refs = ("pitch_disturbance", "climbing_turn", "offset_5m")
    overrides = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep or name not in MpcConfig().to_dict():
            parser.error(f"--set {item!r}: give PARAM=VALUE with an MPC parameter")
        overrides[name] = yaml.safe_load(value)
    config, vehicle = profile_config(args.yaw_weight, overrides)
    print(f"bench-robust: {len(cells)} plants x {len(refs)} references, {args.duration:g} s each, "
          f"estimate_disturbance {config.estimate_disturbance}, state weights {list(config.state_weights)}")
    started = time.time()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        per_ref = list(pool.map(run_reference, [(ref, cells, args.duration, args.yaw_weight, overrides) for ref in refs]))
    rows = [r for rs in per_ref for r in rs]
    out = {
        "config": {"mpc": config.to_dict(), "control_period_s": CONTROL_PERIOD_S, "sim_dt_s": SIM_DT_S,
                   "steady_from_s": STEADY_FROM_S, "diverged_m": DIVERGED_M, "duration_s": args.duration},
        "cells": {name: {k: list(v) if isinstance(v, tuple) else v for k, v in CELLS[name].items()} for name in cells},
        "rows": rows,
        # The verdict is the grid's (beyond_grid cells are reported beside it).
        "diverged_cells": sum(r["diverged"] for r in rows if not r.get("beyond_grid")),
        "failed_solves": sum(r.get("failed_solves", 0) for r in rows if not r.get("beyond_grid")),
        "max_steady_error_m": max(r.get("steady_error_m", float("inf")) for r in rows if not r.get("beyond_grid")),
        "wall_s": time.time() - started,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w") as handle:
        json.dump(out, handle, indent=1)
    print(table(rows))
    print(f"diverged cells {out['diverged_cells']}, failed solves {out['failed_solves']}, wrote {args.out}")
    return 1 if out["diverged_cells"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
