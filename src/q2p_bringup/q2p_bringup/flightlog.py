"""q2p-flightlog: real flight logs straight in (PX4 ULog, ArduPilot DataFlash, ALFA, the q2p CSV).

    q2p-flightlog convert LOG OUT.csv [--format F] [--repair] [--start S] [--end S]
    q2p-flightlog inspect LOG [--format F] [--repair] [--plot OUT.png]
    q2p-flightlog check LOG [--format F] [--repair] [--vehicle FILE] [--max-tilt RAD]

convert writes the q2p flight-log CSV the target_model replays (`source: flight_log`,
`flight_log_format: q2p_csv`), every repair in its comment lines. inspect prints the duration, the
speeds, the climb and turn rates, the airborne part and the gaps, and draws them (PNG). check
compares the airborne part with the platform's envelope: the ground speed against the top level
speed at the MPC's tilt bound, the climb rate against the top climb at that speed (the same
numbers as the launcher's start-time check of a JSBSim target, q2p_vehicle.steady); exit 0 when
every sample is within, 1 otherwise (with the numbers). A log with a defect is refused (exit 2,
the defect named) unless --repair does what q2p_target_model.log_import documents.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import config as cfg

AIRBORNE_MPS = 5.0  # ground speed above which a fixed-wing log is flying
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


def _airborne(log, speed):
    flying = np.flatnonzero(speed > AIRBORNE_MPS)
    return None if len(flying) == 0 else (int(flying[0]), int(flying[-1]))


def summarize(log) -> Summary:
    speed, climb, turn = _rates(log)
    air = _airborne(log, speed)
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


def plot(log, path: Path, title: str) -> Path:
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
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


@dataclass
class EnvelopeCheck:
    top_speed_mps: float
    max_speed_mps: float
    max_speed_at_s: float
    beyond_speed_s: float  # time spent faster than the top speed
    worst_climb_excess_mps: float  # max over samples of climb - top climb at that speed (<= 0: within)
    worst_climb_at_s: float

    @property
    def ok(self) -> bool:
        return self.beyond_speed_s == 0.0 and self.worst_climb_excess_mps <= 0.0


def check_envelope(log, vehicle_file: Path, max_tilt_rad: float) -> EnvelopeCheck:
    from q2p_vehicle.params import QuadParams
    from q2p_vehicle.steady import top_climb_mps, top_speed_mps

    params = QuadParams.from_yaml(vehicle_file)
    speed, climb, _ = _rates(log)
    air = _airborne(log, speed) or (0, len(speed) - 1)
    sl = slice(air[0], air[1] + 1)
    t, speed, climb = log.time_s[sl], speed[sl], climb[sl]
    top = top_speed_mps(params, max_tilt_rad)
    beyond = speed > top
    dt = np.diff(t, append=t[-1])
    excess = np.full(len(t), -math.inf)
    grid = np.linspace(0.0, top, 25)  # top climb over speed, interpolated (it is smooth)
    top_climbs = np.array([top_climb_mps(params, max_tilt_rad, s) for s in grid])
    within = ~beyond
    excess[within] = climb[within] - np.interp(speed[within], grid, top_climbs)
    worst = int(np.argmax(excess))
    return EnvelopeCheck(top, float(speed.max()), float(t[int(np.argmax(speed))]), float(dt[beyond].sum()),
                         float(excess[worst]), float(t[worst]))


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
    from q2p_target_model.flight_log import write_q2p_csv
    from q2p_target_model.log_import import FORMATS, LogError

    parser = argparse.ArgumentParser(prog="q2p-flightlog", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("convert", "inspect", "check"):
        p = sub.add_parser(name)
        p.add_argument("log", type=Path, help="a .ulg, .bin, .csv file or an ALFA directory")
        if name == "convert":
            p.add_argument("out", type=Path, help="the q2p CSV to write")
            p.add_argument("--start", type=float, help="drop samples before this log time [s]")
            p.add_argument("--end", type=float, help="drop samples after this log time [s]")
        p.add_argument("--format", choices=FORMATS, help="default: from the name")
        p.add_argument("--repair", action="store_true", help="repair what can be (q2p_target_model.log_import)")
        if name == "inspect":
            p.add_argument("--plot", type=Path, help="PNG to write (default runs/flightlog/<log>_inspect.png)")
        if name == "check":
            p.add_argument("--vehicle", type=Path, help="the platform's vehicle file (default config/vehicles/quad_2kg_tw2.yaml)")
            p.add_argument("--max-tilt", type=float, default=0.8, help="the MPC's tilt bound [rad] (mpc.max_tilt_rad)")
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
    if args.command == "inspect":
        summary = summarize(log)
        for line in summary.lines():
            print(line)
        path = plot(log, args.plot or _default_plot_path(args.log), args.log.name)
        print(f"plot           {path}")
        return EXIT_OK
    vehicle = args.vehicle or (cfg.config_dir() / "vehicles" / "quad_2kg_tw2.yaml")
    result = check_envelope(log, vehicle, args.max_tilt)
    print(f"platform       {vehicle.name}, tilt bound {args.max_tilt:g} rad: top level speed {result.top_speed_mps:.1f} m/s")
    print(f"log            max ground speed {result.max_speed_mps:.1f} m/s at {result.max_speed_at_s:.1f} s; "
          f"{result.beyond_speed_s:.2f} s faster than the platform")
    print(f"climb          worst {result.worst_climb_excess_mps:+.2f} m/s against the platform's top climb at that "
          f"speed (at {result.worst_climb_at_s:.1f} s; <= 0: within)")
    print("verdict        " + ("within the platform's envelope" if result.ok else "BEYOND the platform's envelope"))
    return EXIT_OK if result.ok else EXIT_BEYOND


if __name__ == "__main__":
    sys.exit(main())
