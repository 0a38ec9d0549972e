"""Small flight logs the tests write themselves: a PX4 ULog (the ULog file format as PX4 documents
it, read back by pyulog, and rewritten by pyulog's own writer `ULog.write_ulog`), an ArduPilot
DataFlash log (pymavlink's DFReader message builders `make_format_msgbuf` / `make_msgbuf`) and a
ground station's MAVLink telemetry log (.tlog: pymavlink's MAVLink encoders, each message after its
8-byte big-endian receive time).

The flight: a level circle of radius R at speed V (so positions, velocities and attitude agree),
sampled at `rate_hz`; `broken=` edits the samples (time backwards, a GPS jump, a gap) before writing.
"""

from __future__ import annotations

import math
import struct
from types import SimpleNamespace

import numpy as np

ORIGIN_LAT_DEG, ORIGIN_LON_DEG, ORIGIN_ALT_M = 47.0, 8.0, 500.0
R_M, V_MPS = 200.0, 20.0
_PHI = math.radians(ORIGIN_LAT_DEG)
# Metres per degree on WGS84 at the origin (the usual series): flat earth over the 400 m circle is
# good to a few cm (the reader converts exactly, q2p_target_model.geodesy; the tests compare in 0.5 m).
M_PER_DEG_LAT = 111_132.954 - 559.822 * math.cos(2 * _PHI) + 1.175 * math.cos(4 * _PHI)
M_PER_DEG_LON = 111_412.84 * math.cos(_PHI) - 93.5 * math.cos(3 * _PHI) + 0.118 * math.cos(5 * _PHI)


def circle(duration_s: float = 20.0, rate_hz: float = 10.0):
    """t (n,), NED positions (n, 3), NED velocities (n, 3), Euler roll/pitch/yaw (n, 3) of the flight."""
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    w = V_MPS / R_M
    p = np.stack([R_M * np.sin(w * t), R_M * (1 - np.cos(w * t)), np.full_like(t, -50.0)], axis=1)
    v = np.stack([V_MPS * np.cos(w * t), V_MPS * np.sin(w * t), np.zeros_like(t)], axis=1)
    bank = math.atan(V_MPS * w / 9.81)
    euler = np.stack([np.full_like(t, bank), np.zeros_like(t), w * t], axis=1)
    return t, p, v, euler


