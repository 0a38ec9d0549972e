"""A recorded flight as the target (no ROS): the plain q2p CSV format, the ALFA converter, and a
smooth 12-state trajectory built from positions and velocities.

q2p flight-log CSV (``flight_log_format: q2p_csv``), one row per sample, header names exact, any
column order, lines starting with ``#`` are comments:

    time_s                        seconds, strictly increasing (any origin)
    east_m, north_m, up_m         position in the ENU map frame
    v_east_mps, v_north_mps, v_up_mps   world velocity, ENU
    optional velocity-only rows: position (and attitude) cells empty, e.g. a GPS velocity faster
      than the positions; they form a velocity stream of their own (times strictly increasing
      among them) that the smoothing fit uses in place of the full rows' velocities
    optional attitude, either
      qw, qx, qy, qz              quaternion body FLU -> map ENU (REP-103, as in nav_msgs/Odometry)
    or
      roll_rad, pitch_rad, yaw_rad   ZYX Euler angles of body FLU in ENU (yaw 0 = east, CCW positive)

Without attitude columns, attitude comes from the velocity: heading along the ground track, pitch =
the flight path angle, roll = the coordinated-turn bank atan(V * turn rate / g).

The smooth reference (``fit="smooth"``, the default): a weighted least-squares quintic B-spline
through BOTH the positions and the velocities (q2p_target_model.log_fit: noise levels and the
velocity stream's time offset estimated from the data, a slow velocity bias fitted alongside), so
samples that disagree are averaged instead of being joined by wiggles. ``fit="hermite"`` is the
former reference: a cubic Hermite spline through the positions with the velocities as slopes (C1,
exact at every sample; on ALFA ~1.8 g RMS horizontal acceleration, the airplane's own g tan(bank) is
0.43 g RMS). Velocities come from the spline's derivative, attitude by slerp of the logged attitude
(or from the velocity as above), body velocities and body rates from those. States are the cores'
NED/FRD 12-states.

ALFA (``flight_log_format: alfa``, a directory of the CMU ALFA dataset's per-topic CSVs):
mavros-local_position-odom.csv gives 4 Hz ENU positions and the ENU/FLU attitude quaternion (its
twist is body FLU and is not used); mavros-nav_info-velocity.csv gives 19 Hz measured NED velocities,
interpolated linearly to the position times for the per-row velocity, and kept whole as the velocity
stream the smoothing fit uses. Time 0 is the first odometry stamp; the
carbonZ 2018-07-18-15-53-31 flight is powered from 0 to 116 s (engine failure after that). It ships
in the repository's data/ folder, each file gzip-compressed.

Every data file here is read through `open_data_file`: `X.csv` is read from X.csv, or from
X.csv.gz when only the compressed file is there, with the same result.
"""

from __future__ import annotations

import csv
import gzip
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from q2p_msgs_py import frames

from . import log_fit

POSITION_COLUMNS = ("east_m", "north_m", "up_m")
VELOCITY_COLUMNS = ("v_east_mps", "v_north_mps", "v_up_mps")
QUAT_COLUMNS = ("qw", "qx", "qy", "qz")
EULER_COLUMNS = ("roll_rad", "pitch_rad", "yaw_rad")
ALFA_POWERED_END_S = 116.0


