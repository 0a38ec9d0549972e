"""Real flight logs into the q2p flight-log format (no ROS): PX4 ULog (pyulog), ArduPilot
DataFlash (pymavlink's DFReader), MAVLink telemetry logs (.tlog, pymavlink's mavutil), the ALFA
directories and the q2p CSV, with their defects found and either refused with a clear error or
repaired as documented here.

    log, findings = import_log(path, fmt=None, repair=False)   # fmt None: from the name

Formats (`detect_format`): `*.ulg` ulog, `*.bin` dataflash, `*.tlog` (or any file that starts
as one: an 8-byte timestamp, then a MAVLink 1/2 start byte) tlog, a directory holding
mavros-local_position-odom.csv(.gz) alfa, `*.csv(.gz)` q2p_csv.
- ULog: `vehicle_local_position` (x, y, z NED and vx, vy, vz) when logged, else GPS only
  (`vehicle_gps_position` or `sensor_gps`: lat/lon 1e-7 deg, alt mm, vel_n/e/d_m_s; positions in a
  local NED frame at the first fix); attitude from `vehicle_attitude` (q body FRD -> NED) when
  logged. Times: the messages' `timestamp` [us], 0 at the first position.
- DataFlash: `GPS` (TimeUS, Lat, Lng, Alt, Spd, GCrs, VZ: local NED at the first fix, velocity
  from ground speed and course, VZ down) and, when logged, `ATT` (Roll, Pitch, Yaw deg).
- tlog (what a ground station records: each MAVLink message after its 8-byte big-endian receive
  time [us]): `GLOBAL_POSITION_INT` (lat/lon 1e-7 deg, alt mm AMSL: local NED at the first fix;
  vx, vy, vz cm/s NED) and, when sent, `ATTITUDE` (roll, pitch, yaw rad), of the autopilot only
  (the most common system id among component-1 messages: another vehicle or the ground station on
  the same link is ignored). A position of lat = lon = 0 is no fix yet and skipped. Times: the
  vehicle's `time_boot_ms`, unless it is reset (a reboot), then the tlog's receive times. VFR_HUD's
  airspeed is not read: a flight log has no place for it (the replay flies positions).
- Without attitude the replay takes it from the velocity (flight_log.py), as for any GPS-only log.

Defects (`Finding`s; kind, time, what):
- truncated: the file ends inside a message. Repair, always (nothing else is possible): the
  complete messages are kept and the finding says how many bytes were dropped.
- time going backwards (or repeated): refused, naming the sample; `repair` drops every sample not
  later than the one kept before it (a logger's late or re-sent samples).
- GPS jump: a position step that the velocities do not explain by more than JUMP_M. Refused;
  `repair` drops samples that jump away and back (outliers); a jump that stays (a reset of the
  position estimate) is refused even then: cut the log around it.
- gap: more than GAP_S without a sample (GAP_S or GAP_FACTOR x the median spacing, whichever is
  larger). Refused (the replay would interpolate straight across it); `repair` keeps the longest
  part without a gap.
Nothing is changed silently: every repair is a finding, `q2p-flightlog convert` prints them and
writes them into the CSV's comment lines.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from q2p_msgs_py import frames

from .flight_log import FlightLog, load_flight_log
from .geodesy import GeodeticOrigin, LocalNed

FORMATS = ("ulog", "dataflash", "tlog", "alfa", "q2p_csv")
JUMP_M = 10.0
GAP_S = 1.0
GAP_FACTOR = 10.0
# The boot clock counts as consistent while (receive time - time_boot_ms) stays within this: the
# link's latency varies by less, a reboot shifts it by the whole uptime before it.
BOOT_CLOCK_SLACK_S = 5.0


class LogError(ValueError):
    """A log that cannot be used as it is (the message says why, and what repair would do)."""


@dataclass(frozen=True)
class Finding:
    kind: str  # truncated | backwards | jump | gap
    time_s: float
    detail: str
    repaired: bool

    def __str__(self) -> str:
        return f"{self.kind} at {self.time_s:.3f} s: {self.detail}" + (" (repaired)" if self.repaired else "")


@dataclass
class RawLog:
    """Samples as read, before the checks: times may go backwards, positions may jump."""

    time_s: np.ndarray
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    attitude_time_s: np.ndarray | None = None
    q_ned_frd_wxyz: np.ndarray | None = None  # body FRD -> NED
    source: str = ""
    truncated_bytes: int = 0


def detect_format(path) -> str:
    path = Path(path)
    if path.is_dir():
        if any((path / f"mavros-local_position-odom.csv{z}").exists() for z in ("", ".gz")):
            return "alfa"
        raise LogError(f"{path}: a directory, but not an ALFA sequence (no mavros-local_position-odom.csv)")
    name = path.name.lower()
    if name.endswith(".ulg"):
        return "ulog"
    if name.endswith(".bin"):
        return "dataflash"
    if name.endswith(".tlog"):
        return "tlog"
    if name.endswith(".csv") or name.endswith(".csv.gz"):
        return "q2p_csv"
    if _starts_as_tlog(path):  # ground stations also name them .log, .raw, .mavlink
        return "tlog"
    raise LogError(f"{path}: unknown log format (.ulg, .bin, .tlog, .csv or an ALFA directory; or give the format)")


def _starts_as_tlog(path: Path) -> bool:
    """An 8-byte big-endian timestamp of a plausible Unix time [us] then a MAVLink 1 (0xFE) or 2
    (0xFD) start byte: a start byte alone would match one file in a hundred."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(9)
    except OSError:
        return False
    if len(head) < 9 or head[8] not in (0xFE, 0xFD):
        return False
    t_s = int.from_bytes(head[:8], "big") * 1e-6
    return 1e9 < t_s < 1e10  # 2001..2286


