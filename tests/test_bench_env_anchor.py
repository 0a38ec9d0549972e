"""q2p_bench.env's anchor (PyFlyt in a venv of its own): the ratios, the anchor's output read past
pybullet's own prints, the install's failure a skip that says so. No PyFlyt needed here."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from q2p_bench import env as bench_env


def test_ratios_are_the_real_time_factor_over_the_anchors_and_none_without_one():
    record = {"realtime_factor": 4.0, "rounds": [{"realtime_factor": 3.0}, {"realtime_factor": 4.0}]}
    bench_env.add_ratios(record, {"realtime_factor": 20.0}, [10.0, 20.0])
    assert record["ratio_to_anchor"] == pytest.approx(0.2)
    assert record["ratio_to_anchor_rounds"] == pytest.approx([0.3, 0.2])
    assert record["ratio_to_anchor_median"] == pytest.approx(0.25)
    lone = {"realtime_factor": 4.0}
    bench_env.add_ratios(lone, None)
    assert lone["ratio_to_anchor"] is None and "ratio_to_anchor_median" not in lone


def test_the_anchor_round_reads_its_json_past_pybullets_prints(tmp_path, monkeypatch):
    row = {"env_id": "PyFlyt/Fixedwing-Waypoints-v3", "pyflyt_version": "0.29.0", "actions": "uniform",
           "agent_step_period_s": 1 / 30, "steps": 30, "episodes_ended": 0, "wall_s": 0.5, "process_cpu_s": 0.5,
           "env_steps_per_s": 60.0, "realtime_factor": 2.0}
    script = tmp_path / "fake_anchor.py"
    # pybullet's C code prints on the same stdout, and no newline before the JSON after a reset
    script.write_text(f"print('argv[0]=')\nprint('\\x1b[A' + {json.dumps(json.dumps(row))})\n")
    monkeypatch.setattr(bench_env, "ANCHOR_SCRIPT", script)
    got = bench_env.anchor_round(sys.executable, 30, seed=0)
    assert {k: got[k] for k in row} == row and "speed_probe_ms" in got
    summary = bench_env.anchor_summary([got, {**got, "realtime_factor": 1.0}])
    assert summary["realtime_factor"] == 2.0 and summary["realtime_factor_median"] == 1.5


def test_an_install_that_fails_skips_the_anchor_saying_so(tmp_path, monkeypatch, capsys):
    def failing(cmd, *args, **kwargs):
        if "pip" in cmd:
            raise subprocess.CalledProcessError(1, cmd)
        return subprocess.CompletedProcess(cmd, 0, "", "")

    monkeypatch.setattr(bench_env.subprocess, "run", failing)
    assert bench_env.ensure_pyflyt_venv(tmp_path / "venv") is None
    out = capsys.readouterr().out
    assert "anchor: SKIPPED" in out and "registry" in out


def test_the_pin_is_read_from_the_requirements():
    assert bench_env.pinned_pyflyt().count(".") == 2
