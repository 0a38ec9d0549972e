"""The run's report, from the bag alone: what crossed the topics, not what the nodes think.

`load_run(bag_dir)` reads the bag into arrays (messages read with q2p_msgs_py.convert, which reads
the bag's decoded messages as it reads ROS ones), `compute_report(run, ...)` gives the metrics dict,
`write_report(out_dir, ...)` writes report.json, report.md and the plots. No rclpy.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from q2p_msgs_py.status import (
    BridgeStatus,
    FaultCounts,
    MpcStatus,
    PlatformStatus,
    ScenarioStatus,
    TargetStatus,
)
from q2p_msgs_py.validation import MessageRejected

from q2p_msgs_py import cdr, contract, convert

from . import bag, metrics

# The status topic of each node, and the node it is counted under in the report.
STATUS_TOPICS = {
    contract.TARGET_STATUS.name: "target_model",
    contract.MPC_STATUS.name: "mpc",
    contract.PLATFORM_STATUS.name: "quad_sim",
    contract.BRIDGE_STATUS.name: "mavlink_bridge",
    contract.SCENARIO_STATUS.name: "scenario_player",
}
# What the report reads of each node's status: its type (q2p_msgs_py.status); every node's FaultCounts.
STATUS_TYPES = {
    "target_model": TargetStatus,
    "mpc": MpcStatus,
    "quad_sim": PlatformStatus,
    "mavlink_bridge": BridgeStatus,
    "scenario_player": ScenarioStatus,
}
# One lock-step tick, in the order docs/lockstep.md runs it.
LOOP_CHAIN = (
    contract.CLOCK.name,
    contract.POLICY_COMMAND.name,
    contract.TARGET_REFERENCE.name,
    contract.MOTOR_COMMAND.name,
)
REPORT_TOPICS = (
    contract.PLATFORM_ODOM.name,
    contract.TARGET_ODOM.name,
    contract.MOTOR_COMMAND.name,
    contract.CLOCK.name,
    *STATUS_TOPICS,
)


@dataclass
class RunData:
    """The bag as arrays (NED states, stamps in ns, receive times in ns)."""

    platform: metrics.Track
    target: metrics.Track
    motor_t_ns: np.ndarray
    motor_values: np.ndarray  # (K, 4): points[0] of each command, the one applied now
    clock_ns: np.ndarray  # /clock values as received
    clock_recv_ns: np.ndarray
    statuses: dict[str, list[dict]] = field(default_factory=dict)  # node -> status values
    status_stamps_ns: dict[str, list[int]] = field(default_factory=dict)  # node -> their stamps
    topic_counts: dict[str, int] = field(default_factory=dict)
    unreadable: dict[str, int] = field(default_factory=dict)  # topic -> messages convert rejected
    loop_latency_ms: dict = field(default_factory=dict)  # lock-step: wall time per hop of a tick


def _track(messages, unreadable: dict, topic: str, until_ns: int | None,
           flying_from_ns: int | None = None) -> metrics.Track:
    """flying_from_ns: the platform flies from there (the first command's stamp): odometry of it
    held that is stamped later was sent while that command was on its way (not flown)."""
    t, x = [], []
    for _log_ns, data in messages:
        try:
            state, stamp, child_frame_id = convert.odometry_from_bytes(data)
        except MessageRejected:
            unreadable[topic] = unreadable.get(topic, 0) + 1
            continue
        if until_ns is not None and stamp > until_ns:
            continue
        if flying_from_ns is not None and stamp > flying_from_ns and convert.frame_is_held(child_frame_id):
            continue
        t.append(stamp)
        x.append(state)
    return metrics.Track.from_samples(np.array(t, dtype=np.int64), np.array(x).reshape(-1, 12))


def load_run(bag_dir: str | Path, until_ns: int | None = None) -> RunData:
    """The bag as arrays; with until_ns, only what is stamped at or before it (a lock-step run is
    cut at its duration, so the ticks taken while the graph was stopping do not count)."""
    # The bag's bytes, read as the nodes read them (convert's *_from_bytes: the same values and
    # rejections as of the messages, tests/test_msgs_cdr.py).
    msgs = bag.read_raw(bag_dir, REPORT_TOPICS)
    unreadable: dict[str, int] = {}
    mt, mv = [], []
    for _log_ns, data in msgs.get(contract.MOTOR_COMMAND.name, []):
        try:
            stamp, _, values = convert.control_trajectory_from_bytes(data, contract.MOTOR_JOINTS)
        except MessageRejected:
            unreadable[contract.MOTOR_COMMAND.name] = unreadable.get(contract.MOTOR_COMMAND.name, 0) + 1
            continue
        if until_ns is not None and stamp > until_ns:
            continue
        mt.append(stamp)
        mv.append(values[0])
    motor_t, motor_v = metrics.unique_by_stamp(np.array(mt, dtype=np.int64), np.array(mv).reshape(-1, 4))
    platform = _track(
        msgs.get(contract.PLATFORM_ODOM.name, []), unreadable, contract.PLATFORM_ODOM.name, until_ns,
        flying_from_ns=int(motor_t[0]) if len(motor_t) else None,
    )
    target = _track(msgs.get(contract.TARGET_ODOM.name, []), unreadable, contract.TARGET_ODOM.name, until_ns)
    clock = [(cdr.header_stamp_ns(data), log_ns) for log_ns, data in msgs.get(contract.CLOCK.name, [])]
    clock = [(t, log_ns) for t, log_ns in clock if t is not None and (until_ns is None or t <= until_ns)]
    statuses, status_stamps = {}, {}
    for topic, node in STATUS_TOPICS.items():
        kept = [convert.status_from_bytes(data) for _log_ns, data in msgs.get(topic, [])]
        kept = [(stamp, values) for stamp, values in kept if until_ns is None or stamp <= until_ns]
        if kept:
            statuses[node] = [values for _stamp, values in kept]
            status_stamps[node] = [stamp for stamp, _values in kept]
    return RunData(
        platform=platform,
        target=target,
        motor_t_ns=motor_t,
        motor_values=motor_v.reshape(-1, 4),
        clock_ns=np.array([t for t, _log_ns in clock], dtype=np.int64),
        clock_recv_ns=np.array([log_ns for _t, log_ns in clock], dtype=np.int64),
        statuses=statuses,
        status_stamps_ns=status_stamps,
        topic_counts=bag.bag_topic_counts(bag_dir),
        unreadable=unreadable,
        loop_latency_ms=metrics.loop_latency_ms(
            bag.read_stamps(bag_dir, LOOP_CHAIN), list(LOOP_CHAIN), contract.CLOCK.name
        ),
    )


def typed_statuses(run: RunData, node: str) -> list:
    """The node's statuses as its type (STATUS_TYPES), in the run's order: the one place the report
    decodes them. A status its type refuses (StatusError, naming the key) stops the report: a node
    that breaks the contract would otherwise turn into a run without a crash or a window."""
    return [STATUS_TYPES[node].from_values(values) for values in run.statuses.get(node, [])]


def _last(items, attribute: str):
    """The last item's attribute that is not None (a count: the run's at its end), else None."""
    return next((x for x in (getattr(item, attribute) for item in reversed(items)) if x is not None), None)


def margin_series(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [ns], margins) of the MPC's solves (its status's SolveStatus.mimicry_margin), one per
    stamp (the first: a status repeated at a stop is a copy); empty when it computes no margin."""
    stamps = run.status_stamps_ns.get("mpc", [])
    pairs = [(t, s.solve.mimicry_margin) for s, t in zip(typed_statuses(run, "mpc"), stamps, strict=True) if s.solve]
    if not any(np.isfinite(m) for _t, m in pairs):
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    return metrics.unique_by_stamp([t for t, _m in pairs], [m for _t, m in pairs])


