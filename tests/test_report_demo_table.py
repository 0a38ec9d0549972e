"""The demo's table: each metric beside the paper's figure, and the verdicts."""

from __future__ import annotations

from q2p_bringup import demo


def _rep(**kw):
    base = {"complete": True, "position_rmse_m": 0.1, "max_position_error_m": 0.2, "mpc_solve_ms": {"median": 1.0, "p99": 2.0},
            "realtime_factor": 2.0, "deadline_misses": 0, "position_mse_m2": {"x": 0.001, "y": 0.002, "z": 0.2},
            "saturation_intervals_s": [], "saturated_time_s": 0.0, "altitude_departure_m": 0.5}
    base.update(kw)
    return base


def _rows(text: str, scenario: str) -> dict[str, list[str]]:
    out = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] == scenario:
            out[cells[1]] = cells[2:]
    return out


def test_table_compares_with_the_paper():
    results = {
        "pitch_disturbance": _rep(max_position_error_m=0.4),
        "roll_disturbance": _rep(saturation_intervals_s=[[5.6, 7.0], [7.1, 8.0]], saturated_time_s=2.3, altitude_departure_m=3.0),
        "real_flight": _rep(position_mse_m2={"x": 0.001, "y": 0.004, "z": 0.1}, duration_s=60.0),
        "motor_lag_pitch": _rep(position_rmse_m=0.115),
        "motor_lag_roll": {"complete": False, "failure": "node 'mpc' died"},
    }
    text = demo.table(results)
    pitch = _rows(text, "pitch_disturbance")
    assert pitch["max position error [m]"] == ["0.4", "tracks well (bar: < 1)", "yes"]
    roll = _rows(text, "roll_disturbance")
    assert roll["saturated span [s]"] == ["5.60-8.00", "5.5-10.0", "yes"]
    assert roll["altitude departure [m]"] == ["3", "10", "yes"]
    real = _rows(text, "real_flight")
    assert real["position MSE x [m^2], 0-60 s"][-1] == "yes" and real["position MSE y [m^2], 0-60 s"][-1] == "NO"
    assert _rows(text, "motor_lag_pitch")["RMSE / lag-free RMSE"][0] == "1.150"
    assert _rows(text, "motor_lag_roll")["run failed"][0] == "node 'mpc' died"


def test_motor_lag_ratio_bar():
    assert demo.motor_lag_ratio({"position_rmse_m": 1.2}, {"position_rmse_m": 1.0}) == 1.2
    assert demo.motor_lag_ratio({"position_rmse_m": 1.0}, {"position_rmse_m": 0.0}) is None