# --- readers --------------------------------------------------------------------------------
def _local_ned(lat_deg, lon_deg, alt_m) -> np.ndarray:
    origin = GeodeticOrigin(float(lat_deg[0]), float(lon_deg[0]), float(alt_m[0]))
    frame = LocalNed(origin)
    return np.array([frame.ned_from_geodetic(math.radians(a), math.radians(b), float(h))
                     for a, b, h in zip(lat_deg, lon_deg, alt_m, strict=True)])


def read_ulog(path) -> RawLog:
    from pyulog import ULog  # the PX4 project's reader (requirements.txt)

    path = Path(path)
    try:
        ulog = ULog(str(path), None, True)
    except Exception as exc:  # pyulog raises its own ULogException and struct errors
        raise LogError(f"{path}: not a readable ULog ({type(exc).__name__}: {exc})") from None
    topics = {d.name: d for d in ulog.data_list if d.multi_id == 0}
    if "vehicle_local_position" in topics:
        d = topics["vehicle_local_position"].data
        t = d["timestamp"] * 1e-6
        p = np.stack([d["x"], d["y"], d["z"]], axis=1).astype(float)
        v = np.stack([d["vx"], d["vy"], d["vz"]], axis=1).astype(float)
        source = "vehicle_local_position"
    else:
        gps = topics.get("vehicle_gps_position") or topics.get("sensor_gps")
        if gps is None:
            raise LogError(f"{path}: no vehicle_local_position, vehicle_gps_position or sensor_gps in the log "
                           f"(topics: {sorted(topics)})")
        d = gps.data
        t = d["timestamp"] * 1e-6
        p = _local_ned(d["lat"] * 1e-7, d["lon"] * 1e-7, d["alt"] * 1e-3)
        v = np.stack([d["vel_n_m_s"], d["vel_e_m_s"], d["vel_d_m_s"]], axis=1).astype(float)
        source = f"{gps.name} (GPS only)"
    t_att = q = None
    if "vehicle_attitude" in topics:
        a = topics["vehicle_attitude"].data
        t_att = a["timestamp"] * 1e-6
        q = np.stack([a[f"q[{i}]"] for i in range(4)], axis=1).astype(float)
    t0 = t[0] if len(t) else 0.0
    truncated = _ulog_truncated_bytes(path)
    return RawLog(t - t0, p, v, None if t_att is None else t_att - t0, q, source, truncated)


