"""A second JSBSim aircraft through the graph: the J3 Cub at 25 m/s flies the pitch disturbance
(50 % up elevator for 0.2 s at 1 s) through the lock-step graph of the real nodes, tracked within
0.5 m (measured 0.105 m over 4 s); the Cessna at cruise is refused before any process starts."""

from __future__ import annotations

import math

import pytest

from q2p_bringup import bag, launch
from q2p_msgs_py import contract, convert, frames

pytestmark = pytest.mark.ros

MAX_ERROR_M = 0.5


def test_the_cub_flies_the_pitch_disturbance_through_the_graph(tmp_path):
    overrides = launch.parse_set([
        "/**.aircraft=J3Cub", "/**.initial_airspeed_mps=25", "scenario_player.disturbance_time_s=1",
    ])
    res = launch.run(launch.RunOptions(
        scenario="pitch_disturbance", mode="lockstep", out_dir=tmp_path / "run", duration_s=4.0,
        overrides=overrides, plots=False, quiet=True,
    ))
    assert res.exit_code == 0, res.failure
    assert res.report["max_position_error_m"] < MAX_ERROR_M
    assert res.report["target_check"]["aircraft"] == "J3Cub" and not res.report["target_check"]["refusals"]
    assert "aircraft J3Cub" in (res.out_dir / "logs" / "target_model.log").read_text()
    # The Cub did fly the pulse: pitched up from its trim, at its own speed.
    odom = bag.read_bag(res.out_dir / "bag", [contract.TARGET_ODOM.name])[contract.TARGET_ODOM.name]
    states = [convert.state_ned_from_odometry(m.msg)[0] for m in odom]
    pitch_deg = [math.degrees(x[frames.PITCH]) for x in states]
    assert max(pitch_deg) - pitch_deg[0] > 1.0  # measured 1.5 deg
    assert abs(float(sum(x[frames.VEL_U] for x in states[:100]) / 100) - 25.0) < 0.5


def test_the_cessna_at_cruise_is_refused_before_anything_starts(tmp_path, capsys):
    out = tmp_path / "run"
    code = launch.main(["--out", str(out), "--set", "/**.aircraft=c172p", "--set", "/**.initial_airspeed_mps=55"])
    assert code == launch.EXIT_CONFIG
    err = capsys.readouterr().err
    assert "c172p trimmed at 55 m/s" in err and "50.5 m/s at most" in err
    assert not out.exists()
