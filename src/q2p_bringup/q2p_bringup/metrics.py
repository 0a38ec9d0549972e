"""Tracking metrics from time series, in NED (the cores' frame): pure numpy, no ROS, no bag.

Stamps are integer nanoseconds. The tracking error at a platform stamp is the platform position
minus the target position at that same stamp (exact when the target has a sample there, else the
linear interpolation between the two target samples around it; outside the target's span: none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.wire import NS_PER_S

from q2p_msgs_py import frames


@dataclass
class Track:
    """12-states (NED/FRD) at unique, increasing stamps."""

    t_ns: np.ndarray  # (K,) int64
    x_ned: np.ndarray  # (K, 12)

    @classmethod
    def from_samples(cls, t_ns, x_ned) -> Track:
        t, x = unique_by_stamp(t_ns, x_ned)
        return cls(t, x.reshape(-1, 12))

    def __len__(self) -> int:
        return len(self.t_ns)


def unique_by_stamp(t_ns, values):
    """Samples sorted by stamp, the first of each repeated stamp kept (a re-sent tick is a copy)."""
    t = np.asarray(t_ns, dtype=np.int64)
    v = np.asarray(values, dtype=float)
    if t.size == 0:
        return t, v
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    keep = np.ones(t.size, dtype=bool)
    keep[1:] = t[1:] != t[:-1]
    return t[keep], v[keep]


def positions_at(track: Track, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(positions (K, 3), valid (K,)) of `track` at the stamps t_ns."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    out = np.full((t_ns.size, 3), np.nan)
    if len(track) == 0:
        return out, np.zeros(t_ns.size, dtype=bool)
    valid = (t_ns >= track.t_ns[0]) & (t_ns <= track.t_ns[-1])
    # Interpolate in float seconds relative to the first sample; exact stamps give exact values.
    base = track.t_ns[0]
    ts = (track.t_ns - base).astype(float)
    tq = (t_ns - base).astype(float)
    for axis in range(3):
        out[:, axis] = np.interp(tq, ts, track.x_ned[:, axis])
    idx = np.searchsorted(track.t_ns, t_ns)
    exact = (idx < len(track)) & (track.t_ns[np.minimum(idx, len(track) - 1)] == t_ns)
    out[exact] = track.x_ned[idx[exact], frames.POS]
    out[~valid] = np.nan
    return out, valid


def tracking_error(platform: Track, target: Track) -> tuple[np.ndarray, np.ndarray]:
    """(stamps (K,), error_ned (K, 3) = platform - target) at the platform's stamps the target covers."""
    p_target, valid = positions_at(target, platform.t_ns)
    return platform.t_ns[valid], platform.x_ned[valid, frames.POS] - p_target[valid]


def heading_error_rad(platform: Track, target: Track) -> tuple[np.ndarray, np.ndarray]:
    """(stamps (K,), yaw error (K,) = platform's yaw - target's, wrapped to [-pi, pi)) at the
    platform's stamps the target covers; the target's yaw interpolated unwrapped (its 120 Hz
    stamps are not the platform's 50 Hz ones)."""
    t_ns = np.asarray(platform.t_ns, dtype=np.int64)
    if len(target) == 0 or len(platform) == 0:
        return t_ns[:0], np.zeros(0)
    valid = (t_ns >= target.t_ns[0]) & (t_ns <= target.t_ns[-1])
    base = target.t_ns[0]
    yaw_target = np.interp(
        (t_ns[valid] - base).astype(float), (target.t_ns - base).astype(float), np.unwrap(target.x_ned[:, frames.YAW])
    )
    return t_ns[valid], frames.wrap_angle_rad(platform.x_ned[valid, frames.YAW] - yaw_target)


def position_metrics(error_ned: np.ndarray) -> dict:
    """The paper's per-axis position MSE and the error's size; x, y, z = north, east, down."""
    e = np.asarray(error_ned, dtype=float).reshape(-1, 3)
    if e.shape[0] == 0:
        nan = float("nan")
        return {
            "position_mse_m2": {"x": nan, "y": nan, "z": nan},
            "position_rmse_m": nan,
            "max_position_error_m": nan,
            "altitude_departure_m": nan,
            "samples": 0,
        }
    mse = np.mean(e**2, axis=0)
    norm = np.linalg.norm(e, axis=1)
    return {
        "position_mse_m2": {"x": float(mse[0]), "y": float(mse[1]), "z": float(mse[2])},
        "position_rmse_m": float(np.sqrt(np.mean(norm**2))),
        "max_position_error_m": float(norm.max()),
        "altitude_departure_m": float(np.abs(e[:, 2]).max()),
        "samples": int(e.shape[0]),
    }


