"""q2p-flightlog check and the launcher's start check of a flight-log target judge a log by what
the quad can fly (q2p_bringup.log_envelope: the mimicry margin's thrust, tilt and body rate, the
downward acceleration against g, top speed and climb), on synthetic logs written as q2p CSV
(tests/log_writers.py): each manoeuvre beyond is found, named and timed, and refused at the start
unless allowed; a gentle flight is within; a replay time scale makes aerobatics flyable. No ROS
(the in-process loop included)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from log_writers import bump, from_acceleration
from q2p_msgs_py.params import ParameterError
from q2p_target_model.config import TargetConfig
from q2p_target_model.flight_log import FlightLogTrajectory, read_q2p_csv, write_q2p_csv
from q2p_target_model.target import make_source

from q2p_bringup import config as cfg
from q2p_bringup import flightlog, launch, log_envelope, report

G = 9.81
LOOP_RADIUS_M, LOOP_SPEED_MPS, LOOP_START_S = 45.0, 30.0, 5.0


def pull_up(t, v):
    """Level at 20 m/s, a 3 g pull-up at 10-12 s (2 g up beyond the 1 g of level flight), levelled
    off gently after it."""
    return [0.0, 0.0, bump(t, 10.0, 2.0, 2.0 * G) - bump(t, 13.0, 8.0, 0.5 * G)]


def snap_reversal(t, v):
    """Level at 20 m/s; at 10 s pushed to near weightlessness (0.9 g down), snapped at 11.2-11.4 s to
    0.9 g up: the jerk over a small thrust needs a body rate the quad does not have."""
    x = t - 10.0
    if x < 0.0 or x > 2.6:
        a = 0.0
    elif x < 0.2:
        a = -0.9 * G * math.sin(math.pi * x / 0.4) ** 2
    elif x < 1.2:
        a = -0.9 * G
    elif x < 1.4:
        a = -0.9 * G + 1.8 * G * math.sin(math.pi * (x - 1.2) / 0.4) ** 2
    elif x < 2.4:
        a = 0.9 * G
    else:
        a = 0.9 * G * math.cos(math.pi * (x - 2.4) / 0.4) ** 2
    return [0.0, 0.0, a]


def push_over(t, v):
    """Level at 20 m/s, a push-over accelerating down at up to 1.5 g at 10-11.5 s, recovered gently."""
    return [0.0, 0.0, -bump(t, 10.0, 1.5, 1.5 * G) + bump(t, 11.5, 4.5, 0.5 * G)]


def bank_turn(t, v):
    """Level at 18 m/s, from 5 s a 15 deg bank turn (g tan 15 deg across the track)."""
    if t < 5.0:
        return [0.0, 0.0, 0.0]
    across = np.array([-v[1], v[0], 0.0]) / math.hypot(v[0], v[1])
    return G * math.tan(math.radians(15.0)) * across


def loops(t, v):
    """Level at 30 m/s, from 5 s two inside loops of 45 m radius (2 g centripetal), level after."""
    if t < LOOP_START_S or t > LOOP_START_S + 2 * 2 * math.pi * LOOP_RADIUS_M / LOOP_SPEED_MPS:
        return [0.0, 0.0, 0.0]
    towards_centre = np.array([0.0, -v[2], v[1]]) / np.linalg.norm(v)  # in the north-up plane
    return float(np.dot(v, v)) / LOOP_RADIUS_M * towards_centre


MANOEUVRES = {
    # name: (acceleration, initial ENU velocity, duration, criterion beyond, its window [s])
    "pull_up": (pull_up, [0.0, 20.0, 0.0], 30.0, "thrust", (10.0, 12.0)),
    "snap_reversal": (snap_reversal, [0.0, 20.0, 0.0], 25.0, "body_rate", (10.0, 12.6)),
    "push_over": (push_over, [0.0, 20.0, 0.0], 25.0, "descent", (10.0, 11.5)),
}


def _write(tmp_path, name, accel, v0, duration_s):
    path = tmp_path / f"{name}.csv"
    write_q2p_csv(from_acceleration(duration_s, v0, accel), path, comment=name)
    return path


def _lines(text: str) -> dict[str, str]:
    """check's output: the first line of each criterion and the verdict, by name."""
    out = {}
    for line in text.splitlines():
        key = line.split(" ", 1)[0]
        if key and key not in out:
            out[key] = line
    return out


def _plan_flight_log(tmp_path, path, allow: bool = False, *extra: str):
    sets = [f"target_model.flight_log_path={path}", "target_model.flight_log_format=q2p_csv",
            "target_model.flight_log_end_s=-1", *extra]
    opts = launch.RunOptions(profile="sim", scenario="real_flight", out_dir=tmp_path / "run",
                             overrides=launch.parse_set(sets), allow_beyond_envelope=allow)
    return launch.plan_run(opts, env={"ROS_DOMAIN_ID": "7"})