def _timing(run: RunData, mode: str, wall_time_s: float | None) -> dict:
    """sim_time_s: the span the platform flew (the last tick in lock-step). realtime_factor: sim time
    over the wall time between the first and last stepping tick, as received by the recorder."""
    t = run.platform.t_ns
    sim_time_s = float((t[-1] - t[0]) / metrics.NS_PER_S) if t.size else 0.0
    rtf = float("nan")
    if run.clock_ns.size >= 2:
        stepping = run.clock_ns > run.clock_ns.min()
        if stepping.sum() >= 2:
            first = int(np.argmax(stepping))
            dt_sim = (run.clock_ns[-1] - run.clock_ns[first]) / metrics.NS_PER_S
            dt_wall = (run.clock_recv_ns[-1] - run.clock_recv_ns[first]) / metrics.NS_PER_S
            if dt_wall > 0:
                rtf = float(dt_sim / dt_wall)
    elif mode == "realtime":
        rtf = 1.0
    return {
        "sim_time_s": sim_time_s,
        "wall_time_s": float(wall_time_s) if wall_time_s is not None else float("nan"),
        "realtime_factor": rtf,
    }


def mimicry_window_ns(run: RunData) -> tuple[int, int] | None:
    """In the field and rehearsal profiles the platform mimics the target only while the bridge is
    engaged (OFFBOARD confirmed); before that the vehicle is handed over, not tracking. The window
    runs from the first engaged bridge status to the last one still engaged. None: no bridge."""
    bridge = typed_statuses(run, "mavlink_bridge")
    stamps = run.status_stamps_ns.get("mavlink_bridge", [])
    engaged = [t for s, t in zip(bridge, stamps, strict=True) if s.engaged]
    if not bridge:
        return None
    if not engaged:
        return (0, -1)  # a bridge that never engaged: nothing was mimicked
    return (min(engaged), max(engaged))