def hold_durations_s(t_ns: np.ndarray) -> np.ndarray:
    """How long each sample of a zero-order-hold series holds: to the next stamp, the last one the
    median step (the run ends there)."""
    t = np.asarray(t_ns, dtype=np.int64)
    if t.size == 0:
        return np.zeros(0)
    if t.size == 1:
        return np.zeros(1)
    dt = np.diff(t) / NS_PER_S
    return np.append(dt, np.median(dt))


def saturation(
    t_ns: np.ndarray,
    motors: np.ndarray,
    lower: float = 0.0,
    upper: float = 1.0,
    tolerance: float = 0.005,
    merge_gap_s: float = 0.2,
    t0_ns: int = 0,
) -> dict:
    """When the applied motor command (points[0] of each command) sits at a bound.

    A step is saturated when any motor is within `tolerance` of its lower or upper bound. Intervals
    [start_s, end_s] are in seconds after t0_ns; intervals separated by at most merge_gap_s merge
    (a single unsaturated step inside a saturated phase does not split it)."""
    t = np.asarray(t_ns, dtype=np.int64)
    u = np.asarray(motors, dtype=float).reshape(-1, 4)
    if t.size == 0:
        return {
            "saturation_fraction": float("nan"),
            "saturated_time_s": 0.0,
            "saturation_intervals_s": [],
            "saturation_upper_fraction": float("nan"),
        }
    at_upper = np.any(u >= upper - tolerance, axis=1)
    at_lower = np.any(u <= lower + tolerance, axis=1)
    saturated = at_upper | at_lower
    hold = hold_durations_s(t)
    total = float(hold.sum()) or 1.0
    intervals: list[list[float]] = []
    for k in np.flatnonzero(saturated):
        start = (t[k] - t0_ns) / NS_PER_S
        end = start + hold[k]
        if intervals and start - intervals[-1][1] <= merge_gap_s + 1e-9:
            intervals[-1][1] = end
        else:
            intervals.append([start, end])
    return {
        "saturation_fraction": float(hold[saturated].sum() / total),
        "saturated_time_s": float(hold[saturated].sum()),
        "saturation_intervals_s": [[round(a, 6), round(b, 6)] for a, b in intervals],
        "saturation_upper_fraction": float(hold[at_upper].sum() / total),
    }


