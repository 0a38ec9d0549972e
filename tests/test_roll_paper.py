"""roll_disturbance_paper: the paper's roll manoeuvre as the paper's aircraft flew it (the public
X8 file's doubled aileron: our 100 % for the paper's 50 %), run in the loop, and its demo rows."""

from __future__ import annotations

import numpy as np
import pytest

from q2p_bringup import config as cfg
from q2p_bringup import demo
from q2p_bringup import mimicry_loop as ml

SHORT = {"scenario_player": {"disturbance_time_s": 0.5}}  # the pulse early: 1.5 s hold the bank's peak


def test_the_scenario_is_the_papers_pulse_at_twice_our_deflection():
    paper = cfg.load_scenario("roll_disturbance_paper").node_params["scenario_player"]
    ours = cfg.load_scenario("roll_disturbance").node_params["scenario_player"]
    assert paper["scenario"] == ours["scenario"] == "roll_disturbance"
    assert paper["disturbance_time_s"] == ours["disturbance_time_s"] == 5.0
    assert paper["disturbance_duration_s"] == ours["disturbance_duration_s"] == 0.2
    assert paper["disturbance_fraction"] == 2 * ours["disturbance_fraction"] == 1.0


def test_it_runs_in_the_loop_and_banks_the_x8_as_the_papers_aircraft():
    peak_bank_deg = {}
    for name in ("roll_disturbance", "roll_disturbance_paper"):
        run = ml.MimicryLoop.from_config("sim", name, SHORT).run(1.5)
        report = run.report(scenario=name)
        assert report["control_steps"] == 76
        peak_bank_deg[name] = float(np.degrees(np.abs(run.target_ned[:, 6]).max()))
        assert report["max_position_error_m"] < 1.0, (name, report["max_position_error_m"])
    # Measured open loop on the X8 core: 21.7 deg for 50 %; 40.1 deg for 100 %, against 40.8 deg for
    # 50 % with the aileron derivatives doubled (the public file's authority).
    assert peak_bank_deg["roll_disturbance"] == pytest.approx(21.7, abs=1.0)
    assert peak_bank_deg["roll_disturbance_paper"] == pytest.approx(40.8, abs=2.0)


def test_the_demo_table_puts_it_beside_the_paper_and_says_why_ours_differs():
    rep = {"complete": True, "saturation_intervals_s": [[5.6, 9.0]], "saturated_time_s": 3.4,
           "altitude_departure_m": 4.0, "position_rmse_m": 0.5, "max_position_error_m": 2.0}
    text = demo.table({"roll_disturbance": {**rep, "saturation_intervals_s": []}, "roll_disturbance_paper": rep})
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows.setdefault(cells[0], {})[cells[1]] = cells[2:]
    assert rows["roll_disturbance_paper"]["saturated span [s]"] == ["5.60-9.00", "5.5-10.0", "yes"]
    assert rows["roll_disturbance_paper"]["altitude departure [m]"] == ["4", "10", "yes"]
    assert "half the aileron authority" in rows["roll_disturbance"]["why it differs"][0]
    assert "why it differs" not in rows["roll_disturbance_paper"]
    assert "roll_disturbance_paper" in demo.DEFAULT_SCENARIOS
