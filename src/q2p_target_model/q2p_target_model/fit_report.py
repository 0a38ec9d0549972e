"""How well a flight-log reference fits its log, and how physical it is (no ROS):
python -m q2p_target_model.fit_report ALFA_DIR [--end-s 116]

Prints, for the smoothing fit and the former Hermite spline: RMS residual against the raw
positions and the raw (19 Hz) velocities, RMS and max horizontal acceleration, and how far the
reference's lateral acceleration is from g tan(bank) of the logged roll (an independent stream: in a
coordinated, level turn the two are equal).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from q2p_msgs_py import frames

from .flight_log import ALFA_POWERED_END_S, FlightLogTrajectory, _read_columns, read_alfa


def fit_figures(traj: FlightLogTrajectory, roll_time_s: np.ndarray, roll_rad: np.ndarray,
                t0_s: float = 0.5, t1_s: float = ALFA_POWERED_END_S) -> dict:
    log = traj.log
    p_raw = frames.enu_to_ned_position(log.position_enu_m)
    if log.stream_time_s is not None:
        t_v, v_raw = log.stream_time_s, frames.enu_to_ned_position(log.stream_velocity_enu_mps)
    else:
        t_v, v_raw = log.time_s, frames.enu_to_ned_position(log.velocity_enu_mps)
    lag_s = traj.noise.velocity_lag_s if traj.noise is not None else 0.0
    keep_p = (log.time_s >= t0_s) & (log.time_s <= t1_s)
    keep_v = (t_v - lag_s >= t0_s) & (t_v - lag_s <= t1_s)
    spline = traj._spline
    r_p = spline(log.time_s[keep_p]) - p_raw[keep_p]
    r_v = spline.derivative(1)(t_v[keep_v] - lag_s) - v_raw[keep_v]
    t = np.arange(t0_s, t1_s, 0.01)
    v = spline.derivative(1)(t)
    a = spline.derivative(2)(t)
    a_h = np.hypot(a[:, 0], a[:, 1])
    v_h = np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-6)
    a_lateral = (v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / v_h  # + to the right (NED)
    a_bank = frames.G_MPS2 * np.tan(np.interp(t, roll_time_s, roll_rad))
    rms = lambda x, axis=None: np.sqrt(np.mean(np.square(x), axis=axis))  # noqa: E731
    return {
        "position_residual_rms_m": rms(r_p, 0),
        "velocity_residual_rms_mps": rms(r_v, 0),
        "horizontal_accel_rms_mps2": float(rms(a_h)),
        "horizontal_accel_max_mps2": float(a_h.max()),
        "lateral_accel_minus_g_tan_bank_rms_mps2": float(rms(a_lateral - a_bank)),
        "g_tan_bank_rms_mps2": float(rms(a_bank)),
        "g_tan_bank_max_mps2": float(np.abs(a_bank).max()),
    }


def alfa_roll(alfa_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """The ALFA nav_info roll (19 Hz, degrees, + right wing down) on the odometry clock, in rad."""
    t0_ns = _read_columns(alfa_dir / "mavros-local_position-odom.csv", ["field.header.stamp"]).min()
    raw = _read_columns(alfa_dir / "mavros-nav_info-roll.csv", ["field.header.stamp", "field.measured"])
    return (raw[:, 0] - t0_ns) * 1e-9, np.radians(raw[:, 1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("alfa_dir")
    parser.add_argument("--end-s", type=float, default=ALFA_POWERED_END_S)
    args = parser.parse_args(argv)
    alfa_dir = Path(args.alfa_dir)
    log = read_alfa(alfa_dir)
    roll_t, roll = alfa_roll(alfa_dir)
    for fit in FlightLogTrajectory.FITS:
        traj = FlightLogTrajectory(log, 0.0, args.end_s, fit=fit)
        if traj.noise is not None:
            n = traj.noise
            print(f"noise estimate (NED): position sigma {np.round(n.position_sigma_m, 3)} m, velocity sigma "
                  f"{np.round(n.velocity_sigma_mps, 3)} m/s, velocity stream lag {n.velocity_lag_s:+.3f} s")
        figures = fit_figures(traj, roll_t, roll, 0.5, args.end_s)
        print(f"{fit}:")
        for key, value in figures.items():
            print(f"  {key:42s} {np.round(value, 3)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