@dataclass
class FlightLog:
    """Samples of a flight in ENU: time_s (n,), position_enu_m (n, 3), velocity_enu_mps (n, 3),
    and optionally q_enu_flu_wxyz (n, 4), body FLU -> ENU; optionally a denser velocity stream of
    its own clock, stream_time_s (m,) and stream_velocity_enu_mps (m, 3), that the smoothing fit
    uses in place of the per-row velocities (ALFA: 19 Hz against 4 Hz positions)."""

    time_s: np.ndarray
    position_enu_m: np.ndarray
    velocity_enu_mps: np.ndarray
    q_enu_flu_wxyz: np.ndarray | None = None
    stream_time_s: np.ndarray | None = None
    stream_velocity_enu_mps: np.ndarray | None = None

    def __post_init__(self):
        self.time_s = np.asarray(self.time_s, dtype=float)
        self.position_enu_m = np.asarray(self.position_enu_m, dtype=float).reshape(-1, 3)
        self.velocity_enu_mps = np.asarray(self.velocity_enu_mps, dtype=float).reshape(-1, 3)
        n = len(self.time_s)
        if n < 2:
            raise ValueError("a flight log needs at least 2 samples")
        if len(self.position_enu_m) != n or len(self.velocity_enu_mps) != n:
            raise ValueError("time, position and velocity must have the same number of samples")
        if np.any(np.diff(self.time_s) <= 0.0):
            i = int(np.argmax(np.diff(self.time_s) <= 0.0)) + 1
            raise ValueError(f"time_s must increase strictly (sample {i}: {self.time_s[i]})")
        arrays = [self.time_s, self.position_enu_m, self.velocity_enu_mps]
        if self.q_enu_flu_wxyz is not None:
            self.q_enu_flu_wxyz = np.asarray(self.q_enu_flu_wxyz, dtype=float).reshape(n, 4)
            norms = np.linalg.norm(self.q_enu_flu_wxyz, axis=1)
            if np.any(np.abs(norms - 1.0) > 0.1):
                raise ValueError("attitude quaternions must be unit quaternions")
            self.q_enu_flu_wxyz = self.q_enu_flu_wxyz / norms[:, None]
            arrays.append(self.q_enu_flu_wxyz)
        if (self.stream_time_s is None) != (self.stream_velocity_enu_mps is None):
            raise ValueError("a velocity stream needs both its times and its velocities")
        if self.stream_time_s is not None:
            self.stream_time_s = np.asarray(self.stream_time_s, dtype=float)
            self.stream_velocity_enu_mps = np.asarray(self.stream_velocity_enu_mps, dtype=float).reshape(-1, 3)
            if len(self.stream_time_s) != len(self.stream_velocity_enu_mps) or len(self.stream_time_s) < 3:
                raise ValueError("the velocity stream needs >= 3 samples, as many times as velocities")
            if np.any(np.diff(self.stream_time_s) <= 0.0):
                raise ValueError("the velocity stream's times must increase strictly")
            arrays += [self.stream_time_s, self.stream_velocity_enu_mps]
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise ValueError("flight log values must be finite")

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    def until(self, end_s: float) -> FlightLog:
        """The samples (of both streams) at or before end_s."""
        keep = self.time_s <= end_s
        stream_t = stream_v = None
        if self.stream_time_s is not None:
            keep_v = self.stream_time_s <= end_s
            stream_t, stream_v = self.stream_time_s[keep_v], self.stream_velocity_enu_mps[keep_v]
        return FlightLog(self.time_s[keep], self.position_enu_m[keep], self.velocity_enu_mps[keep],
                         None if self.q_enu_flu_wxyz is None else self.q_enu_flu_wxyz[keep], stream_t, stream_v)


# --- data files ------------------------------------------------------------------------------
GZIP_SUFFIX = ".gz"


def open_data_file(path):
    """A text handle (csv-ready: newline="") on the data file `path`, plain or gzip-compressed:
    X.csv.gz is decompressed; X.csv is X.csv if it exists, else X.csv.gz (the repository ships
    its logs compressed; a user's own may be either)."""
    path = Path(path)
    if path.suffix != GZIP_SUFFIX and not path.exists():
        packed = path.with_name(path.name + GZIP_SUFFIX)
        if packed.exists():
            path = packed
        else:
            raise FileNotFoundError(f"no data file {path} (nor {packed.name})")
    if path.suffix == GZIP_SUFFIX:
        return gzip.open(path, "rt", newline="", encoding="utf-8")
    return open(path, newline="", encoding="utf-8")


