"""Beyond the envelope through the ROS graph: config/scenarios/aileron_pulse_full.yaml in
lock-step via the launcher: never lost (tilt, chatter, altitude), recaptured; and the ground ends a
run as a crash with the launcher's EXIT_CRASH. The same criteria as tests/test_mpc_edge.py, which
checks the same case without ROS."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from q2p_bringup.report import load_run

from q2p_bringup import launch, metrics

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PULSE_END_S = 5.7  # the scenario's 0.7 s pulse at 5 s
MAX_TILT_DEG = 80.0
MAX_CHATTER = 0.02
RECAPTURE_WITHIN_S = 6.5  # measured without ROS: 4.85 s


def _run(out_dir: Path, duration_s: float, overrides: dict | None = None):
    opts = launch.RunOptions(
        scenario="aileron_pulse_full", mode="lockstep", out_dir=out_dir, duration_s=duration_s,
        overrides=overrides or {}, plots=False, quiet=True,
    )
    return launch.run(opts)


def test_full_aileron_pulse_is_held_and_recaptured_through_the_graph(tmp_path):
    res = _run(tmp_path / "run", 15.0)
    assert res.exit_code == launch.EXIT_OK, res.failure
    assert res.report["crashed"] is False
    run = load_run(res.out_dir / "bag", until_ns=int(15.0 * metrics.NS_PER_S))
    x = run.platform.x_ned
    tilt_deg = np.degrees(np.arccos(np.clip(np.cos(x[:, 6]) * np.cos(x[:, 7]), -1.0, 1.0)))
    u = run.motor_values
    low, high = u < 0.05, u > 0.95
    chatter = float(np.mean(np.any((low[1:] & high[:-1]) | (high[1:] & low[:-1]), axis=1)))
    err_t, err = metrics.tracking_error(run.platform, run.target)
    err_m = np.linalg.norm(err, axis=1)
    t_s = (err_t - err_t[0]) / metrics.NS_PER_S
    after = t_s >= PULSE_END_S
    outside = np.nonzero(err_m[after] >= 1.0)[0]
    recapture_s = 0.0 if outside.size == 0 else float(t_s[after][outside[-1]] - PULSE_END_S)
    print(f"graph: max error {err_m.max():.2f} m, altitude {np.abs(err[:, 2]).max():.2f} m, tilt "
          f"{tilt_deg.max():.1f} deg, chatter {chatter:.3f}, recaptured {recapture_s:.2f} s after the pulse")
    assert tilt_deg.max() < MAX_TILT_DEG
    assert chatter < MAX_CHATTER
    assert np.abs(err[:, 2]).max() < 6.0
    assert outside.size == 0 or outside[-1] < after.sum() - 1  # back under 1 m before the end
    assert recapture_s < RECAPTURE_WITHIN_S


def test_the_ground_ends_the_run_as_a_crash(tmp_path):
    """Ground 3 m below the spawn: the X8's dive after the pulse takes the quad through it."""
    res = _run(tmp_path / "run", 8.0, {"quad_sim": {"ground_below_spawn_m": 3.0}})
    assert res.exit_code == launch.EXIT_CRASH, res.failure
    assert res.report["crashed"] is True
    crash = res.report["crash"]
    assert 5.0 < crash["crash_after_s"] < 8.0
    # Whose crash: the aircraft's dive went through that ground first, the quad followed it.
    assert crash["aircraft_reached_ground"] is True
    assert crash["target_below_ground_s"] <= crash["platform_below_ground_s"]
    assert (res.out_dir / "report.md").read_text().count("crash") >= 1