# A platform that went through the ground with the aircraft this close above it (or already below
# it) followed the aircraft's own descent: the stand-in tracks to ~0.1 m, its bars are 1 m.
FOLLOWED_TO_GROUND_WITHIN_M = 1.0


def first_below_s(track: metrics.Track, altitude_m: float) -> float | None:
    """Sim time [s] of the track's first sample below altitude_m (map frame, up), or None."""
    below = np.nonzero(-track.x_ned[:, 2] < altitude_m)[0] if len(track) else np.zeros(0, dtype=int)
    return float(track.t_ns[below[0]]) / metrics.NS_PER_S if below.size else None


def crash_verdict(run: RunData) -> dict:
    """The platform simulator's crash (quad_sim status `crashed`: below its ground): the first
    status that reports it. A crash is the run's verdict whatever the other metrics say.

    Whose crash it is: the aircraft's own flight may take it to that ground (a long glide, a
    dive), and a platform that follows it there has stood in faithfully. So the verdict gives when
    the platform and the target each first went below the ground (sim time, from their odometry),
    the target's height above it when the platform went through, and `aircraft_reached_ground`:
    the target below the ground first, or within FOLLOWED_TO_GROUND_WITHIN_M of it then."""
    for status in typed_statuses(run, "quad_sim"):
        if status.crashed:
            crash = {"crash_after_s": status.crash_after_s, "ground_altitude_m": status.ground_altitude_m,
                     "sim_time_s": status.sim_time_s}
            if status.ground_altitude_m is not None:
                crash.update(_whose_crash(run, status.ground_altitude_m))
            return {"crashed": True, "crash": crash}
    return {"crashed": False}


def _whose_crash(run: RunData, ground_m: float) -> dict:
    platform_s = first_below_s(run.platform, ground_m)
    target_s = first_below_s(run.target, ground_m)
    height_m = None
    if platform_s is not None:
        stamp = np.array([round(platform_s * metrics.NS_PER_S)], dtype=np.int64)
        position, valid = metrics.positions_at(run.target, stamp)
        height_m = float(-position[0, 2] - ground_m) if valid[0] else None
    reached = target_s is not None and (
        platform_s is None or target_s <= platform_s or (height_m is not None and height_m <= FOLLOWED_TO_GROUND_WITHIN_M)
    )
    return {"platform_below_ground_s": platform_s, "target_below_ground_s": target_s,
            "target_height_at_crash_m": height_m, "aircraft_reached_ground": bool(reached)}


def margin_report(run: RunData, err_t: np.ndarray, err: np.ndarray, t0_ns: int) -> dict:
    """The MPC's mimicry margin against the tracking error: its warning time and false alarms
    (metrics.margin_warning); {} when the status carries no margin."""
    t, margin = margin_series(run)
    if not t.size:
        return {}
    return metrics.margin_warning(t, margin, err_t, np.linalg.norm(err, axis=1) if len(err) else np.zeros(0), t0_ns)


def stand_in_report(run: RunData, t0_ns: int) -> dict:
    """The MPC's online stand-in verdict (q2p_mpc_node.standin) over the run: whether the quad
    still stood in for the aircraft at the end, and the intervals it did not; {} without it."""
    stamps = run.status_stamps_ns.get("mpc", [])
    flags = [(t, s.standing_in) for s, t in zip(typed_statuses(run, "mpc"), stamps, strict=True) if s.standing_in is not None]
    if not flags:
        return {}
    intervals, start = [], None
    for t, ok in flags:
        if not ok and start is None:
            start = t
        elif ok and start is not None:
            intervals.append([(start - t0_ns) / metrics.NS_PER_S, (t - t0_ns) / metrics.NS_PER_S])
            start = None
    if start is not None:
        intervals.append([(start - t0_ns) / metrics.NS_PER_S, None])  # not back by the end
    return {"stood_in_at_end": bool(flags[-1][1]), "not_standing_in_intervals_s": intervals}