# --- q2p CSV --------------------------------------------------------------------------------
def read_q2p_csv(path) -> FlightLog:
    path = Path(path)
    with open_data_file(path) as handle:
        text = handle.read()
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.reader(lines)
    header = [h.strip() for h in next(reader)]
    # An empty cell is NaN here: only velocity-only rows may have them (checked below).
    rows = np.array([[float(v) if v.strip() else np.nan for v in row] for row in reader])
    if rows.ndim != 2 or rows.shape[1] != len(header):
        raise ValueError(f"{path}: every row needs {len(header)} values")
    col = {name: i for i, name in enumerate(header)}
    missing = {"time_s", *POSITION_COLUMNS, *VELOCITY_COLUMNS} - set(col)
    if missing:
        raise ValueError(f"{path}: missing columns {sorted(missing)}")
    pick = lambda names, where: rows[where][:, [col[n] for n in names]]  # noqa: E731
    velocity_only = np.all(np.isnan(pick(POSITION_COLUMNS, slice(None))), axis=1)
    full = ~velocity_only
    q = None
    if set(QUAT_COLUMNS) <= set(col):
        q = pick(QUAT_COLUMNS, full)
    elif set(EULER_COLUMNS) <= set(col):
        e = pick(EULER_COLUMNS, full)
        # Euler in ENU/FLU -> quaternion body FLU -> ENU via the NED/FRD form of the contract.
        roll, pitch, yaw = frames.euler_enu_flu_to_ned_frd(e[:, 0], e[:, 1], e[:, 2])
        q = frames.quat_ned_frd_to_enu_flu(frames.euler_to_quat_wxyz(roll, pitch, yaw))
    stream_t = stream_v = None
    if np.any(velocity_only):
        stream_t, stream_v = rows[velocity_only, col["time_s"]], pick(VELOCITY_COLUMNS, velocity_only)
    return FlightLog(rows[full, col["time_s"]], pick(POSITION_COLUMNS, full), pick(VELOCITY_COLUMNS, full), q,
                     stream_t, stream_v)


def write_q2p_csv(log: FlightLog, path, comment: str = "") -> None:
    """Writes the log; its velocity stream (if any) as velocity-only rows, merged in time order."""
    header = ["time_s", *POSITION_COLUMNS, *VELOCITY_COLUMNS]
    columns = [log.time_s[:, None], log.position_enu_m, log.velocity_enu_mps]
    if log.q_enu_flu_wxyz is not None:
        header += list(QUAT_COLUMNS)
        columns.append(log.q_enu_flu_wxyz)
    data = np.hstack(columns)
    if log.stream_time_s is not None:
        stream = np.full((len(log.stream_time_s), data.shape[1]), np.nan)
        stream[:, 0], stream[:, 4:7] = log.stream_time_s, log.stream_velocity_enu_mps
        data = np.vstack([data, stream])
        data = data[np.argsort(data[:, 0], kind="stable")]
    with open(path, "w", newline="") as handle:
        handle.write("# q2p flight log: ENU map frame, SI units (q2p_target_model.flight_log)\n")
        for line in comment.splitlines():
            handle.write(f"# {line}\n")
        writer = csv.writer(handle)
        writer.writerow(header)
        for row in data:
            writer.writerow(["" if np.isnan(v) else f"{v:.9g}" for v in row])


# --- ALFA -----------------------------------------------------------------------------------
def _read_columns(path: Path, names) -> np.ndarray:
    """The named columns of a CSV data file (plain or .gz, see open_data_file) as floats."""
    with open_data_file(path) as handle:
        reader = csv.reader(handle)
        header = next(reader)
        index = [header.index(n) for n in names]
        return np.array([[float(row[i]) for i in index] for row in reader])


def read_alfa(directory) -> FlightLog:
    """The ALFA sequence in `directory` through the q2p format (see the module doc)."""
    directory = Path(directory)
    odom = _read_columns(
        directory / "mavros-local_position-odom.csv",
        [
            "field.header.stamp",
            "field.pose.pose.position.x",
            "field.pose.pose.position.y",
            "field.pose.pose.position.z",
            "field.pose.pose.orientation.w",
            "field.pose.pose.orientation.x",
            "field.pose.pose.orientation.y",
            "field.pose.pose.orientation.z",
        ],
    )
    vel = _read_columns(
        directory / "mavros-nav_info-velocity.csv",
        ["field.header.stamp", "field.meas_x", "field.meas_y", "field.meas_z"],
    )
    odom = odom[np.argsort(odom[:, 0], kind="stable")]
    vel = vel[np.argsort(vel[:, 0], kind="stable")]
    # Drop repeated stamps (a log can hold the same message twice).
    odom = odom[np.concatenate([[True], np.diff(odom[:, 0]) > 0])]
    vel = vel[np.concatenate([[True], np.diff(vel[:, 0]) > 0])]
    t0_ns = odom[0, 0]
    t_s = (odom[:, 0] - t0_ns) * 1e-9
    t_vel_s = (vel[:, 0] - t0_ns) * 1e-9
    v_ned = np.stack([np.interp(t_s, t_vel_s, vel[:, i]) for i in (1, 2, 3)], axis=1)
    q = odom[:, 4:8]
    q = np.where(q[:, :1] < 0.0, -q, q)
    return FlightLog(t_s, odom[:, 1:4], frames.ned_to_enu_position(v_ned), q,
                     t_vel_s, frames.ned_to_enu_position(vel[:, 1:4]))


