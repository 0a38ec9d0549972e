"""Recapture from far behind: the closed loop (MPC core + platform core, no ROS) on a target
flying straight and level at 20 m/s, the quad starting 10, 50 and 100 m behind it at the same
altitude, at rest or at the target's velocity; the reference governor's recapture on (MpcConfig
recapture, the default) and off (the plain 3 m leash). Per case: the time to come under 1 m of the
target, the largest overshoot past it along its track, max tilt, saturated share, RTI rescues,
shaped and recapture steps, and the deadline misses of lock-step (a step's work, both phases, against the 20 ms
tick; the first step, the cold start, apart). Writes runs/bench/recapture.json.

Two loops (--loops):
- mimicry: the in-process loop of the sim profile (q2p_bringup.mimicry_loop.MimicryLoop, the
  lock-step graph's numbers bit for bit): the JSBSim X8 trimmed at 20 m/s flying on (the pitch
  scenario with no disturbance), the quad spawned by quad_sim's engage_offset_enu_m behind it at
  its velocity (engage_from_target: so only the `moving` start), the target model's re-engagement
  off (it would move the X8 to the quad). Per-tick solve times against the 20 ms tick.
- closed: the MPC and vehicle of the sim profile (q2p_bench.common.profile_config) in
  q2p_mpc_node.closed_loop.run_closed_loop, one solve per 20 ms tick, the platform in 5 ms RK4
  steps as quad_sim; the target the kinematic line (references.straight_line, its prediction
  exact), from both starts.

Usage: python -m q2p_bench.recapture [--loops mimicry closed] [--gaps 10 50 100] [--starts rest moving]
[--modes off on]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from q2p_bringup.report import json_safe
from q2p_mpc_node.closed_loop import run_closed_loop, saturated_fraction
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim, level_state_from_world_velocity

from q2p_bench.common import BENCH_DIR, CONTROL_PERIOD_S, SIM_DT_S, ms_stats, profile_config
from q2p_mpc_node import references
from q2p_msgs_py import frames

OUT = BENCH_DIR / "recapture.json"
SPEED_MPS = 20.0
ALTITUDE_M = 200.0
WITHIN_M = 1.0
GAPS_M = (10.0, 50.0, 100.0)
STARTS = ("rest", "moving")  # the quad's velocity at the start: 0, or the target's
MODES = ("off", "on")  # the governor's recapture (MpcConfig.recapture)
LOOPS = ("mimicry", "closed")
MISSES_LISTED = 20  # the steps of the first misses, to see where they fall
DURATION_S = 60.0  # a cap: the plain leash closes 100 m at a few m/s


def _metrics(times_s, platform_ned, target_ned, step_s, commands, saturated, rescues, governor) -> dict:
    """The per-case figures from the platform's and the target's states at each tick."""
    error = platform_ned[:, :3] - target_ned[:, :3]
    distance = np.linalg.norm(error, axis=1)
    inside = np.nonzero(distance < WITHIN_M)[0]
    outside = np.nonzero(distance >= WITHIN_M)[0]
    v_target = frames.velocity_world_from_state_ned(target_ned)[:, :2]
    track = v_target / np.maximum(np.linalg.norm(v_target, axis=1, keepdims=True), 1e-9)
    tilt = np.arccos(np.clip(np.cos(platform_ned[:, frames.ROLL]) * np.cos(platform_ned[:, frames.PITCH]), -1, 1))
    step_s = np.asarray(step_s, dtype=float)
    return {
        "time_to_1m_s": float(times_s[inside[0]] - times_s[0]) if inside.size else None,
        # Back under 1 m for good: the tick after the last one outside (None: not by the end).
        "back_for_good_s": (0.0 if not outside.size else None if outside[-1] == len(distance) - 1
                            else float(times_s[outside[-1] + 1] - times_s[0])),
        "overshoot_m": max(0.0, float(np.max(np.sum(error[:, :2] * track, axis=1)))),  # past it along its track
        "final_error_m": float(distance[-1]),
        "max_altitude_error_m": float(np.abs(error[:, 2]).max()),
        "max_tilt_deg": float(np.degrees(tilt.max())),
        "max_speed_mps": float(np.linalg.norm(frames.velocity_world_from_state_ned(platform_ned), axis=1).max()),
        "saturated_fraction": float(saturated),  # of the motor values of the commands flown, over the run
        "rescues": int(rescues),
        "shaped_steps": int(governor.shaped_steps),
        "recapture_steps": int(governor.recapture_steps),
        "steps": int(len(commands)),
        # The first step is the cold start (rti_cold_iterations), before the run's first tick.
        "deadline_misses": int(np.sum(step_s[1:] > CONTROL_PERIOD_S)),
        "deadline_miss_steps": np.nonzero(step_s > CONTROL_PERIOD_S)[0][:MISSES_LISTED].tolist(),
        "first_step_ms": 1e3 * float(step_s[0]),
        "step_ms": ms_stats(step_s[1:]),
    }


def measure_mimicry(gap_m: float, recapture: bool, duration_s: float = DURATION_S) -> dict:
    """The in-process loop (the lock-step graph's numbers): the X8 at 20 m/s, the quad gap_m behind
    at its velocity."""
    from q2p_bringup.mimicry_loop import MimicryLoop

    overrides = {
        "scenario_player": {"disturbance_fraction": 0.0, "initial_airspeed_mps": SPEED_MPS},
        "target_model": {"reengage_after_s": 0.0, "initial_airspeed_mps": SPEED_MPS},
        # ENU: y north, the X8's trimmed heading.
        "quad_sim": {"engage_offset_enu_m": [0.0, -float(gap_m), 0.0]},
        "mpc": {"recapture": bool(recapture)},
    }
    loop = MimicryLoop.from_config("sim", "pitch_disturbance", overrides=overrides)
    times, platform, target, step_s, commands = [], [], [], [], []
    for _ in range(int(round(duration_s / CONTROL_PERIOD_S))):
        tick = loop.tick()
        times.append(1e-9 * tick.t_ns)
        platform.append(tick.platform_ned)
        target.append(tick.reference_ned[0])  # the target's state at t_k, as the MPC was given it
        step_s.append(tick.solve_time_s)
        commands.append(tick.motor_plan[0])
    rescues = int(getattr(loop.mpc.controller.solver, "rescues", 0))
    return _metrics(np.array(times), np.array(platform), np.array(target), step_s, commands,
                    saturated_fraction(np.array(commands)), rescues, loop.mpc.controller.governor)


def measure(gap_m: float, start: str, recapture: bool, duration_s: float = DURATION_S) -> dict:
    config, params = profile_config(overrides={"recapture": recapture})
    reference = references.straight_line(SPEED_MPS, ALTITUDE_M, duration_s=duration_s + 2.0, dt_s=CONTROL_PERIOD_S)
    v0 = (SPEED_MPS if start == "moving" else 0.0, 0.0, 0.0)
    x0 = level_state_from_world_velocity((-gap_m, 0.0, -ALTITUDE_M), 0.0, v0)
    controller = SafeController(make_solver(config, params))
    sim = QuadSim(params, substeps=int(round(CONTROL_PERIOD_S / SIM_DT_S)), x0_ned=x0)
    r = run_closed_loop(controller, sim, reference, duration_s, control_period_s=CONTROL_PERIOD_S)
    out = _metrics(r.times_s, r.states_ned, r.reference_ned, r.solve_times_s, r.commands, r.saturated_fraction,
                   getattr(controller.solver, "rescues", 0), controller.governor)
    out["fallbacks"] = r.failures
    out["deadline_misses_cpu"] = int(np.sum(r.cpu_times_s[1:] > CONTROL_PERIOD_S))
    out["feedback_ms"] = ms_stats(r.feedback_times_s[1:])
    out["cpu_ms"] = ms_stats(r.cpu_times_s[1:])
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--loops", nargs="+", choices=LOOPS, default=list(LOOPS),
                        help="mimicry: the in-process loop (the graph's numbers, X8, moving start only); "
                        "closed: run_closed_loop on the kinematic line")
    parser.add_argument("--gaps", nargs="+", type=float, default=list(GAPS_M), help="start distances behind [m]")
    parser.add_argument("--starts", nargs="+", choices=STARTS, default=list(STARTS),
                        help="rest: the quad at rest; moving: at the target's velocity")
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES),
                        help="off: the plain leash (recapture false); on: the recapture")
    parser.add_argument("--duration", type=float, default=DURATION_S, help="cap of each run [s]")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    results: dict = {"target_speed_mps": SPEED_MPS, "control_period_s": CONTROL_PERIOD_S, "cases": {}}
    for loop in args.loops:
        for gap_m in args.gaps:
            for start in args.starts:
                if loop == "mimicry" and start != "moving":
                    continue  # quad_sim engages at the target's velocity
                name = f"{loop}_{gap_m:g}m_{start}"
                for mode in args.modes:
                    if loop == "mimicry":
                        m = measure_mimicry(gap_m, mode == "on", args.duration)
                    else:
                        m = measure(gap_m, start, mode == "on", args.duration)
                    results["cases"].setdefault(name, {})[f"recapture_{mode}"] = m
                    shown = {k: v for k, v in m.items() if not k.endswith("_ms") and k != "deadline_miss_steps"}
                    print(f"{name:<22} recapture {mode:<3} " + ", ".join(
                        f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in shown.items()), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(json_safe(results), indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
