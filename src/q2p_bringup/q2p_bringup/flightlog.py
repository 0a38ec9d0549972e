"""q2p-flightlog: real flight logs straight in (PX4 ULog, ArduPilot DataFlash, MAVLink .tlog, ALFA,
the q2p CSV).

    q2p-flightlog convert LOG OUT.csv [--format F] [--repair] [--start S] [--end S]
    q2p-flightlog inspect LOG [--format F] [--repair] [--plot OUT.png] [--vehicle FILE] [--max-tilt RAD]
    q2p-flightlog check LOG [--format F] [--repair] [--vehicle FILE] [--max-tilt RAD] [--time-scale S]

convert writes the q2p flight-log CSV the target_model replays (`source: flight_log`,
`flight_log_format: q2p_csv`), every repair in its comment lines. inspect prints the duration, the
speeds, the climb and turn rates, the airborne part and the gaps, and draws them (PNG), shading
where the log is beyond the platform. check judges the airborne part against the platform
(q2p_bringup.log_envelope, the launcher's start check of a flight-log target alike): top speed and
climb (q2p_vehicle.steady), the thrust, tilt and body rate the mimicry margin judges a reference
by (q2p_vehicle.feasibility) and the downward acceleration against g; per criterion the share of
the airborne time beyond and the worst episodes, the smallest replay time scale
(`flight_log_time_scale`) at which all are within, and the verdict: exit 0 within, 1 beyond.
--time-scale S judges the log as replayed at S. A log with a defect is refused (exit 2, the defect
named) unless --repair does what q2p_target_model.log_import documents.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import config as cfg
from . import log_envelope
from .log_envelope import AIRBORNE_MPS

EXIT_OK, EXIT_BEYOND, EXIT_BAD_LOG = 0, 1, 2


@dataclass
class Summary:
    samples: int
    duration_s: float
    speed_mps: tuple[float, float, float]  # min, median, max ground speed
    climb_mps: tuple[float, float]  # max descent (negative), max climb
    turn_rate_dps: float  # max |heading rate| while airborne
    airborne_s: tuple[float, float] | None
    gaps_s: list[tuple[float, float]]  # (time, length) of spacings > 3x the median
    has_attitude: bool

    def lines(self) -> list[str]:
        air = "none" if self.airborne_s is None else f"{self.airborne_s[0]:.1f}-{self.airborne_s[1]:.1f} s"
        gaps = ", ".join(f"{g:.2f} s at {t:.1f} s" for t, g in self.gaps_s[:5]) or "none"
        return [
            f"samples        {self.samples} over {self.duration_s:.2f} s",
            f"ground speed   min {self.speed_mps[0]:.2f}, median {self.speed_mps[1]:.2f}, max {self.speed_mps[2]:.2f} m/s",
            f"climb rate     {self.climb_mps[0]:.2f} .. {self.climb_mps[1]:.2f} m/s",
            f"turn rate      max {self.turn_rate_dps:.1f} deg/s (airborne)",
            f"airborne       {air} (ground speed > {AIRBORNE_MPS:g} m/s)",
            f"gaps           {gaps}",
            f"attitude       {'logged' if self.has_attitude else 'none: from the velocity (GPS only)'}",
        ]


def _rates(log):
    v = log.velocity_enu_mps
    speed = np.hypot(v[:, 0], v[:, 1])
    heading = np.unwrap(np.arctan2(v[:, 0], v[:, 1]))  # compass, from the ENU velocity
    turn = np.gradient(heading, log.time_s) if len(log.time_s) > 2 else np.zeros_like(speed)
    return speed, v[:, 2], turn


def summarize(log) -> Summary:
    speed, climb, turn = _rates(log)
    air = log_envelope.airborne_span(speed)
    dt = np.diff(log.time_s)
    median = float(np.median(dt)) if len(dt) else 0.0
    gaps = [(float(log.time_s[i]), float(dt[i])) for i in np.flatnonzero(dt > 3.0 * median)] if len(dt) else []
    turn_air = turn[air[0]:air[1] + 1] if air else turn
    return Summary(
        len(log.time_s), log.duration_s, (float(speed.min()), float(np.median(speed)), float(speed.max())),
        (float(climb.min()), float(climb.max())), float(np.degrees(np.abs(turn_air).max())),
        None if air is None else (float(log.time_s[air[0]]), float(log.time_s[air[1]])), gaps,
        log.q_enu_flu_wxyz is not None,
    )


def plot(log, path: Path, title: str, beyond_spans=()) -> Path:
    """beyond_spans: (start, end, criterion) log times where the log is beyond the platform, shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    speed, climb, turn = _rates(log)
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    p = log.position_enu_m
    ax[0, 0].plot(p[:, 0], p[:, 1])
    ax[0, 0].set(xlabel="east [m]", ylabel="north [m]", title="track", aspect="equal")
    ax[0, 1].plot(log.time_s, p[:, 2])
    ax[0, 1].set(xlabel="t [s]", ylabel="up [m]", title="altitude")
    ax[1, 0].plot(log.time_s, speed, label="ground speed")
    ax[1, 0].plot(log.time_s, climb, label="climb rate")
    ax[1, 0].axhline(AIRBORNE_MPS, color="grey", lw=0.5, ls="--")
    ax[1, 0].set(xlabel="t [s]", ylabel="[m/s]", title="speeds")
    ax[1, 0].legend()
    ax[1, 1].plot(log.time_s, np.degrees(turn))
    ax[1, 1].set(xlabel="t [s]", ylabel="[deg/s]", title="turn rate")
    colours = dict(zip(log_envelope.CRITERIA, ("C3", "C1", "C4", "C5", "C6", "C9"), strict=True))
    seen: set[str] = set()
    for start, end, name in beyond_spans:
        for a in (ax[0, 1], ax[1, 0], ax[1, 1]):
            # A single-sample episode still shows: at least a visible sliver.
            a.axvspan(start, max(end, start + 0.002 * log.duration_s), color=colours[name], alpha=0.25,
                      label=None if name in seen or a is not ax[1, 1] else f"beyond: {name}")
        seen.add(name)
    if seen:
        ax[1, 1].legend(fontsize="small")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _vehicle(args):
    from q2p_vehicle.params import QuadParams

    vehicle = args.vehicle or (cfg.config_dir() / "vehicles" / "quad_2kg_tw2.yaml")
    return vehicle, QuadParams.from_yaml(vehicle)