def _ulog_truncated_bytes(path: Path) -> int:
    """Bytes after the last whole message (ULog framing: 16-byte header, then messages of a 3-byte
    header: uint16 size, uint8 type, then size bytes)."""
    data = path.read_bytes()
    offset = 16
    while offset + 3 <= len(data):
        size = int.from_bytes(data[offset:offset + 2], "little")
        if offset + 3 + size > len(data):
            break
        offset += 3 + size
    return len(data) - offset


def read_dataflash(path) -> RawLog:
    from pymavlink import DFReader  # ArduPilot's reader (pymavlink, requirements.txt)

    path = Path(path)
    try:
        reader = DFReader.DFReader_binary(str(path), zero_time_base=True)
    except Exception as exc:
        raise LogError(f"{path}: not a readable DataFlash log ({type(exc).__name__}: {exc})") from None
    gps, att = [], []
    while True:
        try:
            m = reader.recv_match(type=["GPS", "ATT"])
        except Exception:  # a message cut by the end of the file
            break
        if m is None:
            break
        if m.get_type() == "GPS":
            gps.append((m.TimeUS * 1e-6, m.Lat, m.Lng, m.Alt, m.Spd, m.GCrs, m.VZ))
        else:
            att.append((m.TimeUS * 1e-6, m.Roll, m.Pitch, m.Yaw))
    truncated = max(0, int(reader.data_len - reader.offset)) if reader.remaining else 0
    reader.close()
    if len(gps) < 2:
        raise LogError(f"{path}: fewer than 2 GPS messages")
    g = np.array(gps, dtype=float)
    p = _local_ned(g[:, 1], g[:, 2], g[:, 3])
    course = np.radians(g[:, 5])
    v = np.stack([g[:, 4] * np.cos(course), g[:, 4] * np.sin(course), g[:, 6]], axis=1)
    t_att = q = None
    if att:
        a = np.array(att, dtype=float)
        t_att = a[:, 0]
        q = frames.euler_to_quat_wxyz(*np.radians(a[:, 1:4]).T)
    t0 = g[0, 0]
    return RawLog(g[:, 0] - t0, p, v, None if t_att is None else t_att - t0, q, "GPS", truncated)


