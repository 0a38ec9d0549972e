"""`q2p-envelope`: the quick sweep writes the map's JSON and heat maps, the verdict can say lost,
the sizing answer follows the cells, and a cell equals the same case through the ROS graph."""

from __future__ import annotations

import json
import math

import pytest

from q2p_bringup import envelope


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("envelope")
    code = envelope.main(["--quick", "--jobs", "2", "--out", str(out), "--no-progress"])
    return code, out, json.loads((out / "envelope.json").read_text())


def test_the_quick_sweep_writes_the_map(quick):
    code, out, doc = quick
    cells = envelope.QUICK_GRID.cells()
    assert code == 0 and doc["lost_cells"] == 0
    assert len(doc["cells"]) == len(cells) and doc["jobs"] == 2
    for row, cell in zip(doc["cells"], cells, strict=True):  # in the grid's order, whatever finished first
        assert (row["surface"], row["amplitude"], row["duration_s"], row["thrust_to_weight"]) == (
            cell.surface, cell.amplitude, cell.duration_s, cell.thrust_to_weight)
        for key in envelope.METRICS + ("verdict", "lost_reasons", "tracked_within_1m", "max_tilt_deg", "crashed"):
            assert key in row, key
        assert row["verdict"] == "held" and row["margin_warning_s"] is None
        assert 0.0 < row["max_position_error_m"] < envelope.LOST_ERROR_M
    # The pulse was flown and the bigger one moves the quad more.
    small, big = doc["cells"]
    assert big["max_position_error_m"] > small["max_position_error_m"]
    assert doc["sizing"]["paper_pulses_in_grid"] == ["roll disturbance, our X8", "roll disturbance, the paper's doubled aileron"]
    for surface in envelope.QUICK_GRID.surfaces:
        for metric in envelope.METRICS:
            assert (out / f"{surface}_{metric}.png").stat().st_size > 1000


class _ShortCell(envelope.Cell):
    """A cell whose run ends 4 s after its pulse instead of make envelope's 8 s (the graph's tests
    below compare every tick of it): the aileron 100 % 0.2 s cell at thrust-to-weight 1.5 has its
    largest error (0.34 m) at 4.0-4.5 s, is re-engaged at 4.2 s under the reengagement test's
    threshold, and tracks within 10 cm from 5 s on (measured)."""

    @property
    def run_s(self) -> float:
        return self.pulse_end_s + 4.0


def test_a_cell_can_be_lost():
    """The verdict's logic on a real cell: the same cell with a loss threshold below its error."""
    cell = _ShortCell("aileron", 1.0, 0.2, 2.0)
    row = envelope.run_cell(cell, lost_error_m=0.01)
    assert row["verdict"] == "lost" and row["lost_reasons"][0].startswith("error")
    # ... and each of the other reasons.
    assert envelope.verdict(1.0, 0.1, 0.8, crashed=True) == ("lost", ["crashed"])
    state, reasons = envelope.verdict(1.0, 0.8 + envelope.TILT_MARGIN_RAD + 0.01, 0.8, crashed=False)
    assert state == "lost" and reasons[0].startswith("tilt")
    assert envelope.verdict(float("nan"), 0.0, 0.8, crashed=False)[0] == "lost"
    assert envelope.verdict(49.0, 0.8 + envelope.TILT_MARGIN_RAD, 0.8, crashed=False) == ("held", [])


def test_recapture_time():
    import numpy as np

    t = np.arange(0.0, 5.01, 0.5)
    err = np.array([0.1, 0.1, 2.0, 3.0, 1.5, 0.9, 0.5, 0.2, 0.1, 0.1, 0.1])
    assert envelope.recapture_time_s(t, err, after_s=1.0) == pytest.approx(1.5)  # under 1 m from 2.5 s
    assert envelope.recapture_time_s(t, err, after_s=3.0) == 0.0
    err[-1] = 1.0
    assert envelope.recapture_time_s(t, err, after_s=1.0) is None


def test_the_target_is_flyable_from_the_last_time_the_margin_turned_positive():
    import numpy as np

    t = np.arange(0.0, 3.01, 0.5)
    margin = np.array([0.2, -0.1, 0.3, 0.1, 0.0, 0.4, 0.5])
    assert envelope.flyable_from_s(t, margin, after_s=1.0) == pytest.approx(2.5)  # > 0 from 2.5 s on
    assert envelope.flyable_from_s(t, margin, after_s=2.8) == pytest.approx(2.8)  # not before the pulse's end
    assert envelope.flyable_from_s(t, np.full(7, 0.5), after_s=1.0) == pytest.approx(1.0)
    margin[-1] = -0.2
    assert envelope.flyable_from_s(t, margin, after_s=1.0) is None  # beyond the quad at the end
    assert envelope.flyable_from_s(t[:0], margin[:0], after_s=1.0) is None