def break_samples(t, p, v, broken: str | None):
    t, p = t.copy(), p.copy()
    n = len(t)
    if broken == "backwards":
        t[n // 2] = t[n // 2 - 3]  # a late sample: time goes back 0.3 s
    elif broken == "jump":
        p[n // 2] += [0.0, 80.0, 0.0]  # one GPS fix 80 m east, the next is right again
    elif broken == "step":
        p[n // 2:] += [0.0, 80.0, 0.0]  # the estimate resets 80 m east and stays there
    elif broken == "gap":
        keep = (t < 5.0) | (t > 8.0)  # 3 s without a sample
        return t[keep], p[keep], v[keep]
    return t, p, v


def geodetic(p_ned):
    lat = ORIGIN_LAT_DEG + p_ned[:, 0] / M_PER_DEG_LAT
    lon = ORIGIN_LON_DEG + p_ned[:, 1] / M_PER_DEG_LON
    return lat, lon, ORIGIN_ALT_M - p_ned[:, 2]


def _quat(euler):
    r, p, y = euler.T
    cr, sr, cp, sp, cy, sy = np.cos(r / 2), np.sin(r / 2), np.cos(p / 2), np.sin(p / 2), np.cos(y / 2), np.sin(y / 2)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=1)


# --- ULog -------------------------------------------------------------------------------------
def _msg(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def write_ulog(path, gps_only: bool = False, broken: str | None = None, duration_s: float = 20.0) -> None:
    """A ULog with vehicle_local_position (or, gps_only, vehicle_gps_position) and vehicle_attitude."""
    t, p, v, euler = circle(duration_s)
    t, p, v = break_samples(t, p, v, broken)
    t_us = (1_000_000 + t * 1e6).astype(np.uint64)
    out = bytearray(b"ULog\x01\x12\x35" + b"\x01" + struct.pack("<Q", 1_000_000))
    out += _msg("B", bytes(8) + bytes(8) + bytes(24))  # flag bits: no appended data
    if gps_only:
        name, fields = "vehicle_gps_position", "uint64_t timestamp;int32_t lat;int32_t lon;int32_t alt;" \
            "float vel_n_m_s;float vel_e_m_s;float vel_d_m_s;uint8_t fix_type;"
    else:
        name, fields = "vehicle_local_position", "uint64_t timestamp;float x;float y;float z;float vx;float vy;float vz;"
    out += _msg("F", f"{name}:{fields}".encode())
    out += _msg("F", b"vehicle_attitude:uint64_t timestamp;float[4] q;")
    out += _msg("I", bytes([len(b"char[4] sys_name")]) + b"char[4] sys_name" + b"q2p!")
    out += _msg("A", struct.pack("<BH", 0, 0) + name.encode())
    out += _msg("A", struct.pack("<BH", 0, 1) + b"vehicle_attitude")
    q = _quat(euler)
    lat, lon, alt = geodetic(p)
    for i in range(len(t)):
        if gps_only:
            body = struct.pack("<QiiifffB", int(t_us[i]), int(round(lat[i] * 1e7)), int(round(lon[i] * 1e7)),
                               int(round(alt[i] * 1e3)), *v[i], 3)
        else:
            body = struct.pack("<Q6f", int(t_us[i]), *p[i], *v[i])
        out += _msg("D", struct.pack("<H", 0) + body)
        j = min(i, len(q) - 1)
        out += _msg("D", struct.pack("<H", 1) + struct.pack("<Q4f", int(t_us[i]), *q[j]))
    with open(path, "wb") as handle:
        handle.write(out)


def rewrite_with_pyulog(src, dst) -> None:
    """The ULog read by pyulog and written again by pyulog's own writer."""
    from pyulog import ULog

    ULog(str(src)).write_ulog(str(dst))


# --- DataFlash --------------------------------------------------------------------------------
def write_dataflash(path, broken: str | None = None, duration_s: float = 20.0) -> None:
    """An ArduPilot DataFlash log with GPS (Lat/Lng 1e-7 deg, Alt m, Spd, GCrs deg, VZ) and ATT."""
    from pymavlink.DFReader import DFFormat, DFReader_binary

    t, p, v, euler = circle(duration_s)
    t, p, v = break_samples(t, p, v, broken)
    writer = SimpleNamespace(formats={0x80: DFFormat(0x80, "FMT", 89, "BBnNZ", "Type,Length,Name,Format,Columns")})
    # As ArduPilot logs it: GPS week and time of week too (pymavlink's reader sets its clock from them).
    gps = DFFormat(130, "GPS", 0, "QBIHBcLLefff", "TimeUS,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ")
    att = DFFormat(131, "ATT", 0, "Qfff", "TimeUS,Roll,Pitch,Yaw")
    out = bytearray(DFReader_binary.make_format_msgbuf(writer, writer.formats[0x80]))
    out += DFReader_binary.make_format_msgbuf(writer, gps) + DFReader_binary.make_format_msgbuf(writer, att)
    lat, lon, alt = geodetic(p)
    speed = np.hypot(v[:, 0], v[:, 1])
    course = np.degrees(np.arctan2(v[:, 1], v[:, 0])) % 360.0
    deg = np.degrees(euler)
    for i in range(len(t)):
        t_us = int(1_000_000 + t[i] * 1e6)
        gms = 302_400_000 + t_us // 1000  # Saturday noon of GPS week 2345, in ms
        out += DFReader_binary.make_msgbuf(writer, gps, [t_us, 3, gms, 2345, 12, 80, int(round(lat[i] * 1e7)), int(round(lon[i] * 1e7)),
                                                          int(round(alt[i] * 100)), speed[i], course[i], v[i, 2]])
        j = min(i, len(deg) - 1)
        out += DFReader_binary.make_msgbuf(writer, att, [t_us, deg[j, 0], deg[j, 1], deg[j, 2] % 360.0])
    with open(path, "wb") as handle:
        handle.write(out)


# --- tlog -------------------------------------------------------------------------------------
TLOG_EPOCH_US = 1_750_000_000_000_000  # the ground station's clock at the vehicle's boot time 0
BOOT_MS = 60_000  # the vehicle's uptime at the log's first sample


def write_tlog(path, broken: str | None = None, duration_s: float = 20.0, mavlink_version: int = 2,
               positions: bool = True, others: bool = False, reboot_at_s: float | None = None,
               no_fix_s: float = 0.0) -> None:
    """A tlog with the autopilot's (system 1, component 1) GLOBAL_POSITION_INT and ATTITUDE at each
    sample, received 20 ms (and a little more each message) after their boot time. positions=False:
    ATTITUDE and HEARTBEAT only. others: a second vehicle (system 2, 2 km away, half the rate, its
    own boot clock, MAVLink 1) and the ground station's heartbeats and position (255, 190)
    interleaved. reboot_at_s: the autopilot's time_boot_ms restarts from 0 there. no_fix_s: before
    the flight, this long of positions without a fix (lat = lon = 0, as an autopilot sends them)."""
    if mavlink_version == 2:
        from pymavlink.dialects.v20 import common as mavlink
    else:
        from pymavlink.dialects.v10 import common as mavlink
    from pymavlink.dialects.v10 import common as mavlink1

    t_true, _, _, euler_true = circle(duration_s)
    t, p, v = break_samples(*circle(duration_s)[:3], broken)
    euler = np.stack([np.interp(t, t_true, e) for e in euler_true.T], axis=1)  # yaw = w t, unwrapped
    # Received in order even when a sample is late (its boot time earlier than the one before).
    t_recv_s = np.maximum.accumulate(t) + 0.020 + 1e-4 * np.arange(len(t))
    boot_ms = BOOT_MS + np.round(t * 1e3).astype(np.int64)
    if reboot_at_s is not None:
        boot_ms = np.where(t >= reboot_at_s, np.round((t - reboot_at_s) * 1e3).astype(np.int64) + 3_000, boot_ms)
    lat, lon, alt = geodetic(p)
    autopilot = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    frames_out: list[tuple[float, bytes]] = []
    for i in range(len(t)):
        if positions:
            msg = autopilot.global_position_int_encode(
                int(boot_ms[i]), int(round(lat[i] * 1e7)), int(round(lon[i] * 1e7)), int(round(alt[i] * 1e3)),
                int(round((alt[i] - ORIGIN_ALT_M) * 1e3)), *(int(round(c * 100)) for c in v[i]),
                int(round(math.degrees(euler[i, 2]) * 100)) % 36000)
        else:
            msg = autopilot.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
        frames_out.append((t_recv_s[i], msg.pack(autopilot)))
        att = autopilot.attitude_encode(int(boot_ms[i]), *euler[i], 0.0, 0.0, V_MPS / R_M)
        frames_out.append((t_recv_s[i] + 0.002, att.pack(autopilot)))
    if others:
        vehicle2 = mavlink1.MAVLink(None, srcSystem=2, srcComponent=1)
        gcs = mavlink1.MAVLink(None, srcSystem=255, srcComponent=190)
        for i in range(0, len(t), 2):
            ms = 500_000 + int(round(t[i] * 1e3))
            pos2 = vehicle2.global_position_int_encode(ms, int(round((lat[i] + 0.02) * 1e7)), int(round(lon[i] * 1e7)),
                                                        int(round(alt[i] * 1e3)), 0, 0, 1500, 0, 9000)
            frames_out.append((t_recv_s[i] + 0.005, pos2.pack(vehicle2)))
            frames_out.append((t_recv_s[i] + 0.006, vehicle2.attitude_encode(ms, 0.0, 0.0, 1.57, 0, 0, 0).pack(vehicle2)))
        for i in range(0, len(t), 10):
            hb = gcs.heartbeat_encode(mavlink1.MAV_TYPE_GCS, mavlink1.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            frames_out.append((t_recv_s[i] + 0.007, hb.pack(gcs)))
            own = gcs.global_position_int_encode(0, int(ORIGIN_LAT_DEG * 1e7), int(ORIGIN_LON_DEG * 1e7), 0, 0, 0, 0, 0, 0)
            frames_out.append((t_recv_s[i] + 0.008, own.pack(gcs)))
    for t_s in np.arange(-no_fix_s, -1e-9, 0.1):
        msg = autopilot.global_position_int_encode(BOOT_MS + int(round(t_s * 1e3)), 0, 0, 0, 0, 0, 0, 0, 0)
        frames_out.append((t_s + 0.020, msg.pack(autopilot)))
    frames_out.sort(key=lambda f: f[0])
    with open(path, "wb") as handle:
        for t_s, frame in frames_out:
            handle.write(struct.pack(">Q", TLOG_EPOCH_US + int(round(t_s * 1e6))) + frame)


# --- manoeuvres -------------------------------------------------------------------------------
FINE_S = 0.001  # integration step of the manoeuvres: exact to well below what a check resolves


def from_acceleration(duration_s: float, v0_enu_mps, accel_enu_mps2, rate_hz: float = 10.0,
                      altitude_m: float = 300.0):
    """A FlightLog (q2p_target_model.flight_log) of a flight that starts at v0_enu_mps and
    accelerates as accel_enu_mps2(t, v_enu) says (Euler steps of FINE_S; positions by the
    trapezoid), sampled at rate_hz: velocities, positions and accelerations agree."""
    from q2p_target_model.flight_log import FlightLog

    t = np.arange(0.0, duration_s + FINE_S / 2, FINE_S)
    v = np.empty((len(t), 3))
    v[0] = v0_enu_mps
    for k in range(1, len(t)):
        v[k] = v[k - 1] + FINE_S * np.asarray(accel_enu_mps2(t[k - 1], v[k - 1]), dtype=float)
    p = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (v[1:] + v[:-1]) * FINE_S, axis=0)])
    p[:, 2] += altitude_m
    step = int(round(1.0 / (rate_hz * FINE_S)))
    return FlightLog(t[::step], p[::step], v[::step])


def bump(t: float, t0_s: float, length_s: float, peak: float) -> float:
    """peak sin^2(pi (t - t0) / length) over [t0, t0 + length], 0 elsewhere: a smooth pulse."""
    x = (t - t0_s) / length_s
    return peak * math.sin(math.pi * x) ** 2 if 0.0 <= x <= 1.0 else 0.0