def read_tlog(path) -> RawLog:
    from pymavlink import mavutil  # the ground stations' own library (pymavlink, requirements.txt)

    path = Path(path)
    try:
        # mavmmaplog is what mavlink_connection opens a log file with, without its guesses from the
        # name (a path holding "/bin/" would be executed, one with ":" taken for a UDP address).
        # pymavlink turns MAVLink 2 on process-wide (MAVLINK20) at the first v2 frame; it reads v1 alike.
        conn = mavutil.mavmmaplog(str(path))
    except Exception as exc:
        raise LogError(f"{path}: not a readable tlog ({type(exc).__name__}: {exc})") from None
    wanted = ("GLOBAL_POSITION_INT", "ATTITUDE")
    messages = []
    while True:
        try:
            m = conn.recv_match(type=list(wanted))
        except Exception:  # a message cut by the end of the file
            break
        if m is None:
            break
        messages.append(m)
    present = sorted(conn.name_to_id)
    conn.close()
    truncated = _tlog_truncated_bytes(path.read_bytes())
    if not any(m.get_type() == "GLOBAL_POSITION_INT" for m in messages):
        raise LogError(f"{path}: no GLOBAL_POSITION_INT in the tlog, the positions come from it "
                       f"(messages: {', '.join(present) or 'none'})")
    autopilots = Counter(m.get_srcSystem() for m in messages if m.get_srcComponent() == 1)
    if not autopilots:
        senders = sorted({(m.get_srcSystem(), m.get_srcComponent()) for m in messages})
        raise LogError(f"{path}: no GLOBAL_POSITION_INT or ATTITUDE from an autopilot (component 1); "
                       f"sent by (system, component) {senders}")
    system = autopilots.most_common(1)[0][0]
    mine = [m for m in messages if m.get_srcSystem() == system and m.get_srcComponent() == 1]
    # Columns: receive time s, time_boot_ms in s, lat deg, lon deg, alt m, vx, vy, vz m/s (NED).
    # alt (AMSL) as the ULog and DataFlash GPS give it: relative_alt differs by the home altitude
    # only, and the local frame starts at the first fix either way.
    pos = np.array([(m._timestamp, m.time_boot_ms * 1e-3, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3,
                     m.vx * 1e-2, m.vy * 1e-2, m.vz * 1e-2)
                    for m in mine if m.get_type() == "GLOBAL_POSITION_INT" and (m.lat, m.lon) != (0, 0)],
                   dtype=float).reshape(-1, 8)
    att = np.array([(m._timestamp, m.time_boot_ms * 1e-3, m.roll, m.pitch, m.yaw)
                    for m in mine if m.get_type() == "ATTITUDE"], dtype=float).reshape(-1, 5)
    others = sorted(set(autopilots) - {system})
    source = f"GLOBAL_POSITION_INT of system {system}" + (f" (systems {others} ignored)" if others else "")
    if len(pos) < 2:
        raise LogError(f"{path}: fewer than 2 GLOBAL_POSITION_INT with a fix from system {system}")
    # The vehicle's clock has no link latency in it; a reboot resets it, then only the ground
    # station's receive times order the whole log.
    offset_s = np.concatenate([pos[:, 0] - pos[:, 1], att[:, 0] - att[:, 1]])
    clock = 1 if np.ptp(offset_s) <= BOOT_CLOCK_SLACK_S else 0
    if clock == 0:
        source += ", on the tlog's receive times (time_boot_ms is reset: a reboot)"
    p_ned_m = _local_ned(pos[:, 2], pos[:, 3], pos[:, 4])
    t0 = pos[0, clock]
    t_att = q = None
    if len(att):
        t_att = att[:, clock] - t0
        q = frames.euler_to_quat_wxyz(att[:, 2], att[:, 3], att[:, 4])
    return RawLog(pos[:, clock] - t0, p_ned_m, pos[:, 5:8], t_att, q, source, truncated)


def _tlog_truncated_bytes(data: bytes) -> int:
    """Bytes after the last whole message (tlog framing: 8-byte timestamp, then a MAVLink 1 frame
    of 6 header bytes + payload + 2 CRC, or MAVLink 2 of 10 + payload + 2 (+ 13 when signed)).
    Bytes that start no frame are skipped one by one, as pymavlink's mavmmaplog resynchronises."""
    offset = 0
    while offset + 8 < len(data):
        marker = data[offset + 8]
        if marker not in (0xFE, 0xFD):
            offset += 1
            continue
        if offset + 11 >= len(data):
            break
        payload = data[offset + 9]
        size = 8 + (6 + payload + 2 if marker == 0xFE else 10 + payload + 2 + (13 if data[offset + 10] & 0x01 else 0))
        if offset + size > len(data):
            break
        offset += size
    return len(data) - offset


def _raw_from_flight_log(log: FlightLog, source: str) -> RawLog:
    q = None if log.q_enu_flu_wxyz is None else frames.quat_enu_flu_to_ned_frd(log.q_enu_flu_wxyz)
    return RawLog(log.time_s - log.time_s[0], frames.enu_to_ned_position(log.position_enu_m),
                  frames.enu_to_ned_position(log.velocity_enu_mps), None if q is None else log.time_s - log.time_s[0],
                  q, source)