def compute_report(
    run: RunData,
    scenario: str = "",
    profile: str = "",
    mode: str = "",
    wall_time_s: float | None = None,
    complete: bool = True,
    failure: str | None = None,
    extra: dict | None = None,
) -> dict:
    t0 = int(run.platform.t_ns[0]) if len(run.platform) else 0
    err_t, err = metrics.tracking_error(run.platform, run.target)
    window = mimicry_window_ns(run)
    whole_run_max_m = float(np.max(np.linalg.norm(err, axis=1))) if len(err) else float("nan")
    if window is not None:
        inside = (err_t >= window[0]) & (err_t <= window[1])
        err_t, err = err_t[inside], err[inside]
    report = {
        "scenario": scenario,
        "profile": profile,
        "mode": mode,
        "complete": bool(complete),
        "failure": failure,
        **_timing(run, mode, wall_time_s),
        **metrics.position_metrics(err),
        "error_frame": "NED (x north, y east, z down), platform minus target at the same stamp",
        "tracking_window": "whole run" if window is None else "bridge engaged (OFFBOARD mimicry)",
        "max_position_error_whole_run_m": whole_run_max_m,
        **crash_verdict(run),
    }
    # The quad's nose against the aircraft's (a camera on the quad looks where the
    # aircraft's nose does only where the MPC weighs yaw; unweighted it drifts), in the same window.
    yaw_t, yaw_err = metrics.heading_error_rad(run.platform, run.target)
    if window is not None:
        yaw_err = yaw_err[(yaw_t >= window[0]) & (yaw_t <= window[1])]
    report["heading_error_deg"] = metrics.percentile_stats(np.degrees(np.abs(yaw_err)))
    report.update(
        metrics.saturation(
            run.motor_t_ns, run.motor_values, contract.MOTOR_LOWER, contract.MOTOR_UPPER, t0_ns=t0
        )
    )
    mpc = typed_statuses(run, "mpc")
    report["mpc_solve_ms"] = metrics.percentile_stats([s.solve.solve_time_ms for s in mpc if s.solve is not None])
    # Every node's counts, named alike in every status: the last of each run's statuses.
    counts = {node: [FaultCounts.from_values(v) for v in values] for node, values in run.statuses.items()}
    misses = {node: _last(c, "deadline_misses") for node, c in counts.items()}
    misses = {node: n for node, n in misses.items() if n is not None}
    report["deadline_misses"] = int(sum(misses.values()))
    report["deadline_misses_per_node"] = misses
    steps = int(run.motor_t_ns.size)
    report["control_steps"] = steps
    # The share of control steps whose solve missed its period (the MPC's count; else all nodes').
    report["deadline_miss_fraction"] = (
        float(misses.get("mpc", report["deadline_misses"]) / steps) if steps else float("nan")
    )
    rejected = {node: _last(c, "rejected_total") for node, c in counts.items()}
    report["rejected_messages"] = {node: n for node, n in rejected.items() if n is not None}
    report.update(margin_report(run, err_t, err, t0))
    rescues = _last(mpc, "rescues")
    if rescues is not None:
        report["mpc_rescues"] = rescues
    report.update(stand_in_report(run, t0))
    target = typed_statuses(run, "target_model")
    if target:
        # The target model's last resort (q2p_target_model/reengage.py): the X8 moved to the quad.
        report["target_reengagements"] = target[-1].reengagements
        report["target_last_reengage_s"] = target[-1].last_reengage_s
        # Its shield (q2p_target_model/shield.py): ticks that flew a changed command.
        shield = _last(target, "shield")
        if shield is not None:
            report.update(shield_interventions=shield.interventions, shield_infeasible=shield.infeasible,
                          shield_decisions=shield.decisions, shield_ticks=shield.ticks)
    # A trained policy in the player's slot (q2p_gym.policy_node): the X8's task as the env scores it.
    task = _last(typed_statuses(run, "scenario_player"), "policy")
    if task is not None:
        report["policy"] = task.policy_path
        report["policy_task_return"] = task.task_return
        report["policy_decisions"] = task.decisions
        report["policy_task_terminated"] = task.task_terminated
    report["loop_latency_ms"] = dict(run.loop_latency_ms)
    report["topic_counts"] = dict(run.topic_counts)
    report["unreadable_messages"] = dict(run.unreadable)
    if len(err_t):
        report["tracking_span_s"] = [
            float((err_t[0] - t0) / metrics.NS_PER_S),
            float((err_t[-1] - t0) / metrics.NS_PER_S),
        ]
    if extra:
        report.update(extra)
    return report