@pytest.mark.parametrize("name", sorted(MANOEUVRES))
def test_a_manoeuvre_beyond_the_quad_is_found_named_timed_and_refused(tmp_path, capsys, name):
    accel, v0, duration, criterion, (t0, t1) = MANOEUVRES[name]
    path = _write(tmp_path, name, accel, v0, duration)
    assert flightlog.main(["check", str(path)]) == flightlog.EXIT_BEYOND
    lines = _lines(capsys.readouterr().out)
    assert "BEYOND the platform's envelope" in lines["verdict"]
    # The criterion's share is above 0 and its worst moment lies within the manoeuvre.
    share = float(lines[criterion].split()[1])
    worst_s = float(lines[criterion].split(" at ")[1].split(" s")[0])
    assert share > 0.0 and t0 <= worst_s <= t1, lines[criterion]
    for other in ("speed", "climb"):
        assert lines[other].split()[1] == "0.0", lines[other]  # beyond only where the manoeuvre is
    if name == "pull_up":  # a vertical thrust: nothing but the thrust is beyond
        assert all(lines[c].split()[1] == "0.0" for c in ("descent", "tilt", "body_rate"))
    if name == "snap_reversal":  # within in thrust, tilt and descent: only the rate
        assert all(lines[c].split()[1] == "0.0" for c in ("descent", "tilt", "thrust"))
    if name == "push_over":  # the thrust is small: within; pointing down is beyond in tilt too
        assert lines["thrust"].split()[1] == "0.0"
    first = lines["verdict"].split("first at ")[1]
    assert t0 <= float(first.split(" s ")[0]) <= t1, first

    # The launcher's start check: refused naming the first moment, the criterion and the override.
    with pytest.raises(cfg.ConfigError, match=r"beyond the platform .* first at (\d+\.\d+) s \((\w+):") as refused:
        _plan_flight_log(tmp_path, path)
    message = str(refused.value)
    assert criterion in message and "--allow-beyond-envelope" in message and "flight_log_time_scale" in message
    at_s = float(message.split("first at ")[1].split(" s ")[0])
    assert t0 <= at_s <= t1, message
    plan = _plan_flight_log(tmp_path, path, True)
    check = plan.target_check
    assert check["source"] == "flight_log" and check["refusals"] and check["beyond_share"][criterion] > 0.0
    assert plan.flight_log_report()["flight_log"]["first_beyond"] == check["first_beyond"]


def test_q2p_launch_exits_2_on_a_log_beyond_before_anything_starts(tmp_path, capsys, monkeypatch):
    accel, v0, duration, _, _ = MANOEUVRES["push_over"]
    path = _write(tmp_path, "push_over", accel, v0, duration)

    def no_start(plan, opts):
        raise AssertionError("the run was started")

    monkeypatch.setattr(launch, "execute", no_start)
    code = launch.main(["--scenario", "real_flight", "--out", str(tmp_path / "run"),
                        "--set", f"target_model.flight_log_path={path}", "--set", "target_model.flight_log_format=q2p_csv",
                        "--set", "target_model.flight_log_end_s=-1"])
    assert code == launch.EXIT_CONFIG == 2
    err = capsys.readouterr().err
    assert "first at 10." in err and "--allow-beyond-envelope" in err, err


def test_a_gentle_flight_is_within(tmp_path, capsys):
    path = _write(tmp_path, "turn", bank_turn, [0.0, 18.0, 0.0], 40.0)
    assert flightlog.main(["check", str(path)]) == flightlog.EXIT_OK
    lines = _lines(capsys.readouterr().out)
    assert lines["verdict"] == "verdict        within the platform's envelope"
    assert all(lines[c].split()[1] == "0.0" for c in ("speed", "climb", "descent", "thrust", "tilt", "body_rate"))
    assert "worst 15 deg against 60 deg" in lines["tilt"]  # the bank is the thrust's tilt
    assert "within from 1 " in lines["time"]
    check = _plan_flight_log(tmp_path, path).target_check
    assert check["source"] == "flight_log" and not check["refusals"] and check["first_beyond"] is None


def _proposed_scale(text: str) -> float:
    return float(_lines(text)["time"].split("within from ")[1].split(" ")[0])


def test_loops_are_beyond_as_recorded_and_within_at_the_proposed_time_scale(tmp_path, capsys):
    path = _write(tmp_path, "loops", loops, [0.0, LOOP_SPEED_MPS, 0.0], 30.0)
    assert flightlog.main(["check", str(path)]) == flightlog.EXIT_BEYOND
    text = capsys.readouterr().out
    lines = _lines(text)
    # 2 g centripetal: 3 g at the bottom, 2 g down at the top.
    assert float(lines["thrust"].split()[1]) > 0.0 and float(lines["descent"].split()[1]) > 0.0
    scale = _proposed_scale(text)
    assert scale > 1.0
    assert flightlog.main(["check", str(path), "--time-scale", f"{scale:g}"]) == flightlog.EXIT_OK
    lines = _lines(capsys.readouterr().out)
    assert f"time scale {scale:g} (1: as recorded)" in lines["replay"]
    assert lines["verdict"] == "verdict        within the platform's envelope"
    # The smallest: the scale before it in the list is beyond (a re-evaluation, not a formula).
    scales = log_envelope.TIME_SCALES
    below = scales[scales.index(scale) - 1]
    assert flightlog.main(["check", str(path), "--time-scale", f"{below:g}"]) == flightlog.EXIT_BEYOND
    capsys.readouterr()
    # And the launcher takes the log at that scale; the run's report says which.
    plan = _plan_flight_log(tmp_path, path, False, f"target_model.flight_log_time_scale={scale:g}")
    assert not plan.target_check["refusals"]
    entry = plan.flight_log_report()["flight_log"]
    assert entry["flight_log_time_scale"] == scale and entry["first_beyond"] is None
    assert f"flight_log_time_scale: {scale:g}" in report.report_markdown(plan.flight_log_report())