def read_raw(path, fmt: str | None = None) -> RawLog:
    fmt = fmt or detect_format(path)
    if fmt == "ulog":
        return read_ulog(path)
    if fmt == "dataflash":
        return read_dataflash(path)
    if fmt == "tlog":
        return read_tlog(path)
    if fmt in ("alfa", "q2p_csv"):
        try:
            return _raw_from_flight_log(load_flight_log(path, fmt), fmt)
        except (OSError, ValueError) as exc:
            raise LogError(f"{path}: {exc}") from None
    raise LogError(f"unknown log format {fmt!r} (one of {list(FORMATS)})")


# --- checks and repairs ---------------------------------------------------------------------
def _backwards(raw: RawLog, repair: bool, findings: list[Finding]) -> np.ndarray:
    keep = np.ones(len(raw.time_s), dtype=bool)
    last = raw.time_s[0]
    for i in range(1, len(raw.time_s)):
        if raw.time_s[i] <= last:
            keep[i] = False
        else:
            last = raw.time_s[i]
    if not keep.all():
        i = int(np.argmin(keep))
        what = (f"time goes backwards at sample {i}: {raw.time_s[i]:.6f} s after {raw.time_s[i - 1]:.6f} s "
                f"({int((~keep).sum())} samples not after the one before)")
        if not repair:
            raise LogError(what + "; repair drops them")
        findings.append(Finding("backwards", float(raw.time_s[i]), what + ": dropped", True))
    return keep


def _jumps(t, p, v, repair: bool, findings: list[Finding]) -> np.ndarray:
    """Samples to keep: a sample whose step in and step out are both unexplained by the velocity
    (an outlier) is dropped with repair; any other unexplained step is refused."""
    keep = np.ones(len(t), dtype=bool)

    def unexplained(i, j):
        dt = t[j] - t[i]
        return float(np.linalg.norm(p[j] - p[i] - 0.5 * (v[i] + v[j]) * dt))

    idx = np.arange(len(t))
    i = 1
    while i < len(idx):
        a, b = idx[i - 1], idx[i]
        err = unexplained(a, b)
        if err > JUMP_M:
            outlier = i + 1 < len(idx) and unexplained(a, idx[i + 1]) <= JUMP_M
            what = f"GPS jump of {err:.1f} m at {t[b]:.3f} s, not explained by the velocity"
            if repair and outlier:
                findings.append(Finding("jump", float(t[b]), what + ": the sample jumps back, dropped", True))
                keep[b] = False
                idx = np.delete(idx, i)
                continue
            raise LogError(what + ("; repair drops a sample that jumps away and back, this one stays: "
                                   "cut the log around it" if not outlier else "; repair drops it"))
        i += 1
    return keep


def _gaps(t, repair: bool, findings: list[Finding]) -> tuple[int, int]:
    """(first, last + 1) of the part kept: everything, or the longest part without a gap."""
    dt = np.diff(t)
    limit = max(GAP_S, GAP_FACTOR * float(np.median(dt))) if len(dt) else GAP_S
    gaps = np.flatnonzero(dt > limit)
    if len(gaps) == 0:
        return 0, len(t)
    bounds = [0, *(gaps + 1).tolist(), len(t)]
    parts = list(zip(bounds[:-1], bounds[1:], strict=True))
    first, end = max(parts, key=lambda se: t[se[1] - 1] - t[se[0]])
    listed = ", ".join(f"{dt[g]:.2f} s at {t[g]:.2f} s" for g in gaps[:5])
    what = f"{len(gaps)} gap(s) longer than {limit:.2f} s without a sample ({listed})"
    if not repair:
        raise LogError(what + f"; repair keeps the longest part without one ({t[first]:.2f}-{t[end - 1]:.2f} s)")
    findings.append(Finding("gap", float(t[gaps[0]]), what + f": kept {t[first]:.2f}-{t[end - 1]:.2f} s", True))
    return first, end


