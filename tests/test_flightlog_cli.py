"""q2p-flightlog and q2p_target_model.log_import on logs the tests write themselves (a ULog as PX4
writes it, rewritten by pyulog's writer; a DataFlash log from pymavlink's message builders; a
ground station's tlog from pymavlink's MAVLink encoders; tests/log_writers.py), on the ALFA flight
and the q2p CSV, and on broken logs: truncated, time going backwards, a GPS jump (an outlier and a
step), a gap. Each is refused naming the defect or repaired as documented, nothing silently. No ROS."""

from __future__ import annotations

import numpy as np
import pytest
from log_writers import R_M, V_MPS, circle, rewrite_with_pyulog, write_dataflash, write_tlog, write_ulog
from q2p_target_model.flight_log import FlightLogTrajectory, load_flight_log, read_alfa, read_q2p_csv
from q2p_target_model.log_import import LogError, detect_format, import_log

from q2p_bringup import config as cfg
from q2p_bringup import flightlog
from q2p_msgs_py import frames

ALFA = cfg.source_repo() / "data" / "alfa-carbonz-2018-07-18-15-53-31"
WRITERS = {"ulg": write_ulog, "bin": write_dataflash, "tlog": write_tlog}


def _truth_enu():
    t, p, v, _ = circle()
    return t, frames.ned_to_enu_position(p - p[0]), frames.ned_to_enu_position(v)


@pytest.mark.parametrize("kind", ["ulog", "ulog_pyulog", "ulog_gps_only", "dataflash", "tlog", "tlog_mavlink1"])
def test_each_format_reads_the_flight_it_holds(tmp_path, kind):
    path = tmp_path / {"dataflash": "log.bin", "tlog": "log.tlog", "tlog_mavlink1": "log.tlog"}.get(kind, "log.ulg")
    if kind == "dataflash":
        write_dataflash(path)
    elif kind.startswith("tlog"):
        write_tlog(path, mavlink_version=1 if kind == "tlog_mavlink1" else 2)
    else:
        write_ulog(path, gps_only=kind == "ulog_gps_only")
        if kind == "ulog_pyulog":
            rewrite_with_pyulog(path, tmp_path / "again.ulg")
            path = tmp_path / "again.ulg"
    log, findings = import_log(path)
    assert findings == []
    t, p, v = _truth_enu()
    assert np.allclose(log.time_s, t - t[0], atol=1e-6)
    # GPS fixes: 1e-7 deg (1 cm) and a flat-earth writer over 400 m: within 0.5 m.
    assert np.max(np.abs(log.position_enu_m - log.position_enu_m[0] - p)) < 0.5  # local frame or first fix
    # GLOBAL_POSITION_INT carries cm/s: within half of it; the others log floats.
    assert np.max(np.abs(log.velocity_enu_mps - v)) < (0.005 + 1e-9 if kind.startswith("tlog") else 1e-3)
    # Attitude: the coordinated turn the writer logged (heading along the track, bank).
    assert log.q_enu_flu_wxyz is not None
    traj = FlightLogTrajectory(log)
    x = traj.state_ned(10.0)
    heading = np.arctan2(v[100, 0], v[100, 1])  # compass from ENU
    assert abs(frames.wrap_angle_rad(x[frames.YAW] - heading)) < 0.02
    assert abs(x[frames.ROLL] - np.arctan(V_MPS**2 / R_M / 9.81)) < 0.02


def test_gps_only_is_replayed_with_the_attitude_from_the_velocity(tmp_path):
    path = tmp_path / "gps.ulg"
    write_ulog(path, gps_only=True)
    log, _ = import_log(path)
    log.q_enu_flu_wxyz = None  # GPS only: positions and velocities
    x = FlightLogTrajectory(log, attitude="velocity").state_ned(10.0)
    assert abs(x[frames.ROLL] - np.arctan(V_MPS**2 / R_M / 9.81)) < 0.02  # the coordinated-turn bank


@pytest.mark.parametrize("ext", ["ulg", "bin", "tlog"])
def test_a_truncated_log_keeps_its_whole_messages_and_says_so(tmp_path, ext):
    path = tmp_path / f"log.{ext}"
    WRITERS[ext](path)
    data = path.read_bytes()
    path.write_bytes(data[:-7])
    log, findings = import_log(path)
    assert [f.kind for f in findings] == ["truncated"] and "bytes dropped" in str(findings[0])
    assert log.duration_s == pytest.approx(19.9, abs=0.11)


