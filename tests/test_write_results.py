"""scripts/write_results.py (make results): a section per benchmark output, each one line naming its
make target when the output is absent, and its table when present (the benchmarks' own JSON)."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "write_results.py"


def _write_results(runs: Path, tmp_path: Path) -> str:
    out, readme = tmp_path / "results.md", tmp_path / "README.md"  # never the repository's own
    readme.write_text("# q2p\n<!-- results -->\n<!-- /results -->\n")
    subprocess.run([sys.executable, str(SCRIPT), "--runs", str(runs), "--out", str(out), "--readme", str(readme)],
                   check=True, capture_output=True, text=True, timeout=60)
    return out.read_text()


def test_each_absent_output_is_one_line_naming_its_make_target(tmp_path):
    text = _write_results(tmp_path / "runs", tmp_path)
    for target in ("make bench`", "make bench-robust`", "make bench-realtime`", "make envelope`"):
        assert f"Not run yet: `{target}" in text


def test_present_outputs_give_their_tables(tmp_path):
    runs = tmp_path / "runs"
    (runs / "bench").mkdir(parents=True)
    row = {"reference": "climbing_turn", "cell": "nominal", "rmse_m": 0.05, "steady_error_m": 0.012,
           "max_error_m": 0.09, "failed_solves": 0, "diverged": False, "why": "", "beyond_grid": False}
    (runs / "bench" / "robust.json").write_text(json.dumps({
        "config": {"control_period_s": 0.02, "duration_s": 20.0, "steady_from_s": 15.0, "diverged_m": 20.0},
        "rows": [row], "diverged_cells": 0, "failed_solves": 0, "max_steady_error_m": 0.012}))
    (runs / "envelope").mkdir()
    cell = {"surface": "aileron", "amplitude": 1.0, "duration_s": 0.2, "thrust_to_weight": 2.0, "verdict": "held",
            "tracked_within_1m": True, "max_position_error_m": 0.4, "altitude_departure_m": 0.1,
            "recapture_time_s": 0.0}
    (runs / "envelope" / "envelope.json").write_text(json.dumps({
        "grid": {"thrust_to_weight": [2.0], "surfaces": ["aileron"]}, "pulse_at_s": 2.0, "after_pulse_s": 8.0,
        "criteria": {"lost": "crashed", "recapture_within_m": 1.0}, "cells": [cell], "lost_cells": 0,
        "sizing": {"paper_pulses": [], "paper_pulses_in_grid": [],
                   "smallest_thrust_to_weight_paper_pulses_within_1m": None,
                   "smallest_thrust_to_weight_all_cells_within_1m": 2.0}}))
    text = _write_results(runs, tmp_path)
    assert "| nominal | 1.2 / 9, 0 |" in text
    assert "| 2 | aileron | 1 | 1 | 1 | 0.400 | 0.100 | 0.00 | 0 |" in text
    assert "Not run yet: `make bench`" in text and "Not run yet: `make bench-realtime`" in text


def test_the_env_speed_table_gives_the_anchor_and_each_ratio_to_it(tmp_path):
    runs = tmp_path / "runs"
    (runs / "bench").mkdir(parents=True)
    anchor = {"env_id": "PyFlyt/Fixedwing-Waypoints-v3", "pyflyt_version": "0.29.0", "actions": "uniform",
              "agent_step_period_s": 1 / 30, "env_steps_per_s": 600.0, "realtime_factor": 20.0,
              "realtime_factor_median": 19.0, "rounds": []}
    result = {"backend": "core", "copies": 8, "vector": "one process x8", "env_steps_per_s": 40.0,
              "realtime_factor": 4.0, "realtime_factor_median": 3.8, "ratio_to_anchor": 0.2,
              "ratio_to_anchor_median": 0.19, "process_cpu_ms_per_tick_median": 3.5, "rounds": []}
    (runs / "bench" / "env.json").write_text(json.dumps({"cpus": 2, "speed_probe_ms_start": 30.0,
                                                         "speed_probe_ms_end": 31.0, "anchor": anchor,
                                                         "results": [result]}))
    text = _write_results(runs, tmp_path)
    assert "| core | 8 (one process x8) | 40.0 | 4.00x / 3.80x | 0.200 / 0.190 | 3.50 | - |" in text
    assert "PyFlyt/Fixedwing-Waypoints-v3 (PyFlyt 0.29.0" in text and "real-time factor 20.00x" in text


def test_the_recapture_table_counts_misses_past_the_cold_start(tmp_path):
    runs = tmp_path / "runs"
    (runs / "bench").mkdir(parents=True)
    case = {"time_to_1m_s": 4.28, "overshoot_m": 0.18, "max_tilt_deg": 58.0, "rescues": 0, "deadline_miss_steps": [0]}
    late = dict(case, time_to_1m_s=8.66, rescues=2, deadline_miss_steps=[0, 40, 41])
    (runs / "bench" / "recapture.json").write_text(json.dumps({
        "target_speed_mps": 20.0, "control_period_s": 0.02,
        "cases": {"mimicry_50m_moving": {"recapture_off": late, "recapture_on": case}}}))
    text = _write_results(runs, tmp_path)
    assert "| mimicry_50m_moving | 8.66 / 4.28 | 0.18 | 58.0 | 2 / 0 | 2 / 0 |" in text