def _time_scale(text: str) -> float:
    try:
        return log_envelope.check_time_scale(float(text), "--time-scale")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def check_lines(judged, vehicle_name: str, params, max_tilt_rad: float, scale_within: float | None) -> list[str]:
    """What `check` prints about a judgement (log_envelope.judge_log)."""
    from q2p_vehicle import feasibility

    limits = feasibility.Limits.of_vehicle(params.mass_kg, params.max_thrust_per_motor_n, params.gravity_mps2)
    grid = "resampled uniformly" if judged.resampled else "its own samples"
    air = ("never airborne: the whole log" if judged.airborne_s is None
           else f"airborne {judged.airborne_s[0]:.1f}-{judged.airborne_s[1]:.1f} s (log time)")
    lines = [
        f"platform       {vehicle_name}, tilt bound {max_tilt_rad:g} rad: top level speed {judged.top_speed_mps:.1f} m/s; "
        f"thrust-to-weight {params.thrust_to_weight:.2f}, thrust tilt {math.degrees(limits.tilt_bound_rad):.0f} deg, "
        f"body rate {math.degrees(limits.body_rate_max_radps):.0f} deg/s",
        f"replay         time scale {judged.time_scale:g} (1: as recorded); {air}, {grid} every "
        f"{judged.spacing_s:.3f} s, accelerations over {judged.window_s:.3g} s",
        f"log            max ground speed {judged.max_speed_mps:.1f} m/s at {judged.max_speed_at_s:.1f} s; "
        f"{judged.faster_s:.2f} s faster than the platform",
    ]
    for c in judged.criteria.values():
        lines.append(c.line())
        lines += c.episode_lines()
    lines.append(f"time scale     within from {log_envelope.scale_text(scale_within)} "
                 f"(the smallest of {', '.join(f'{s:g}' for s in log_envelope.TIME_SCALES)}; "
                 "target_model.flight_log_time_scale)")
    first = judged.first_beyond()
    if first is None:
        lines.append("verdict        within the platform's envelope")
    else:
        lines.append(f"verdict        BEYOND the platform's envelope: first at {log_envelope.describe(*first, judged)}")
    return lines