@pytest.mark.parametrize("ext", ["ulg", "bin", "tlog"])
@pytest.mark.parametrize(("broken", "refused", "repaired"), [
    ("backwards", r"time goes backwards at sample 100: 9\.700000 s after 9\.900000 s", "dropped"),
    ("jump", r"GPS jump of 80\.\d m at 10\.000 s", "jumps back, dropped"),
    ("gap", r"1 gap\(s\) longer than 1\.00 s without a sample \(3\.20 s at 4\.90 s\)", "kept 8.10-19.90 s"),
])
def test_a_broken_log_is_refused_naming_the_defect_and_repaired_on_request(tmp_path, ext, broken, refused, repaired):
    path = tmp_path / f"log.{ext}"
    WRITERS[ext](path, broken=broken)
    with pytest.raises(LogError, match=refused):
        import_log(path)
    log, findings = import_log(path, repair=True)
    assert [f.kind for f in findings] == [broken] and repaired in str(findings[0])
    assert np.all(np.diff(log.time_s) > 0) and np.max(np.diff(log.time_s)) < 1.0
    # What is left is the true flight, on its own clock.
    t, p, _ = _truth_enu()
    t_kept = log.time_s + (8.1 if broken == "gap" else 0.0)
    i = np.searchsorted(t, t_kept - 1e-6)
    offset = p[i[0]]
    assert np.max(np.abs(log.position_enu_m - log.position_enu_m[0] - (p[i] - offset))) < 0.5


@pytest.mark.parametrize("ext", ["ulg", "bin", "tlog"])
def test_a_position_step_is_refused_even_with_repair(tmp_path, ext):
    path = tmp_path / f"log.{ext}"
    WRITERS[ext](path, broken="step")
    for repair in (False, True):
        with pytest.raises(LogError, match="this one stays: cut the log around it"):
            import_log(path, repair=repair)


def test_the_replay_refuses_a_broken_log_too(tmp_path):
    path = tmp_path / "log.ulg"
    write_ulog(path, broken="gap")
    with pytest.raises(ValueError, match="gap"):
        load_flight_log(path, "ulog")
    write_ulog(path)
    assert load_flight_log(path, "ulog").duration_s == pytest.approx(19.9)


def test_alfa_and_the_q2p_csv_come_back_exactly(tmp_path):
    alfa, findings = import_log(ALFA)
    assert findings == [] and detect_format(ALFA) == "alfa"
    direct = read_alfa(ALFA)
    for name in ("time_s", "position_enu_m", "velocity_enu_mps", "q_enu_flu_wxyz", "stream_time_s"):
        assert np.array_equal(getattr(alfa, name), getattr(direct, name)), name
    out = tmp_path / "alfa.csv"
    assert flightlog.main(["convert", str(ALFA), str(out), "--end", "116"]) == 0
    again, _ = import_log(out)
    assert again.duration_s == pytest.approx(116.0, abs=0.3)
    assert np.allclose(again.position_enu_m, direct.position_enu_m[: len(again.time_s)], atol=1e-6)


def test_convert_inspect_check_on_each_format(tmp_path, capsys):
    ulog, bin_, tlog = tmp_path / "a.ulg", tmp_path / "a.bin", tmp_path / "a.tlog"
    write_ulog(ulog)
    write_dataflash(bin_)
    write_tlog(tlog)
    for src in (ulog, bin_, tlog, ALFA):
        out = tmp_path / f"{src.name}.csv"
        assert flightlog.main(["convert", str(src), str(out)]) == 0
        assert read_q2p_csv(out).duration_s > 19.0
        assert flightlog.main(["check", str(out)]) == 0  # 20 m/s circles, ALFA's 22 m/s: within
        summary = flightlog.summarize(import_log(src)[0])
        assert summary.airborne_s is not None and summary.gaps_s == [] and summary.has_attitude
    png = tmp_path / "a.png"  # one plot (matplotlib costs ~2 s per figure on a loaded machine)
    assert flightlog.main(["inspect", str(bin_), "--plot", str(png)]) == 0
    assert png.stat().st_size > 10_000
    text = capsys.readouterr().out
    assert "ground speed   min 20.00, median 20.00, max 20.00 m/s" in text
    assert "turn rate      max 5.7 deg/s" in text  # V / R = 0.1 rad/s
    assert "top level speed 50.5 m/s" in text and "within the platform's envelope" in text
    alfa = flightlog.summarize(import_log(ALFA)[0])
    assert alfa.speed_mps[2] == pytest.approx(21.95, abs=0.01) and alfa.turn_rate_dps > 40.0