def test_the_sizing_answer_is_the_smallest_size_that_tracks_every_paper_pulse():
    def row(surface, amp, dur, tw, err):
        return {"surface": surface, "amplitude": amp, "duration_s": dur, "thrust_to_weight": tw,
                "tracked_within_1m": err < 1.0}

    rows = [
        row("elevator", 0.5, 0.2, 1.5, 0.3), row("aileron", 0.5, 0.2, 1.5, 0.4), row("aileron", 1.0, 0.2, 1.5, 3.0),
        row("elevator", 0.5, 0.2, 2.0, 0.2), row("aileron", 0.5, 0.2, 2.0, 0.3), row("aileron", 1.0, 0.2, 2.0, 0.8),
        row("aileron", 1.0, 1.0, 2.0, 9.0),
    ]
    s = envelope.sizing_answer(rows)
    assert s["smallest_thrust_to_weight_paper_pulses_within_1m"] == 2.0
    assert s["per_paper_pulse"]["roll disturbance, our X8"] == 1.5
    assert s["smallest_thrust_to_weight_all_cells_within_1m"] is None  # the 1 s full pulse at 2.0
    rows[5]["tracked_within_1m"] = False
    assert envelope.sizing_answer(rows)["smallest_thrust_to_weight_paper_pulses_within_1m"] is None


def test_the_cell_overrides_set_the_thrust_to_weight_in_both_vehicles():
    o = envelope.Cell("elevator", 0.75, 0.4, 1.5).overrides()
    for node in ("quad_sim", "mpc"):
        assert 4 * o[node]["max_thrust_per_motor_n"] / (2.0 * 9.81) == pytest.approx(1.5)
    assert o["scenario_player"] == {"disturbance_time_s": envelope.PULSE_AT_S, "disturbance_duration_s": 0.4,
                                    "disturbance_fraction": 0.75}


@pytest.mark.ros
@pytest.mark.slow
def test_a_cell_equals_the_same_case_through_the_graph(tmp_path):
    """The loop is the lock-step graph (test_mimicry_loop): a cell's metrics are the graph's."""
    cell = _ShortCell("aileron", 1.0, 0.2, 1.5)
    graph, res = envelope.run_cell_in_graph(cell, tmp_path / "graph")
    assert res.exit_code == 0, res.failure
    misses = {n: k for n, k in res.report["deadline_misses_per_node"].items() if n != "mpc"}
    assert set(misses.values()) <= {0}, misses  # a timed-out lock-step wait would be another run
    loop = envelope.run_cell(cell)
    for key in envelope.METRICS + ("saturation_intervals_s", "max_tilt_deg", "final_error_m", "verdict", "crashed"):
        a, b = graph[key], loop[key]
        assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), (key, a, b)
    assert graph["max_position_error_m"] > 0.01  # the pulse was flown


def test_chatter_is_a_motor_jumping_across_the_range_between_two_steps():
    import numpy as np

    u = np.full((5, 4), 0.5)
    u[1, 2], u[2, 2] = 0.01, 0.99  # one jump up (steps 1 -> 2)
    u[3, 0], u[4, 0] = 0.9, 0.04  # 0.9 is not above 0.95: no jump
    assert envelope.chatter_fraction(u) == pytest.approx(1 / 4)
    assert envelope.chatter_fraction(u[:1]) == 0.0


def test_a_sub_grid_from_the_command_line(monkeypatch, tmp_path):
    seen = {}

    def fake_sweep(cells, jobs, profile, progress, extra):
        seen.update(cells=cells, extra=extra)
        raise SystemExit(0)

    monkeypatch.setattr(envelope, "sweep", fake_sweep)
    with pytest.raises(SystemExit):
        envelope.main(["--thrust-to-weight", "1.5", "--amplitudes", "1.0", "--durations", "0.6", "1.0",
                       "--surfaces", "elevator", "--set", "mpc.reference_governor=false", "--out", str(tmp_path)])
    assert [(c.surface, c.amplitude, c.duration_s, c.thrust_to_weight) for c in seen["cells"]] == [
        ("elevator", 1.0, 0.6, 1.5), ("elevator", 1.0, 1.0, 1.5)]
    assert seen["extra"] == {"mpc": {"reference_governor": False}}


@pytest.mark.ros
@pytest.mark.slow
def test_a_reengagement_is_at_the_same_tick_in_the_loop_and_the_graph(tmp_path):
    """The last resort (q2p_target_model/reengage.py), forced by a threshold under this pulse's
    error (0.34 m): the graph's target model waits for the platform's odometry of each tick and
    re-engages at the tick the loop does, so every metric after it is the loop's too."""
    cell = _ShortCell("aileron", 1.0, 0.2, 1.5)
    extra = {"target_model": {"reengage_error_m": 0.2, "reengage_after_s": 0.2}}
    graph, res = envelope.run_cell_in_graph(cell, tmp_path / "graph", extra=extra)
    assert res.exit_code == 0, res.failure
    loop = envelope.run_cell(cell, extra=extra)
    assert loop["reengagements"] >= 1 and loop["last_reengage_s"] > envelope.PULSE_AT_S
    for key in envelope.METRICS + ("final_error_m", "reengagements", "last_reengage_s", "verdict"):
        a, b = graph[key], loop[key]
        assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), (key, a, b)
    assert res.report["target_reengagements"] == loop["reengagements"]
    assert envelope.run_cell(cell)["reengagements"] == 0  # the profile's threshold (10 m): never here