# --- output ---------------------------------------------------------------------------------
def json_safe(value):
    """JSON has no NaN or numpy scalars: NaN and inf become null, numpy scalars Python numbers
    (every q2p JSON output: reports, the envelope, the benchmarks)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return f"{value:.4g}"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {_fmt(v)}" for k, v in value.items()) or "none"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]" if value else "none"
    return str(value)


MD_KEYS = (
    "scenario", "profile", "mode", "complete", "failure", "crashed", "crash", "sim_time_s", "wall_time_s",
    "realtime_factor", "tracking_window", "position_mse_m2", "position_rmse_m", "max_position_error_m",
    "max_position_error_whole_run_m",
    "altitude_departure_m", "heading_error_deg", "saturation_fraction", "saturated_time_s", "saturation_intervals_s",
    "margin_min", "margin_warning_time_s", "margin_warning_times_s", "margin_alarms", "margin_false_alarms",
    "margin_missed", "margin_alarm_intervals_s", "error_excursions_s", "mpc_rescues",
    "stood_in_at_end", "not_standing_in_intervals_s", "target_reengagements", "target_last_reengage_s",
    "shield_ticks", "shield_decisions", "shield_interventions", "shield_infeasible",
    "mpc_solve_ms", "deadline_misses", "deadline_misses_per_node", "control_steps",
    "rejected_messages", "unknown_parameters", "loop_latency_ms",
    "policy", "policy_task_return", "policy_decisions", "policy_task_terminated",
    "flight_log",  # the replayed log, its time scale and start check (launch.py)
)


def report_markdown(report: dict) -> str:
    lines = [f"# q2p run: {report.get('scenario', '')}", "", "| metric | value |", "| --- | --- |"]
    for key in MD_KEYS:
        if key in report:
            lines.append(f"| {key} | {_fmt(report[key])} |")
    lines += ["", f"Tracking error frame: {report.get('error_frame', '')}.", ""]
    counts = report.get("topic_counts", {})
    if counts:
        lines += ["| topic | messages |", "| --- | --- |"]
        lines += [f"| {t} | {n} |" for t, n in counts.items()]
    return "\n".join(lines) + "\n"


def write_report(
    out_dir: str | Path, report: dict, run: RunData | None = None, plots: bool = True, events_s=()
) -> dict:
    """Writes report.json, report.md and (given the run) the PNG plots under out_dir/plots."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if plots and run is not None:
        from . import plots as plotting

        try:
            report["plots"] = [
                str(p.relative_to(out_dir)) for p in plotting.plot_run(run, out_dir / "plots", events_s)
            ]
        except Exception as exc:  # a plot must never cost the report
            report["plots_error"] = f"{type(exc).__name__}: {exc}"
    clean = json_safe(report)
    (out_dir / "report.json").write_text(json.dumps(clean, indent=2) + "\n")
    (out_dir / "report.md").write_text(report_markdown(clean))
    return clean


def report_from_bag(out_dir: str | Path, bag_dir: str | Path | None = None, plots: bool = True, **info) -> dict:
    """The whole path: bag -> metrics -> files. `info` goes to compute_report (scenario, mode, ...)."""
    out_dir = Path(out_dir)
    events = info.pop("events_s", ())
    run = load_run(bag_dir or out_dir / "bag", until_ns=info.pop("until_ns", None))
    report = compute_report(run, **info)
    return write_report(out_dir, report, run, plots=plots, events_s=events)


def main(argv: list[str] | None = None) -> int:
    """python -m q2p_bringup.report RUN_DIR: rewrites RUN_DIR's report from RUN_DIR/bag."""
    import argparse

    parser = argparse.ArgumentParser(prog="q2p-report", description=main.__doc__)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--until", type=float, help="only the first UNTIL seconds of stamps")
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args(argv)
    previous = {}
    if (args.run_dir / "report.json").is_file():
        previous = json.loads((args.run_dir / "report.json").read_text())
    info = {k: previous[k] for k in ("scenario", "profile", "mode", "wall_time_s", "complete", "failure") if k in previous}
    run = load_run(args.run_dir / "bag", until_ns=int(args.until * metrics.NS_PER_S) if args.until else None)
    rep = compute_report(run, **info)
    for key, value in previous.items():  # what only the launcher knew (exit codes, domain, ...)
        rep.setdefault(key, value)
    rep = write_report(args.run_dir, rep, run, plots=not args.no_plots)
    print(report_markdown(rep))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