def test_check_refuses_a_log_faster_than_the_platform(tmp_path, capsys):
    fast = tmp_path / "fast.csv"
    t = np.arange(0.0, 10.0, 0.1)
    v = np.where(t < 5.0, 40.0, 60.0)  # 60 m/s from 5 s: beyond the quad's 50.5 m/s
    east = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 0.1)])
    fast.write_text("time_s,east_m,north_m,up_m,v_east_mps,v_north_mps,v_up_mps\n" + "\n".join(
        f"{a:.2f},{e:.3f},0,100,{b:.1f},0,0" for a, e, b in zip(t, east, v, strict=True)))
    assert flightlog.main(["check", str(fast)]) == flightlog.EXIT_BEYOND
    text = capsys.readouterr().out
    assert "max ground speed 60.0 m/s" in text and "4.90 s faster than the platform" in text
    assert "BEYOND" in text


def test_a_broken_log_exits_2_naming_the_defect(tmp_path, capsys):
    path = tmp_path / "log.bin"
    write_dataflash(path, broken="backwards")
    assert flightlog.main(["convert", str(path), str(tmp_path / "x.csv")]) == flightlog.EXIT_BAD_LOG
    assert "time goes backwards" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()
    assert flightlog.main(["convert", str(path), str(tmp_path / "x.csv"), "--repair"]) == 0
    assert "(repaired)" in (tmp_path / "x.csv").read_text()  # the repair is in the file's comments
    with pytest.raises(LogError, match="unknown log format"):
        detect_format(tmp_path / "log.txt")


# --- tlog: what only a ground station's recording has ----------------------------------------
def _same_flight(a, b):
    assert np.array_equal(a.time_s, b.time_s)
    assert np.array_equal(a.position_enu_m, b.position_enu_m)
    assert np.array_equal(a.velocity_enu_mps, b.velocity_enu_mps)
    assert np.array_equal(a.q_enu_flu_wxyz, b.q_enu_flu_wxyz)


def test_a_tlog_is_read_for_its_autopilot_alone(tmp_path):
    """A second vehicle (system 2, its own boot clock, 2 km north) and the ground station's own
    heartbeats and position on the same link: the autopilot's flight, as if they were not there."""
    alone, shared = tmp_path / "alone.tlog", tmp_path / "shared.tlog"
    write_tlog(alone)
    write_tlog(shared, others=True)
    assert len(shared.read_bytes()) > 1.4 * len(alone.read_bytes())
    log, findings = import_log(shared)
    assert findings == []
    _same_flight(log, import_log(alone)[0])


def test_a_tlog_starts_at_its_first_fix(tmp_path):
    """An autopilot sends GLOBAL_POSITION_INT at lat = lon = 0 until it has a position: not a jump
    from the Gulf of Guinea, the log starts where the fixes do."""
    waiting, clean = tmp_path / "waiting.tlog", tmp_path / "clean.tlog"
    write_tlog(waiting, no_fix_s=3.0)
    write_tlog(clean)
    log, findings = import_log(waiting)
    assert findings == []
    _same_flight(log, import_log(clean)[0])


def test_a_tlog_across_a_reboot_is_read_on_the_receive_times(tmp_path):
    """time_boot_ms restarts at 10 s: the ground station's clock orders the log (20 ms of link
    latency, growing by 0.1 ms a message, in it)."""
    path = tmp_path / "reboot.tlog"
    write_tlog(path, reboot_at_s=10.0)
    log, findings = import_log(path)
    assert findings == []
    t, _, _ = _truth_enu()
    assert np.allclose(log.time_s, t + 1e-4 * np.arange(len(t)) - t[0], atol=1e-5)
    clean = tmp_path / "clean.tlog"
    write_tlog(clean)
    assert np.array_equal(log.position_enu_m, import_log(clean)[0].position_enu_m)


def test_a_tlog_without_positions_is_refused_naming_what_is_missing(tmp_path, capsys):
    path = tmp_path / "attitude_only.tlog"
    write_tlog(path, positions=False)
    with pytest.raises(LogError, match=r"no GLOBAL_POSITION_INT in the tlog.*\(messages: ATTITUDE, HEARTBEAT\)"):
        import_log(path)
    for command in (["check", str(path)], ["inspect", str(path), "--plot", str(tmp_path / "x.png")]):
        assert flightlog.main(command) == flightlog.EXIT_BAD_LOG
        assert "no GLOBAL_POSITION_INT" in capsys.readouterr().err