def percentile_stats(values_ms) -> dict:
    v = np.asarray([x for x in values_ms if np.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"median": float("nan"), "p99": float("nan"), "max": float("nan"), "count": 0}
    return {
        "median": float(np.median(v)),
        "p99": float(np.percentile(v, 99)),
        "max": float(v.max()),
        "count": int(v.size),
    }


def velocities_ned(track: Track) -> np.ndarray:
    """World NED velocities (K, 3) of a track's states (body FRD velocities rotated by ZYX Euler)."""
    from q2p_msgs_py.frames import velocity_world_from_state_ned

    if len(track) == 0:
        return np.zeros((0, 3))
    return velocity_world_from_state_ned(track.x_ned)


def loop_latency_ms(stamps: dict[str, list[tuple[int, int]]], chain: list[str], clock_topic: str) -> dict:
    """Where a lock-step tick's wall time goes: for each hop of `chain` (topics in the order the
    loop runs them, the clock first), the median and p90 of the receive-time difference between
    the first message of a tick on one topic and on the next, and from the last topic to the next
    tick's clock. From the recorder's receive times (the bag's log times)."""
    first: dict[str, dict[int, int]] = {}
    for topic in chain:
        d: dict[int, int] = {}
        for stamp, recv in stamps.get(topic, []):
            d.setdefault(stamp, recv)
        first[topic] = d
    clock = first.get(clock_topic, {})
    ticks = sorted(clock)
    if len(ticks) < 3:
        return {}
    step = int(np.median(np.diff(ticks)))
    hops = list(zip(chain[:-1], chain[1:], strict=True)) + [(chain[-1], clock_topic)]
    out = {}
    for a, b in hops:
        shift = step if b == clock_topic else 0
        values = [
            (first[b][t + shift] - first[a][t]) / 1e6
            for t in ticks[1:-1]
            if t in first[a] and (t + shift) in first[b]
        ]
        if values:
            key = f"{a.rsplit('/', 1)[-1] if a != clock_topic else 'clock'}->{b.rsplit('/', 1)[-1] if b != clock_topic else 'next_clock'}"
            out[key] = {"median": float(np.median(values)), "p90": float(np.percentile(values, 90))}
    return out


def status_series(values: list[dict], stamps_ns: list[int], key: str) -> tuple[np.ndarray, np.ndarray]:
    """(stamps (K,), values (K,)) of a numeric status key, one per stamp (the first: a status
    repeated at the same stamp, as at a stop, is a copy)."""
    pairs = [(t, float(v[key])) for v, t in zip(values, stamps_ns, strict=True)
             if isinstance(v.get(key), (int, float)) and not isinstance(v.get(key), bool)]
    if not pairs:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    t, x = unique_by_stamp([p[0] for p in pairs], [p[1] for p in pairs])
    return t, x


def episodes_s(t_ns: np.ndarray, flag: np.ndarray, t0_ns: int = 0, merge_gap_s: float = 0.2) -> list[list[float]]:
    """[start_s, end_s] of the runs of True in a zero-order-hold series (each sample holds to the
    next), seconds after t0_ns; runs at most merge_gap_s apart merge (one flicker is one episode)."""
    t = np.asarray(t_ns, dtype=np.int64)
    hold = hold_durations_s(t)
    out: list[list[float]] = []
    for k in np.flatnonzero(np.asarray(flag, dtype=bool)):
        start = (t[k] - t0_ns) / NS_PER_S
        end = start + hold[k]
        if out and start - out[-1][1] <= merge_gap_s + 1e-9:
            out[-1][1] = end
        else:
            out.append([start, end])
    return out


def margin_warning(
    margin_t_ns, margin, error_t_ns, error_m, t0_ns: int = 0, error_limit_m: float = 1.0,
    follow_s: float = 3.0, merge_gap_s: float = 0.2,
) -> dict:
    """How well the mimicry margin (q2p_mpc_node.margin) warns of a tracking error above
    error_limit_m.

    Alarms are the episodes of margin <= 0, excursions those of |error| > error_limit_m (both with
    episodes_s). An alarm [a, b] is false when the error stays within the limit over [a, b + follow_s].
    The warning time of an excursion starting at e is e - a for the earliest alarm [a, b] with
    a <= e <= b + follow_s (it warned); else e - a < 0 for the first alarm starting inside the
    excursion (late); else none (missed). margin_warning_time_s is the first excursion's."""
    tm = np.asarray(margin_t_ns, dtype=np.int64)
    m = np.asarray(margin, dtype=float)
    te = np.asarray(error_t_ns, dtype=np.int64)
    e = np.asarray(error_m, dtype=float)
    alarms = episodes_s(tm, m <= 0.0, t0_ns, merge_gap_s)
    excursions = episodes_s(te, e > error_limit_m, t0_ns, merge_gap_s)
    te_s = (te - t0_ns) / NS_PER_S
    false_alarms = sum(
        1 for a, b in alarms if not np.any((e > error_limit_m) & (te_s >= a) & (te_s <= b + follow_s))
    )
    warnings: list[float | None] = []
    for start, end in excursions:
        warned = [a for a, b in alarms if a <= start <= b + follow_s]
        late = [a for a, _ in alarms if start < a <= end]
        warnings.append(start - warned[0] if warned else (start - late[0] if late else None))
    return {
        "margin_min": float(np.nanmin(m)) if m.size and np.any(np.isfinite(m)) else float("nan"),
        "margin_alarms": len(alarms),
        "margin_false_alarms": int(false_alarms),
        "margin_alarm_intervals_s": [[round(float(a), 6), round(float(b), 6)] for a, b in alarms],
        "error_excursions_s": [[round(float(a), 6), round(float(b), 6)] for a, b in excursions],
        "margin_warning_time_s": warnings[0] if warnings and warnings[0] is not None else float("nan"),
        "margin_warning_times_s": [w if w is not None else float("nan") for w in warnings],
        "margin_missed": sum(1 for w in warnings if w is None or w < 0.0),
    }