def load_flight_log(path, log_format: str = "q2p_csv") -> FlightLog:
    if log_format == "q2p_csv":
        return read_q2p_csv(path)
    if log_format == "alfa":
        return read_alfa(path)
    if log_format in ("ulog", "dataflash", "tlog"):  # real logs, checked (log_import: a defect is refused)
        from .log_import import import_log

        return import_log(path, log_format)[0]
    raise ValueError(f"unknown flight log format {log_format!r} (q2p_csv, alfa, ulog, dataflash or tlog)")


# --- the smooth trajectory ------------------------------------------------------------------
@dataclass(frozen=True)
class Placement:
    """Where the log is flown: the log's position at `anchor_time_s` goes to `position_ned_m`, and
    the whole flight is turned about the vertical by `yaw_offset_rad` (the mimicry frame)."""

    anchor_time_s: float = 0.0
    position_ned_m: np.ndarray | None = None  # None: the log's own positions
    yaw_offset_rad: float = 0.0


class FlightLogTrajectory:
    """12-states NED/FRD of a logged flight at any time within [start_s, end_s] of the replay's clock.

    time_scale S replays it slower (S > 1) or faster: replay time start_s + S (t - start_s) flies
    log time t, velocities / S, accelerations / S^2, body rates / S (the path is the log's). start_s
    is the log's time (the same on both clocks), end_s the replay's; S = 1: the log's own clock. The
    fit is made on the log's clock, so every scale replays the same path."""

    FITS = ("smooth", "hermite")

    def __init__(self, log: FlightLog, start_s: float | None = None, end_s: float | None = None,
                 attitude: str = "data", rate_step_s: float = 0.01, fit: str = "smooth", time_scale: float = 1.0):
        if attitude not in ("data", "velocity"):
            raise ValueError("attitude must be 'data' or 'velocity'")
        if fit not in self.FITS:
            raise ValueError(f"fit must be one of {self.FITS}")
        scale = float(time_scale)
        if not np.isfinite(scale) or scale <= 0.0:
            raise ValueError(f"time_scale = {time_scale!r} must be a finite number > 0 (1: as recorded, 2: half speed)")
        self.time_scale = scale
        if attitude == "data" and log.q_enu_flu_wxyz is None:
            attitude = "velocity"
        self.log = log
        self.attitude = attitude
        self.start_s = float(log.time_s[0] if start_s is None else max(start_s, log.time_s[0]))
        self.log_end_s = float(log.time_s[-1] if end_s is None else min(end_s, log.time_s[-1]))
        if self.log_end_s <= self.start_s:
            raise ValueError(f"empty flight-log window [{self.start_s}, {self.log_end_s}] s")
        self.end_s = self.start_s + scale * (self.log_end_s - self.start_s)
        p_ned = frames.enu_to_ned_position(log.position_enu_m)
        v_ned = frames.enu_to_ned_position(log.velocity_enu_mps)
        self.fit = fit if len(log.time_s) >= log_fit.MIN_SAMPLES else "hermite"
        self.noise: log_fit.NoiseEstimate | None = None
        if self.fit == "smooth":
            if log.stream_time_s is not None:
                t_v, v_fit = log.stream_time_s, frames.enu_to_ned_position(log.stream_velocity_enu_mps)
            else:
                t_v, v_fit = log.time_s, v_ned
            self.noise = log_fit.estimate_noise(log.time_s, p_ned, t_v, v_fit)
            self._spline = log_fit.fit_smoothing_spline(log.time_s, p_ned, t_v, v_fit, self.noise)
        else:
            self._spline = CubicHermiteSpline(log.time_s, p_ned, v_ned, axis=0)
        self._velocity = self._spline.derivative(1)
        self._acceleration = self._spline.derivative(2)
        if attitude == "data":
            q_ned_frd = frames.quat_enu_flu_to_ned_frd(log.q_enu_flu_wxyz)
            self._slerp = frames.QuatSlerp(log.time_s, q_ned_frd)
        self._h = float(rate_step_s)
        self.placement = Placement(self.start_s)
        self._r_place = np.eye(3)
        self._offset = np.zeros(3)

    def place(self, placement: Placement) -> None:
        self.placement = placement
        c, s = np.cos(placement.yaw_offset_rad), np.sin(placement.yaw_offset_rad)
        self._r_place = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        anchor = self._spline(self.log_time_s(placement.anchor_time_s))
        target = anchor if placement.position_ned_m is None else np.asarray(placement.position_ned_m, float)
        self._offset = target - self._r_place @ anchor

    def log_time_s(self, t_s):
        """The log time that replay time t_s flies."""
        return self.start_s + (np.asarray(t_s, dtype=float) - self.start_s) / self.time_scale

    def _attitudes(self, t: np.ndarray) -> np.ndarray:
        """Attitude quaternions (m, 4) body FRD -> NED of the replay at log times t (before placement)."""
        if self.attitude == "data":
            return self._slerp(np.clip(t, self.log.time_s[0], self.log.time_s[-1]))
        # From the replay's motion: a slower replay turns at a smaller bank.
        v = self._velocity(t) / self.time_scale
        a = self._acceleration(t) / self.time_scale**2
        horizontal = np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-6)
        yaw = np.arctan2(v[:, 1], v[:, 0])
        pitch = np.arctan2(-v[:, 2], horizontal)
        yaw_rate = (v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / horizontal**2
        roll = np.arctan(horizontal * yaw_rate / frames.G_MPS2)
        return frames.euler_to_quat_wxyz(roll, pitch, yaw)

    def states_ned(self, t_s) -> np.ndarray:
        """12-states (m, 12) at replay times t_s (clamped into [start_s, end_s]; past the end the last
        state moves on at constant velocity, so a horizon reaching beyond the log stays smooth)."""
        t_in = np.atleast_1d(self.log_time_s(t_s))
        t = np.clip(t_in, self.start_s, self.log_end_s)
        beyond = t_in - t  # log time, > 0 past the end, < 0 before the start
        p = self._spline(t)
        v = self._velocity(t)
        p = p + beyond[:, None] * v
        v = v / self.time_scale
        # Body rates from the attitude's time derivative: q(t-h)^-1 q(t+h) = exp(w 2h). The three
        # times in one evaluation: this runs per reference and per odometry.
        h = self._h
        t_lo = np.clip(t - h, self.log.time_s[0], self.log.time_s[-1])
        t_hi = np.clip(t + h, self.log.time_s[0], self.log.time_s[-1])
        m = len(t)
        q = self._attitudes(np.concatenate([t, t_lo, t_hi]))
        rot = frames.quat_to_rotation(q[:m])
        rel = frames.quat_multiply(frames.quat_conjugate(q[m : 2 * m]), q[2 * m :])
        rates = frames.quat_to_rotvec(rel) / np.maximum(self.time_scale * (t_hi - t_lo), 1e-9)[:, None]
        rot_placed = self._r_place @ rot
        x = np.empty((len(t), frames.STATE_SIZE))
        x[:, frames.POS] = (self._r_place @ p.T).T + self._offset
        x[:, frames.VEL_BODY] = np.einsum("mji,mj->mi", rot, v)  # body velocity: R^T v (placement-invariant)
        roll, pitch, yaw = frames.rotation_to_euler(rot_placed)
        x[:, frames.ROLL], x[:, frames.PITCH], x[:, frames.YAW] = roll, pitch, yaw
        x[:, frames.RATES_BODY] = rates
        return x

    def state_ned(self, t_s: float) -> np.ndarray:
        return self.states_ned([t_s])[0]

    def velocity_ned(self, t_s) -> np.ndarray:
        """World velocities at replay times t_s."""
        t = np.clip(np.atleast_1d(self.log_time_s(t_s)), self.start_s, self.log_end_s)
        return (self._r_place @ (self._velocity(t) / self.time_scale).T).T


def main(argv=None) -> int:
    """Converts an ALFA sequence to the q2p CSV format:
    python -m q2p_target_model.flight_log ALFA_DIR OUT.csv [--end-s 116]"""
    import argparse

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("alfa_dir")
    parser.add_argument("out_csv")
    parser.add_argument("--end-s", type=float, default=None, help="drop samples after this log time [s]")
    args = parser.parse_args(argv)
    log = read_alfa(args.alfa_dir)
    if args.end_s is not None:
        log = log.until(args.end_s)
    write_q2p_csv(log, args.out_csv, comment=f"converted from the ALFA sequence {Path(args.alfa_dir).name}")
    print(f"{len(log.time_s)} samples, {log.duration_s:.1f} s -> {args.out_csv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