def _default_plot_path(log_path: Path) -> Path:
    repo = cfg.source_repo()
    base = (repo / "runs") if repo is not None else Path.cwd() / "runs"
    return base / "flightlog" / f"{log_path.name.replace('.', '_')}_inspect.png"


def _load(args):
    from q2p_target_model.log_import import import_log

    log, findings = import_log(args.log, args.format, args.repair)
    for finding in findings:
        print(f"q2p-flightlog: {finding}")
    return log, findings


def main(argv: list[str] | None = None) -> int:
    from q2p_mpc_node.config import MpcConfig
    from q2p_target_model.flight_log import write_q2p_csv
    from q2p_target_model.log_import import FORMATS, LogError

    max_tilt = MpcConfig().max_tilt_rad
    parser = argparse.ArgumentParser(prog="q2p-flightlog", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("convert", "inspect", "check"):
        p = sub.add_parser(name)
        p.add_argument("log", type=Path, help="a .ulg, .bin, .tlog, .csv file or an ALFA directory")
        if name == "convert":
            p.add_argument("out", type=Path, help="the q2p CSV to write")
            p.add_argument("--start", type=float, help="drop samples before this log time [s]")
            p.add_argument("--end", type=float, help="drop samples after this log time [s]")
        p.add_argument("--format", choices=FORMATS, help="default: from the name (a tlog also from its content)")
        p.add_argument("--repair", action="store_true", help="repair what can be (q2p_target_model.log_import)")
        if name == "inspect":
            p.add_argument("--plot", type=Path, help="PNG to write (default runs/flightlog/<log>_inspect.png)")
        if name in ("inspect", "check"):
            p.add_argument("--vehicle", type=Path, help="the platform's vehicle file (default config/vehicles/quad_2kg_tw2.yaml)")
            p.add_argument("--max-tilt", type=float, default=max_tilt, help="the MPC's tilt bound [rad] (mpc.max_tilt_rad)")
            p.add_argument("--time-scale", type=_time_scale, default=1.0,
                           help="judge the log as replayed at this time scale (2: half speed; flight_log_time_scale)")
    args = parser.parse_args(argv)
    try:
        log, findings = _load(args)
    except (LogError, OSError) as exc:
        print(f"q2p-flightlog: {exc}", file=sys.stderr)
        return EXIT_BAD_LOG
    if args.command == "convert":
        from q2p_target_model.flight_log import FlightLog

        keep = np.ones(len(log.time_s), dtype=bool)
        if args.start is not None:
            keep &= log.time_s >= args.start
        if args.end is not None:
            keep &= log.time_s <= args.end
        log = FlightLog(log.time_s[keep], log.position_enu_m[keep], log.velocity_enu_mps[keep],
                        None if log.q_enu_flu_wxyz is None else log.q_enu_flu_wxyz[keep])
        comment = "\n".join([f"converted by q2p-flightlog from {args.log.name}", *(str(f) for f in findings)])
        write_q2p_csv(log, args.out, comment=comment)
        print(f"q2p-flightlog: {len(log.time_s)} samples, {log.duration_s:.2f} s -> {args.out}")
        return EXIT_OK
    vehicle, params = _vehicle(args)
    judged = log_envelope.judge_log(log, params, args.max_tilt, args.time_scale)
    if args.command == "inspect":
        summary = summarize(log)
        for line in summary.lines():
            print(line)
        spans = judged.spans() if judged is not None else []
        path = plot(log, args.plot or _default_plot_path(args.log), args.log.name, spans)
        print(f"plot           {path}" + (f" (shaded: beyond {vehicle.name} at time scale {args.time_scale:g})"
                                          if spans else ""))
        return EXIT_OK
    scale = log_envelope.within_scale(log, params, args.max_tilt)
    for line in check_lines(judged, vehicle.name, params, args.max_tilt, scale):
        print(line)
    return EXIT_OK if judged.ok else EXIT_BEYOND


if __name__ == "__main__":
    sys.exit(main())
