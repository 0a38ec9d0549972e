"""Benchmark of the full graph (prints figures; asserts nothing: speed depends on the machine).

    python -m q2p_bench.graph [--lockstep-scenario S] [--lockstep-duration S] [--realtime-duration S]

1. lock-step real-time factor: sim seconds per wall second of the stepping loop (aim >= 1.5);
2. real time: the share of control steps that missed their deadline over 60 s of real_flight
   (aim < 1 %), with the MPC's solve times.
"""

from __future__ import annotations

import argparse
import sys
from datetime import UTC, datetime
from pathlib import Path

from q2p_bringup import config as cfg
from q2p_bringup import launch


def _fmt(v, spec=".3f") -> str:
    return "-" if v is None else format(v, spec)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--lockstep-scenario", default="pitch_disturbance")
    parser.add_argument("--lockstep-duration", type=float, default=None, help="default: the scenario's")
    parser.add_argument("--realtime-scenario", default="real_flight")
    parser.add_argument("--realtime-duration", type=float, default=60.0)
    parser.add_argument("--skip-realtime", action="store_true")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    repo = cfg.source_repo()
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    out = args.out or ((repo / "runs") if repo else Path.cwd() / "runs") / f"bench-{stamp}"
    lines = []
    res = launch.run(
        launch.RunOptions(
            scenario=args.lockstep_scenario, mode="lockstep", out_dir=out / "lockstep",
            duration_s=args.lockstep_duration, plots=False,
        )
    )
    r = res.report or {}
    solve = r.get("mpc_solve_ms") or {}
    lines.append(
        f"lock-step {args.lockstep_scenario}: sim {_fmt(r.get('sim_time_s'), '.2f')} s in wall "
        f"{_fmt(r.get('wall_time_s'), '.2f')} s -> real-time factor {_fmt(r.get('realtime_factor'), '.2f')} "
        f"(aim >= 1.5); MPC solve median {_fmt(solve.get('median'), '.2f')} ms, p99 {_fmt(solve.get('p99'), '.2f')} ms"
    )
    failed = res.exit_code != 0
    if not args.skip_realtime:
        res = launch.run(
            launch.RunOptions(
                scenario=args.realtime_scenario, mode="realtime", out_dir=out / "realtime",
                duration_s=args.realtime_duration, plots=False,
            )
        )
        r = res.report or {}
        solve = r.get("mpc_solve_ms") or {}
        frac = r.get("deadline_miss_fraction")
        lines.append(
            f"real time {args.realtime_scenario} {args.realtime_duration:g} s: {r.get('control_steps')} control "
            f"steps, deadline misses per node {r.get('deadline_misses_per_node')}, MPC share "
            f"{_fmt(100 * frac if frac is not None else None, '.2f')} % (aim < 1 %); solve median "
            f"{_fmt(solve.get('median'), '.2f')} ms, p99 {_fmt(solve.get('p99'), '.2f')} ms, "
            f"max {_fmt(solve.get('max'), '.2f')} ms; tracking RMSE {_fmt(r.get('position_rmse_m'))} m"
        )
        failed |= res.exit_code != 0
    print("\n" + "\n".join(lines), flush=True)
    (out / "bench.txt").write_text("\n".join(lines) + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
