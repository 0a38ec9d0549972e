"""The real-flight must-hold through the whole lock-step graph (launcher, target_model replaying
ALFA with the smoothing-fit reference, MPC, quad_sim): the first 20 s of real_flight (the climb
from 35 to 57 m and the first turns) track within the paper's per-axis real-flight MSE. The full
60 s figure comes from `q2p-launch --profile sim --scenario real_flight --duration 60` (minutes on
this machine: too slow for a test)."""

from __future__ import annotations

import pytest

from q2p_bringup import launch

pytestmark = pytest.mark.ros

PAPER_REAL_FLIGHT_MSE_M2 = {"x": 0.00182, "y": 0.00357, "z": 0.310}  # north, east, down


def test_real_flight_tracks_within_the_papers_mse(tmp_path, alfa_dir):
    result = launch.run(launch.RunOptions(
        profile="sim", scenario="real_flight", mode="lockstep", out_dir=tmp_path / "run",
        duration_s=20.0, plots=False, quiet=True,
    ))
    assert result.exit_code == 0, result.failure
    report = result.report
    assert report["complete"] and report["sim_time_s"] == pytest.approx(20.0)
    mse = report["position_mse_m2"]
    for axis, paper in PAPER_REAL_FLIGHT_MSE_M2.items():
        assert mse[axis] <= paper, (axis, mse, PAPER_REAL_FLIGHT_MSE_M2)
    assert report["max_position_error_m"] < 0.5
