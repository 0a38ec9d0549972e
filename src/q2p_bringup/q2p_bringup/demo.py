"""`make demo`: the paper's experiments through the ROS graph, in lock-step, one table at the end.

Runs pitch_disturbance, roll_disturbance, roll_disturbance_paper and real_flight with the sim profile (each its own run
directory with bag, report and plots under runs/demo-<time>/) and prints each metric beside the
paper's figure. The paper's figures (Experiments section):
- pitch disturbance: tracked well (no figure; our bar: max position error < 1 m);
- roll disturbance: motors saturated from 5.5 s to 10.0 s, a 10 m altitude departure (flown on the
  public X8 file, whose aileron is twice our faithful X8's: roll_disturbance_paper flies that bank);
- real flight: per-axis position MSE [0.00182, 0.00357, 0.310] m^2.
"""

from __future__ import annotations

import argparse
import math
import sys
from datetime import UTC, datetime
from pathlib import Path

from . import config as cfg
from . import launch
from .speed_probe import probe_ms

DEFAULT_SCENARIOS = ("pitch_disturbance", "roll_disturbance", "roll_disturbance_paper", "real_flight")
# The lock-step graph runs at about 0.6-0.7x real time on this 2-core machine, so the whole 116 s
# of the ALFA flight would take ~3 min alone: the demo flies its first 60 s (the length of the
# paper's real-flight section) unless --full is given.
DEMO_WINDOW_S = {"real_flight": 60.0}
PAPER_ROLL_SATURATION_S = (5.5, 10.0)
PAPER_ROLL_ALTITUDE_DEPARTURE_M = 10.0
PAPER_REAL_FLIGHT_MSE_M2 = {"x": 0.00182, "y": 0.00357, "z": 0.310}
PITCH_MAX_ERROR_BAR_M = 1.0
# Why our roll disturbance is milder than the paper's (measured open loop, the X8 core, 50 % for 0.2 s;
# config/scenarios/roll_disturbance_paper.yaml): the public file's aileron sums both elevons.
ROLL_AUTHORITY_ROW = (
    "why it differs", "faithful X8 (Gryte): half the aileron authority, 22 deg bank",
    "public X8 file: 2x aileron, 41 deg bank (= roll_disturbance_paper)", "",
)
LOCKSTEP_RTF_BAR = 4.0  # the bar of the recorded sim graph in lock-step, 2 cores


def _num(v, fmt="{:.4g}") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return fmt.format(v)


def _span(intervals) -> list[float] | None:
    """First start and last end of the saturation intervals (the paper gives one span)."""
    if not intervals:
        return None
    return [intervals[0][0], intervals[-1][1]]


def comparison_rows(name: str, r: dict) -> list[tuple[str, str, str, str]]:
    """(metric, q2p, paper, verdict) rows of one run's report."""
    rows = []
    mse = r.get("position_mse_m2") or {}
    if name.endswith("pitch_disturbance") or name == "motor_lag_pitch":
        err = r.get("max_position_error_m")
        ok = err is not None and err < PITCH_MAX_ERROR_BAR_M
        rows.append(("max position error [m]", _num(err), "tracks well (bar: < 1)", "yes" if ok else "NO"))
    if name == "roll_disturbance":
        rows.append(ROLL_AUTHORITY_ROW)
    if name.endswith("roll_disturbance") or name in ("motor_lag_roll", "roll_disturbance_paper"):
        span = _span(r.get("saturation_intervals_s"))
        paper = PAPER_ROLL_SATURATION_S
        rows.append((
            "saturated span [s]",
            f"{_num(span[0], '{:.2f}')}-{_num(span[1], '{:.2f}')}" if span else "none",
            f"{paper[0]}-{paper[1]}",
            "yes" if (span is None or span[1] - span[0] <= paper[1] - paper[0]) else "NO",
        ))
        sat = r.get("saturated_time_s")
        rows.append((
            "saturated time [s]", _num(sat), f"{paper[1] - paper[0]:.1f}",
            "yes" if sat is not None and sat <= paper[1] - paper[0] else "NO",
        ))
        dep = r.get("altitude_departure_m")
        rows.append((
            "altitude departure [m]", _num(dep), f"{PAPER_ROLL_ALTITUDE_DEPARTURE_M:g}",
            "yes" if dep is not None and dep <= PAPER_ROLL_ALTITUDE_DEPARTURE_M else "NO",
        ))
    if name == "real_flight":
        window = f", 0-{r['duration_s']:g} s" if isinstance(r.get("duration_s"), (int, float)) else ""
        for axis, paper in PAPER_REAL_FLIGHT_MSE_M2.items():
            v = mse.get(axis)
            rows.append((
                f"position MSE {axis} [m^2]{window}", _num(v), f"{paper:g} (60 s climbing turn)",
                "yes" if v is not None and v <= paper else "NO",
            ))
    rows.append(("position RMSE [m]", _num(r.get("position_rmse_m")), "-", ""))
    if not any(row[0] == "max position error [m]" for row in rows):
        rows.append(("max position error [m]", _num(r.get("max_position_error_m")), "-", ""))
    solve = r.get("mpc_solve_ms") or {}
    rows.append((
        "MPC solve median / p99 [ms]", f"{_num(solve.get('median'), '{:.2f}')} / {_num(solve.get('p99'), '{:.2f}')}",
        "10-100x too slow for online", "",
    ))
    rtf = r.get("realtime_factor")
    rows.append((
        "real-time factor (lock-step)", _num(rtf, "{:.2f}"), f">= {LOCKSTEP_RTF_BAR:g} (2 cores)",
        "yes" if rtf is not None and rtf >= LOCKSTEP_RTF_BAR else "NO",
    ))
    if r.get("speed_probe_ms") is not None:
        # The machine's speed when this run started (speed_probe.py): the same graph's factor
        # moves with it on a shared machine, up to 2x within minutes.
        rows.append(("machine speed probe [ms]", _num(r.get("speed_probe_ms"), "{:.0f}"), "lower is faster", ""))
    rows.append(("deadline misses", _num(r.get("deadline_misses"), "{:d}"), "-", ""))
    return rows


