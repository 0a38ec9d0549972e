"""The report's metrics on a synthetic bag with known answers (no ROS graph)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from q2p_bringup.synthetic import SyntheticRun
from q2p_msgs_py.status import MpcStatus, SolveStatus

from q2p_bringup import metrics, report


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic")
    run = SyntheticRun()
    run.write(out / "bag").close()
    return run, out


def test_tracking_error_matches_the_offset_we_put_in(synthetic):
    run, out = synthetic
    data = report.load_run(out / "bag")
    ticks = run.ticks_ns()
    # Re-sent first ticks are copies: one sample per stamp.
    assert len(data.platform) == len(ticks)
    rep = report.compute_report(data, scenario="synthetic")
    t_s = ticks / 1e9
    expected_z = np.mean((run.z_amplitude_m * np.sin(2 * np.pi * t_s / run.z_period_s)) ** 2)
    assert rep["position_mse_m2"]["x"] == pytest.approx(run.offset_north_m**2, rel=1e-9)
    assert rep["position_mse_m2"]["y"] == pytest.approx(0.0, abs=1e-12)
    assert rep["position_mse_m2"]["z"] == pytest.approx(expected_z, rel=1e-6)
    assert rep["max_position_error_m"] == pytest.approx(np.hypot(run.offset_north_m, run.z_amplitude_m), rel=1e-6)
    assert rep["altitude_departure_m"] == pytest.approx(run.z_amplitude_m, rel=1e-6)
    assert rep["samples"] == len(ticks)


def test_saturation_interval_and_time(synthetic):
    run, out = synthetic
    rep = report.compute_report(report.load_run(out / "bag"))
    a, b = run.saturated_s
    assert rep["saturation_intervals_s"] == [[pytest.approx(a), pytest.approx(b)]]
    assert rep["saturated_time_s"] == pytest.approx(b - a)
    assert rep["saturation_fraction"] == pytest.approx((b - a) / (run.duration_s + run.tick_s))


def test_status_counters_solve_times_and_timing(synthetic):
    run, out = synthetic
    rep = report.compute_report(report.load_run(out / "bag"), mode="lockstep", wall_time_s=1.0)
    assert rep["mpc_solve_ms"]["median"] == pytest.approx(run.solve_ms)
    assert rep["mpc_solve_ms"]["max"] == pytest.approx(run.solve_ms)
    assert rep["deadline_misses"] == run.deadline_misses
    assert rep["deadline_misses_per_node"] == {"mpc": run.deadline_misses, "quad_sim": 0}
    assert rep["rejected_messages"] == {"mpc": 0, "quad_sim": run.rejected_total}
    assert rep["sim_time_s"] == pytest.approx(run.duration_s)
    # Receive times advance 1 ms per tick in the synthetic bag: 12 s of sim in 0.6 s.
    assert rep["realtime_factor"] == pytest.approx(run.duration_s / (len(run.ticks_ns()) - 1) / 1e-3)


def test_until_cuts_the_ticks_taken_while_stopping(synthetic):
    run, out = synthetic
    cut = report.compute_report(report.load_run(out / "bag", until_ns=6 * 10**9))
    assert cut["sim_time_s"] == pytest.approx(6.0)
    assert cut["saturated_time_s"] == pytest.approx(0.5 + 0.02)  # 5.5 .. 6.0 inclusive


def test_report_files_have_every_key(synthetic, tmp_path):
    _, out = synthetic
    written = report.report_from_bag(tmp_path, bag_dir=out / "bag", scenario="synthetic", profile="sim", mode="lockstep", wall_time_s=2.0)
    on_disk = json.loads((tmp_path / "report.json").read_text())
    assert on_disk == written
    for key in (
        "scenario", "profile", "mode", "sim_time_s", "wall_time_s", "realtime_factor", "position_mse_m2",
        "position_rmse_m", "max_position_error_m", "saturation_fraction", "saturated_time_s",
        "saturation_intervals_s", "altitude_departure_m", "mpc_solve_ms", "deadline_misses",
        "rejected_messages",
    ):
        assert key in on_disk, key
    assert set(on_disk["mpc_solve_ms"]) >= {"median", "p99", "max"}
    md = (tmp_path / "report.md").read_text()
    assert "| max_position_error_m |" in md and "/q2p/platform/odom" in md
    for name in ("positions", "velocities", "motors", "tracks_3d", "tracking_error"):
        png = tmp_path / "plots" / f"{name}.png"
        assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_interpolated_target_is_exact_for_straight_flight():
    t = np.array([0, 10, 20], dtype=np.int64) * 10**6
    x = np.zeros((3, 12))
    x[:, 0] = [0.0, 1.0, 2.0]
    track = metrics.Track.from_samples(t, x)
    pos, valid = metrics.positions_at(track, np.array([5, 20, 25], dtype=np.int64) * 10**6)
    assert valid.tolist() == [True, True, False]
    assert pos[0, 0] == pytest.approx(0.5) and pos[1, 0] == 2.0 and np.isnan(pos[2, 0])


def test_saturation_merges_short_gaps_and_counts_lower_bound():
    t = np.arange(10, dtype=np.int64) * 20 * 10**6
    u = np.full((10, 4), 0.5)
    u[2:4, 0] = 1.0
    u[5:7, 1] = 0.0  # one unsaturated tick between: merged into one interval
    sat = metrics.saturation(t, u, merge_gap_s=0.05)
    assert sat["saturation_intervals_s"] == [[pytest.approx(0.04), pytest.approx(0.14)]]
    assert sat["saturated_time_s"] == pytest.approx(0.08)
    assert sat["saturation_upper_fraction"] == pytest.approx(0.04 / 0.2)
    apart = metrics.saturation(t, u, merge_gap_s=0.0)
    assert len(apart["saturation_intervals_s"]) == 2


def test_empty_run_gives_nan_not_a_crash(tmp_path):
    from q2p_bringup.bag import BagWriter

    BagWriter(tmp_path / "bag").close()
    rep = report.report_from_bag(tmp_path, complete=False, failure="node 'mpc' died")
    assert rep["complete"] is False and rep["max_position_error_m"] is None
    assert json.loads((tmp_path / "report.json").read_text())["failure"] == "node 'mpc' died"


def test_loop_latency_splits_a_tick_into_its_hops():
    tick = 20_000_000
    stamps = {"/clock": [], "/a": [], "/b": []}
    for k in range(10):
        t0 = k * 10_000_000_000 // 1000  # each tick takes 10 ms of wall time
        stamps["/clock"].append((k * tick, t0))
        stamps["/a"].append((k * tick, t0 + 2_000_000))
        stamps["/b"].append((k * tick, t0 + 7_000_000))
    lat = metrics.loop_latency_ms(stamps, ["/clock", "/a", "/b"], "/clock")
    assert lat["clock->a"]["median"] == pytest.approx(2.0)
    assert lat["a->b"]["median"] == pytest.approx(5.0)
    assert lat["b->next_clock"]["median"] == pytest.approx(3.0)


def _run_with_bridge(engaged_flags):
    """A platform 5 m off the target for the first second (the hand-over), 0.1 m off after."""
    t_ns = np.arange(0, 3_000_000_000, 20_000_000, dtype=np.int64)
    target = np.zeros((t_ns.size, 12))
    platform = target.copy()
    platform[:, 0] = np.where(t_ns < 1_000_000_000, 5.0, 0.1)
    status_t = list(range(0, 3_000_000_000, 500_000_000))
    return report.RunData(
        platform=metrics.Track.from_samples(t_ns, platform),
        target=metrics.Track.from_samples(t_ns, target),
        motor_t_ns=t_ns,
        motor_values=np.full((t_ns.size, 4), 0.5),
        clock_ns=np.array([], dtype=np.int64),
        clock_recv_ns=np.array([], dtype=np.int64),
        statuses={"mavlink_bridge": [{"engaged": e} for e in engaged_flags(status_t)]},
        status_stamps_ns={"mavlink_bridge": status_t},
    )


def test_field_metrics_count_only_the_engaged_window():
    run = _run_with_bridge(lambda ts: [t >= 1_000_000_000 for t in ts])
    rep = report.compute_report(run, profile="rehearsal", mode="realtime")
    assert rep["tracking_window"].startswith("bridge engaged")
    assert rep["max_position_error_m"] == pytest.approx(0.1)
    assert rep["max_position_error_whole_run_m"] == pytest.approx(5.0)
    never = report.compute_report(_run_with_bridge(lambda ts: [False for _ in ts]))
    assert never["samples"] == 0  # nothing was mimicked, nothing is claimed


def test_sim_metrics_count_the_whole_run():
    run = _run_with_bridge(lambda ts: [True for _ in ts])
    run.statuses, run.status_stamps_ns = {}, {}
    rep = report.compute_report(run, profile="sim")
    assert rep["tracking_window"] == "whole run"
    assert rep["max_position_error_m"] == pytest.approx(5.0)


# --- the mimicry margin's warning time and false alarms (metrics.margin_warning) ------------
def _series(duration_s=20.0, step_s=0.02):
    t_ns = np.arange(int(round(duration_s / step_s)) + 1, dtype=np.int64) * int(round(step_s * 1e9))
    return t_ns, t_ns / 1e9


def test_margin_warning_time_and_false_alarms_on_synthetic_series():
    t_ns, t = _series()
    # The margin goes <= 0 at 2.0-2.5 s (nothing follows: a false alarm), at 8.0-12.0 s (the error
    # passes 1 m at 9.5 s: warned 1.5 s ahead), and flickers at 15.0 and 15.1 s (one episode, false).
    margin = np.full(t.size, 0.4)
    margin[(t >= 2.0) & (t < 2.5)] = -0.1
    margin[(t >= 8.0) & (t < 12.0)] = -0.5
    margin[np.isclose(t, 15.0) | np.isclose(t, 15.1)] = 0.0
    error = np.where((t >= 9.5) & (t < 11.0), 3.0, 0.2)
    out = metrics.margin_warning(t_ns, margin, t_ns, error)
    assert out["margin_alarms"] == 3
    assert out["margin_false_alarms"] == 2
    assert out["margin_warning_time_s"] == pytest.approx(1.5)
    assert out["margin_missed"] == 0
    assert out["margin_alarm_intervals_s"][1] == [pytest.approx(8.0), pytest.approx(12.0)]
    assert out["error_excursions_s"] == [[pytest.approx(9.5), pytest.approx(11.0)]]
    assert out["margin_min"] == pytest.approx(-0.5)


def test_an_alarm_ending_within_the_follow_window_still_warns():
    t_ns, t = _series()
    margin = np.where((t >= 5.0) & (t < 6.0), -0.2, 0.3)  # ends at 6 s, the error comes at 8 s
    error = np.where(t >= 8.0, 2.0, 0.0)
    out = metrics.margin_warning(t_ns, margin, t_ns, error)
    assert out["margin_false_alarms"] == 0 and out["margin_warning_time_s"] == pytest.approx(3.0)
    # 3.5 s later is outside the 3 s window: a false alarm, and the error was missed.
    out = metrics.margin_warning(t_ns, margin, t_ns, np.where(t >= 9.5, 2.0, 0.0))
    assert out["margin_false_alarms"] == 1 and out["margin_missed"] == 1
    assert np.isnan(out["margin_warning_time_s"])


def test_a_late_margin_gives_a_negative_warning_time_and_none_no_time():
    t_ns, t = _series()
    error = np.where((t >= 4.0) & (t < 9.0), 2.0, 0.0)
    late = np.where(t >= 5.0, -1.0, 0.5)
    out = metrics.margin_warning(t_ns, late, t_ns, error)
    assert out["margin_warning_time_s"] == pytest.approx(-1.0) and out["margin_missed"] == 1
    out = metrics.margin_warning(t_ns, np.full(t.size, 0.5), t_ns, error)
    assert out["margin_alarms"] == 0 and out["margin_missed"] == 1 and np.isnan(out["margin_warning_time_s"])
    out = metrics.margin_warning(t_ns, np.full(t.size, 0.5), t_ns, np.zeros(t.size))
    assert out["margin_alarms"] == out["margin_false_alarms"] == out["margin_missed"] == 0


def test_the_report_reads_the_margin_from_the_mpc_status():
    t_ns, t = _series(10.0)
    platform = np.zeros((t.size, 12))
    platform[:, 0] = np.where(t >= 6.0, 2.0, 0.0)  # 2 m off from 6 s
    target = np.zeros((t.size, 12))
    margin = np.where(t >= 5.0, -0.3, 0.4)
    run = report.RunData(
        platform=metrics.Track.from_samples(t_ns, platform), target=metrics.Track.from_samples(t_ns, target),
        motor_t_ns=t_ns, motor_values=np.full((t.size, 4), 0.5), clock_ns=t_ns, clock_recv_ns=t_ns,
        statuses={"mpc": [MpcStatus(solves=k + 1, solve=SolveStatus("Solve_Succeeded", 1, True, "", 0.0, 1.0, float(m)),
                                    rescues=2).values() for k, m in enumerate(margin)]},
        status_stamps_ns={"mpc": t_ns.tolist()},
    )
    rep = report.compute_report(run)
    assert rep["margin_warning_time_s"] == pytest.approx(1.0)
    assert rep["margin_false_alarms"] == 0 and rep["mpc_rescues"] == 2
    assert "margin_warning_time_s" in report.report_markdown(rep)


def test_live_tracking_error_interpolates_the_target_between_its_samples():
    from q2p_bringup.recorder import tracking_error_at

    def sample(north_m, t_ms):
        x = np.zeros(12)
        x[0] = north_m
        return x, t_ms * 1_000_000

    # The target at 120 Hz flying 18 m/s north (0.15 m per step), newest first; the platform 0.5 m east.
    targets = [sample(0.15 * k, 1000 * k / 120) for k in range(12, 0, -1)]
    t_p = 50_000_000  # between steps 6 (50.0 ms) exactly: on a sample
    assert tracking_error_at([0.9, 0.5, 0.0], t_p, targets) == pytest.approx(0.5)
    t_p = 55_000_000  # 5 ms past step 6: the target at 0.9 + 18 * 0.005 = 0.99 m
    assert tracking_error_at([0.99, 0.0, 0.0], t_p, iter(targets)) == pytest.approx(0.0, abs=1e-9)
    assert tracking_error_at([0.0, 0.0, 0.0], 200_000_000, targets) is None  # not there yet
    assert tracking_error_at([0.0, 0.0, 0.0], 1_000_000, targets) is None  # older than all held


def test_heading_error_wraps_and_interpolates_the_targets_yaw_unwrapped():
    """The target turns through +-pi between its 120 Hz samples; the platform, 50 Hz, is 5 deg
    behind it: 5 deg everywhere, not 355 deg where the target's yaw wraps."""
    from q2p_msgs_py import frames

    rate_rps = 0.5
    t_target = np.arange(0, 1_000_000_000 * 8, 8_333_333, dtype=np.int64)
    t_platform = np.arange(0, 1_000_000_000 * 8, 20_000_000, dtype=np.int64)
    x_target = np.zeros((t_target.size, 12))
    x_target[:, frames.YAW] = frames.wrap_angle_rad(2.5 + rate_rps * t_target * 1e-9)
    x_platform = np.zeros((t_platform.size, 12))
    x_platform[:, frames.YAW] = frames.wrap_angle_rad(2.5 + rate_rps * t_platform * 1e-9 - np.radians(5.0))
    t, err = metrics.heading_error_rad(
        metrics.Track.from_samples(t_platform, x_platform), metrics.Track.from_samples(t_target, x_target)
    )
    assert t.size == np.count_nonzero(t_platform <= t_target[-1])
    np.testing.assert_allclose(np.degrees(err), -5.0, atol=1e-6)
    # The report carries it as percentiles of its size.
    assert metrics.percentile_stats(np.degrees(np.abs(err)))["max"] == pytest.approx(5.0, abs=1e-6)