def test_the_replay_at_a_time_scale_is_the_same_path_slower(tmp_path):
    path = _write(tmp_path, "loops", loops, [0.0, LOOP_SPEED_MPS, 0.0], 30.0)
    log = read_q2p_csv(path)
    s = 2.5
    base = FlightLogTrajectory(log, 2.0, 20.0, attitude="velocity")
    slow = FlightLogTrajectory(log, 2.0, 20.0, attitude="velocity", time_scale=s)
    assert slow.end_s - slow.start_s == pytest.approx(s * (base.end_s - base.start_s))
    tau = np.linspace(0.0, base.end_s - base.start_s, 50)
    x1, xs = base.states_ned(base.start_s + tau), slow.states_ned(slow.start_s + s * tau)
    assert np.allclose(xs[:, :3], x1[:, :3], atol=1e-9)  # the same positions, S times later
    assert np.allclose(slow.velocity_ned(slow.start_s + s * tau), base.velocity_ned(base.start_s + tau) / s, atol=1e-9)
    assert np.allclose(xs[:, 3:6], x1[:, 3:6] / s, atol=1e-9)  # body velocities
    assert np.allclose(xs[:, 9:12], x1[:, 9:12] / s, atol=1e-6)  # body rates
    # Through the config, as the target_model node builds its source.
    values = {"source": "flight_log", "flight_log_path": str(path), "flight_log_format": "q2p_csv"}
    source = make_source(TargetConfig.from_values({**values, "flight_log_time_scale": s}))
    plain = make_source(TargetConfig.from_values(values))
    assert source.trajectory.end_s - source.trajectory.start_s == pytest.approx(s * log.duration_s)
    assert np.allclose(source.trajectory.velocity_ned(s * 7.0), plain.trajectory.velocity_ned(7.0) / s, atol=1e-9)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_a_bad_time_scale_is_refused_by_name(tmp_path, capsys, bad):
    with pytest.raises(ParameterError, match="flight_log_time_scale"):
        TargetConfig.from_values({"flight_log_time_scale": bad})
    path = _write(tmp_path, "turn", bank_turn, [0.0, 18.0, 0.0], 10.0)
    with pytest.raises(ValueError, match="time_scale"):
        FlightLogTrajectory(read_q2p_csv(path), time_scale=bad)
    with pytest.raises(SystemExit) as exited:
        flightlog.main(["check", str(path), "--time-scale", str(bad)])
    assert exited.value.code == 2 and "--time-scale" in capsys.readouterr().err
    with pytest.raises(cfg.ConfigError, match="flight_log_time_scale"):
        _plan_flight_log(tmp_path, path, False, f"target_model.flight_log_time_scale={bad}")


def test_inspect_shades_where_the_log_is_beyond(tmp_path, capsys):
    path = _write(tmp_path, "pull_up", pull_up, [0.0, 20.0, 0.0], 30.0)
    png = tmp_path / "pull_up.png"
    assert flightlog.main(["inspect", str(path), "--plot", str(png)]) == flightlog.EXIT_OK
    assert "(shaded: beyond quad_2kg_tw2.yaml at time scale 1)" in capsys.readouterr().out
    assert png.stat().st_size > 10_000


@pytest.mark.slow
def test_the_loops_at_the_proposed_time_scale_are_tracked_within_1_m(tmp_path, capsys):
    """The first loop flown by the in-process loop (the graph's cores, no ROS) at check's scale."""
    from q2p_bringup import mimicry_loop as ml

    path = _write(tmp_path, "loops", loops, [0.0, LOOP_SPEED_MPS, 0.0], 30.0)
    flightlog.main(["check", str(path)])
    scale = _proposed_scale(capsys.readouterr().out)
    start_s = LOOP_START_S - 1.0
    loop_s = 2 * math.pi * LOOP_RADIUS_M / LOOP_SPEED_MPS
    overrides = {"target_model": {"flight_log_path": str(path), "flight_log_format": "q2p_csv",
                                  "flight_log_start_s": start_s, "flight_log_end_s": -1.0,
                                  "flight_log_time_scale": scale}}
    run = ml.MimicryLoop.from_config("sim", "real_flight", overrides).run(scale * (1.0 + loop_s + 0.5))
    report = run.report()
    assert not report["crashed"] and report["max_position_error_whole_run_m"] < 1.0, report["max_position_error_whole_run_m"]