MOTOR_LAG_TOLERANCE = 0.20  # the motor lag may cost at most 20 % of the lag-free run's tracking


def motor_lag_ratio(lagged: dict, lag_free: dict) -> float | None:
    """RMSE with the lag over RMSE without it (the same disturbance)."""
    a, b = lagged.get("position_rmse_m"), lag_free.get("position_rmse_m")
    if a is None or b is None or not b > 0:
        return None
    return a / b


def table(results: dict[str, dict]) -> str:
    lines = ["| scenario | metric | q2p | paper | holds |", "| --- | --- | --- | --- | --- |"]
    for name, r in results.items():
        if not r.get("complete", False):
            lines.append(f"| {name} | run failed | {r.get('failure') or 'no report'} | | NO |")
            continue
        for metric, ours, paper, verdict in comparison_rows(name, r):
            lines.append(f"| {name} | {metric} | {ours} | {paper} | {verdict} |")
        base = name.replace("motor_lag_", "") + "_disturbance" if name.startswith("motor_lag_") else None
        if base and results.get(base, {}).get("complete"):
            ratio = motor_lag_ratio(r, results[base])
            ok = ratio is not None and ratio <= 1.0 + MOTOR_LAG_TOLERANCE
            lines.append(
                f"| {name} | RMSE / lag-free RMSE | {_num(ratio, '{:.3f}')} | tracking unchanged "
                f"(bar: <= {1 + MOTOR_LAG_TOLERANCE:.2f}) | {'yes' if ok else 'NO'} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="q2p-demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--out", type=Path, help="default runs/demo-<time>")
    parser.add_argument("--duration", type=float, help="cap every run at this many seconds")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--with-motor-lag", action="store_true", help="also motor_lag_pitch and motor_lag_roll")
    parser.add_argument("--full", action="store_true", help="every scenario its whole duration (real_flight 116 s)")
    args = parser.parse_args(argv)
    if args.with_motor_lag:
        args.scenarios += [s for s in ("motor_lag_pitch", "motor_lag_roll") if s not in args.scenarios]
    repo = cfg.source_repo()
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    out = args.out or ((repo / "runs") if repo else Path.cwd() / "runs") / f"demo-{stamp}"
    results: dict[str, dict] = {}
    failed = False
    for name in args.scenarios:
        scenario = cfg.load_scenario(name)
        duration = scenario.duration_s if args.full else DEMO_WINDOW_S.get(name, scenario.duration_s)
        if args.duration:
            duration = min(duration, args.duration)
        print(f"\n=== {name}: {scenario.description} ({duration:g} s)", flush=True)
        probe = probe_ms()
        res = launch.run(
            launch.RunOptions(
                scenario=name, mode="lockstep", out_dir=out / name, duration_s=duration, plots=not args.no_plots
            )
        )
        results[name] = dict(res.report or {"complete": False, "failure": res.failure}, speed_probe_ms=probe)
        failed |= res.exit_code != 0
    text = table(results)
    (out / "demo.md").parent.mkdir(parents=True, exist_ok=True)
    (out / "demo.md").write_text("# q2p demo: the paper's experiments through the ROS graph\n\n" + text)
    print("\n" + text + f"\n(reports and plots under {out})", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
