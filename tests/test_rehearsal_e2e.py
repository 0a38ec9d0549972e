"""The rehearsal profile's must-hold, end to end on the wall clock: `q2p-launch --profile rehearsal --scenario
pitch_disturbance` arms the PX4-like vehicle, enters OFFBOARD only after 1 s of setpoints, and the
quad tracks the X8 through the pitch disturbance with a max position error < 2 m while the bridge
is engaged (before that the vehicle is carried with the X8 and the MPC's commands are not flown).

Real time on a shared 2-core machine: the MPC's compiled problem is built before the launcher starts
(`python -m q2p_mpc_node.prebuild`), so the graph's start does not spend its first seconds in gcc.
The figures are printed (`pytest -s`)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from q2p_bringup import bag, metrics, report
from q2p_bringup import config as cfg
from q2p_msgs_py import contract, convert

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
# The scenario's disturbance is at 5 s and the bridge engages ~4-5 s after the start, but past 8 s
# on a machine with both cores busy (the MPC starts late, OFFBOARD waits for fresh MPC commands):
# at 10 s it is flown engaged, and 18 s hold ~7 s of its response.
DISTURBANCE_TIME_S = 10.0
DURATION_S = 18.0
MAX_ERROR_M = 2.0
OFFBOARD_STREAM_S = 1.0  # PX4's rule: setpoints for more than 1 s before OFFBOARD
NS = 1_000_000_000


def _bridge_statuses(bag_dir: Path) -> list[tuple[int, dict]]:
    """(stamp on the bridge's clock, values) of every /q2p/bridge/status, in order."""
    msgs = bag.read_bag(bag_dir, [contract.BRIDGE_STATUS.name])[contract.BRIDGE_STATUS.name]
    return [(convert.stamp_to_ns(m.msg.header.stamp), convert.status_values(m.msg)) for m in msgs]


def _engaged_error(bag_dir: Path, t_engaged_ns: int, t_end_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """(stamps, |platform - target| [m]) at the platform's odometry stamps while engaged, with
    the launcher's own pairing (q2p_bringup.metrics.tracking_error)."""
    run = report.load_run(bag_dir)
    t_ns, error_ned = metrics.tracking_error(run.platform, run.target)
    engaged = (t_ns >= t_engaged_ns) & (t_ns <= t_end_ns)
    return t_ns[engaged], np.linalg.norm(error_ned[engaged], axis=1)


def _target_disturbance_ns(bag_dir: Path) -> int:
    """The stamp of the X8's largest pitch rate: the disturbance."""
    msgs = bag.read_bag(bag_dir, [contract.TARGET_ODOM.name])[contract.TARGET_ODOM.name]
    states = [convert.state_ned_from_odometry(m.msg) for m in msgs]
    q_radps = np.array([x[10] for x, _ in states])
    return int(states[int(np.argmax(np.abs(q_radps)))][1])


@pytest.fixture(scope="module")
def prebuilt():
    files = [str(f) for f in cfg.load_profile("rehearsal").params_files]  # the files the run's mpc gets
    done = subprocess.run(
        [sys.executable, "-m", "q2p_mpc_node.prebuild", *files], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]


def test_rehearsal_pitch_disturbance_arms_offboard_after_the_stream_and_tracks(ros_env, prebuilt):
    # Kept under runs/ (git-ignored): a real-time failure is read from its bag and logs.
    out = REPO / "runs" / "rehearsal_e2e" / time.strftime("%Y%m%d-%H%M%S")
    cmd = [
        str(BIN / "q2p-launch"), "--profile", "rehearsal", "--scenario", "pitch_disturbance",
        "--duration", str(DURATION_S), "--no-plots", "--out", str(out),
        "--set", f"scenario_player.disturbance_time_s={DISTURBANCE_TIME_S}",
    ]
    done = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    rep = json.loads((out / "report.json").read_text())
    assert rep["complete"] and rep["failure"] is None, rep.get("failure")
    statuses = _bridge_statuses(out / "bag")
    assert statuses, "no bridge status recorded"

    # Armed, in OFFBOARD, mimicry engaged, and never left afterwards (no failsafe mode, no fence).
    first_engaged = next((i for i, (_, v) in enumerate(statuses) if v["engaged"]), None)
    assert first_engaged is not None, [v["state"] for _, v in statuses][-10:]
    after = [v for _, v in statuses[first_engaged:]]
    assert all(v["engaged"] and v["armed"] and v["autopilot_mode"] == "OFFBOARD" for v in after), [
        (v["state"], v["autopilot_mode"], v["failsafe_reason"]) for v in after if not v["engaged"]
    ][:3]

    # OFFBOARD no earlier than 1 s after setpoints began: the stream's start (a status's stamp
    # minus its stream age) to the last status still outside OFFBOARD (a lower bound on entry).
    stream_start_ns = min(t - int(v["stream_s"] * NS) for t, v in statuses if v["setpoints_sent"] > 0)
    first_offboard = next(i for i, (_, v) in enumerate(statuses) if v["autopilot_mode"] == "OFFBOARD")
    assert first_offboard > 0
    last_outside_ns = statuses[first_offboard - 1][0]
    assert (last_outside_ns - stream_start_ns) / NS >= OFFBOARD_STREAM_S
    assert after[-1]["stream_s_at_offboard_request"] >= OFFBOARD_STREAM_S  # the bridge's own measure

    # Tracking while engaged, through the disturbance.
    t_engaged_ns, t_end_ns = statuses[first_engaged][0], statuses[-1][0]
    t_ns, error_m = _engaged_error(out / "bag", t_engaged_ns, t_end_ns)
    engaged_s = (t_ns[-1] - t_ns[0]) / NS if t_ns.size else 0.0
    disturbance_s = (_target_disturbance_ns(out / "bag") - t_engaged_ns) / NS
    mpc = rep.get("mpc_solve_ms", {})
    print(
        f"\nrehearsal: engaged {engaged_s:.1f} s, disturbance at {disturbance_s:+.2f} s from engagement, "
        f"max error engaged {error_m.max():.3f} m (report, whole run: {rep['max_position_error_m']:.3f} m), "
        f"rmse engaged {np.sqrt(np.mean(error_m**2)):.3f} m, offboard after {(last_outside_ns - stream_start_ns) / NS:.2f}"
        f"-{(statuses[first_offboard][0] - stream_start_ns) / NS:.2f} s of stream, hover events "
        f"{after[-1]['hover_events']}, mpc solve ms median {mpc.get('median', float('nan')):.1f} p99 "
        f"{mpc.get('p99', float('nan')):.1f}, mpc deadline misses {rep['deadline_misses_per_node'].get('mpc')}"
    )
    assert engaged_s > 5.0
    assert 0.0 < disturbance_s < engaged_s, "the disturbance was not flown engaged: the run tests nothing"
    assert error_m.max() < MAX_ERROR_M