def condition(raw: RawLog, repair: bool = False) -> tuple[FlightLog, list[Finding]]:
    """The checked FlightLog (ENU, the q2p format) of a raw log, and what was found and repaired.
    LogError for a defect that is not repaired (module docstring). Its time 0 is the first sample
    kept."""
    log, findings, _ = _condition(raw, repair)
    return log, findings


def _condition(raw: RawLog, repair: bool) -> tuple[FlightLog, list[Finding], float]:
    findings: list[Finding] = []
    if raw.truncated_bytes:
        findings.append(Finding("truncated", float(raw.time_s[-1]) if len(raw.time_s) else 0.0,
                                f"the file ends inside a message: its last {raw.truncated_bytes} bytes dropped", True))
    if len(raw.time_s) < 2:
        raise LogError(f"{raw.source}: fewer than 2 position samples")
    finite = np.all(np.isfinite(np.hstack([raw.time_s[:, None], raw.position_ned_m, raw.velocity_ned_mps])), axis=1)
    if not finite.all():
        raise LogError(f"{raw.source}: non-finite values at sample {int(np.argmin(finite))}")
    keep = _backwards(raw, repair, findings)
    t, p, v = raw.time_s[keep], raw.position_ned_m[keep], raw.velocity_ned_mps[keep]
    keep = _jumps(t, p, v, repair, findings)
    t, p, v = t[keep], p[keep], v[keep]
    first, end = _gaps(t, repair, findings)
    t, p, v = t[first:end], p[first:end], v[first:end]
    q = None
    if raw.q_ned_frd_wxyz is not None and raw.attitude_time_s is not None and len(raw.attitude_time_s) >= 2:
        q = _attitude_at(raw.attitude_time_s, raw.q_ned_frd_wxyz, t)
    t0 = t[0]
    log = FlightLog(t - t0, frames.ned_to_enu_position(p), frames.ned_to_enu_position(v),
                    None if q is None else frames.quat_ned_frd_to_enu_flu(q))
    return log, findings, float(t0)


def _attitude_at(t_att, q, t) -> np.ndarray:
    from scipy.spatial.transform import Slerp

    order = np.argsort(t_att, kind="stable")
    t_att, q = t_att[order], q[order]
    unique = np.concatenate([[True], np.diff(t_att) > 0])
    t_att, q = t_att[unique], q[unique]
    slerp = Slerp(t_att, frames.scipy_rotation(q / np.linalg.norm(q, axis=1)[:, None]))
    q_out = slerp(np.clip(t, t_att[0], t_att[-1])).as_quat(scalar_first=True)
    return np.where(q_out[:, :1] < 0.0, -q_out, q_out)


def import_log(path, fmt: str | None = None, repair: bool = False) -> tuple[FlightLog, list[Finding]]:
    """Reads any supported log and checks it (condition). A q2p CSV or an ALFA sequence without
    findings comes back exactly as flight_log reads it (its velocity stream too: ALFA's 19 Hz)."""
    fmt = fmt or detect_format(path)
    raw = read_raw(path, fmt)
    try:
        log, findings, kept = _condition(raw, repair)
    except LogError as exc:
        raise LogError(f"{path}: {exc}") from None
    if fmt in ("alfa", "q2p_csv"):
        original = load_flight_log(path, fmt)
        if not findings:
            return original, findings
        if original.stream_time_s is not None:  # the stream over the part kept, on the kept clock
            ts = original.stream_time_s - original.time_s[0]
            inside = (ts >= kept) & (ts <= kept + log.duration_s)
            if inside.sum() >= 3:
                log = FlightLog(log.time_s, log.position_enu_m, log.velocity_enu_mps, log.q_enu_flu_wxyz,
                                ts[inside] - kept, original.stream_velocity_enu_mps[inside])
    return log, findings