def test_a_tlog_is_recognised_by_its_name_and_by_its_content(tmp_path):
    path = tmp_path / "flight.tlog"
    write_tlog(path)
    assert detect_format(path) == "tlog"
    renamed = tmp_path / "flight.raw"  # as some ground stations name them
    renamed.write_bytes(path.read_bytes())
    assert detect_format(renamed) == "tlog"
    not_one = tmp_path / "other.raw"
    not_one.write_bytes(path.read_bytes()[8:])  # the frames without their timestamps
    with pytest.raises(LogError, match="unknown log format"):
        detect_format(not_one)
    named_otherwise = tmp_path / "flight.log"
    named_otherwise.write_bytes(path.read_bytes())
    out = tmp_path / "flight.csv"
    assert flightlog.main(["convert", str(named_otherwise), str(out), "--format", "tlog"]) == 0
    assert read_q2p_csv(out).duration_s == pytest.approx(19.9)


@pytest.mark.parametrize(("broken", "named"), [
    ("backwards", "time goes backwards at sample 100"),
    ("jump", "GPS jump of 80.0 m at 10.000 s"),
    ("gap", "1 gap(s) longer than 1.00 s"),
    ("step", "GPS jump of 80.0 m at 10.000 s"),
    ("truncated", "the file ends inside a message"),
])
def test_check_and_inspect_name_a_broken_tlog_and_repair_it(tmp_path, capsys, broken, named):
    path = tmp_path / "broken.tlog"
    write_tlog(path, broken=None if broken == "truncated" else broken)
    if broken == "truncated":
        path.write_bytes(path.read_bytes()[:-7])
    plot = ["--plot", str(tmp_path / "x.png")]
    for command in ("check", "inspect"):
        code = flightlog.main([command, str(path), *(plot if command == "inspect" else [])])
        captured = capsys.readouterr()
        if broken == "truncated":  # repaired always: the whole messages are the log
            assert code == flightlog.EXIT_OK and f"truncated at 19.900 s: {named}" in captured.out
        else:
            assert code == flightlog.EXIT_BAD_LOG and named in captured.err
    code = flightlog.main(["check", str(path), "--repair"])
    captured = capsys.readouterr()
    if broken == "step":  # a position reset is never repaired: cut the log around it
        assert code == flightlog.EXIT_BAD_LOG and "cut the log around it" in captured.err
    else:
        assert code == flightlog.EXIT_OK and f"q2p-flightlog: {broken} at" in captured.out
        assert "(repaired)" in captured.out and "within the platform's envelope" in captured.out


def test_the_target_model_replays_a_tlog(tmp_path):
    from q2p_target_model.config import TargetConfig
    from q2p_target_model.target import Target

    path = tmp_path / "flight.tlog"
    write_tlog(path)
    target = Target.from_config(TargetConfig.from_values({
        "source": "flight_log", "flight_log_path": str(path), "flight_log_format": "tlog",
        "flight_log_keep_position": True}))
    assert target.config.flight_log_format == "tlog"
    x0 = target.engage_at_spawn()
    steps = target.advance(2_000_000_000)
    assert len(steps) >= 10 and steps[-1][0] == 2_000_000_000
    t, p, v, _ = circle()
    for x, p_true in ((x0, p[0]), (steps[-1][1], p[20])):  # at the logged positions (the first fix is 0)
        assert np.max(np.abs(x[frames.POS] - (p_true - p[0]))) < 0.5
    x = steps[-1][1]
    assert np.linalg.norm(frames.velocity_world_from_state_ned(x)[:2]) == pytest.approx(V_MPS, abs=0.1)
    assert x[frames.ROLL] == pytest.approx(np.arctan(V_MPS**2 / R_M / 9.81), abs=0.02)  # the logged bank
    broken = tmp_path / "gap.tlog"
    write_tlog(broken, broken="gap")
    with pytest.raises(ValueError, match="flight_log_path.*gap"):
        Target.from_config(TargetConfig.from_values({"source": "flight_log", "flight_log_path": str(broken),
                                                     "flight_log_format": "tlog"}))


def test_the_launcher_plans_a_run_on_a_tlog(tmp_path):
    """The launcher's start check loads the tlog as the target model would, and judges it."""
    from q2p_bringup import launch

    path = tmp_path / "flight.tlog"
    write_tlog(path)
    sets = [f"target_model.flight_log_path={path}", "target_model.flight_log_format=tlog", "target_model.flight_log_end_s=-1"]
    opts = launch.RunOptions(profile="sim", scenario="real_flight", out_dir=tmp_path / "run", overrides=launch.parse_set(sets))
    check = launch.plan_run(opts, env={"ROS_DOMAIN_ID": "7"}).target_check
    assert check["source"] == "flight_log" and not check["refusals"] and check["first_beyond"] is None
    assert not check["warnings"] and check["airborne_s"] == pytest.approx((0.0, 19.9))  # read, and judged whole
