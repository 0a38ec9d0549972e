"""Any JSBSim aircraft as the target (q2p_target_model.aircraft): by name or directory, trimmed by
JSBSim, the controls' signs, the predictor's copy of the live state; the platform's steady flight
(q2p_vehicle.steady) against an independent force balance; the start-time envelope check: the
Cessna at cruise refused naming both speeds. No ROS processes (the graph run: test_aircraft_e2e)."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from q2p_bringup.target_check import check_target
from q2p_target_model.aircraft import (
    Aircraft,
    full_throttle_climb_mps,
    jsbsim_package_root,
    load_aircraft,
    resolve_aircraft,
)
from q2p_target_model.x8 import X8
from q2p_vehicle.params import QuadParams
from q2p_vehicle.steady import steady_flight, top_climb_mps, top_speed_mps

from q2p_bringup import config as cfg
from q2p_bringup import launch
from q2p_msgs_py import frames

CUB_MPS = 25.0
ALT_M = 200.0


@pytest.fixture(scope="module")
def cub():
    return load_aircraft("J3Cub")


def test_the_x8_by_name_is_the_x8_exactly():
    x8 = load_aircraft("x8")
    assert type(x8) is X8
    a, b = x8.trim(18.0, ALT_M), X8.load().trim(18.0, ALT_M)
    assert np.array_equal(a.controls, b.controls) and a.pitch_rad == b.pitch_rad


def test_names_directories_and_unknown_ones(tmp_path):
    assert resolve_aircraft("J3Cub").aircraft_path == jsbsim_package_root() / "aircraft"
    # A user's directory: NAME/NAME.xml with its engines beside it.
    mine = tmp_path / "MyCub"
    shutil.copytree(jsbsim_package_root() / "aircraft" / "J3Cub", mine)
    (mine / "J3Cub.xml").rename(mine / "MyCub.xml")
    user = load_aircraft(str(mine))
    assert isinstance(user, Aircraft) and user.trim(CUB_MPS, ALT_M).residual < 1e-3
    with pytest.raises(ValueError, match=r"no aircraft 'Spitfire'.*J3Cub"):
        resolve_aircraft("Spitfire")
    with pytest.raises(ValueError, match="holds no Empty.xml"):
        resolve_aircraft(str(tmp_path / "Empty") + "/") if (tmp_path / "Empty").mkdir() is None else None


def test_the_cub_trims_and_holds_its_trim(cub):
    trim = cub.trim(CUB_MPS, ALT_M)
    assert trim.residual < 1e-3 and 0.0 < trim.controls[2] < 1.0
    cub.set_state_ned(trim.state_ned((0.0, 0.0, None)), trim.controls)
    x = cub.step(trim.controls, n_steps=int(5.0 / cub.dt_s))  # 5 s on the trim controls
    speed = float(np.linalg.norm(x[frames.VEL_BODY]))
    assert abs(speed - CUB_MPS) < 0.05 and abs(x[frames.POS][2] - trim.down_m) < 0.5
    assert abs(x[frames.POS][0] - CUB_MPS * 5.0) < 0.5


def test_no_trim_names_the_airspeed(cub):
    with pytest.raises(RuntimeError, match=r"no J3Cub trim at 8 m/s"):
        cub.trim(8.0, ALT_M)


def test_control_signs_are_the_x8s(cub):
    """Positive elevator = nose down, positive aileron = right wing down (as the X8's)."""
    trim = cub.trim(CUB_MPS, ALT_M)

    def rates_after(channel):
        cub.set_state_ned(trim.state_ned(), trim.controls)
        u = trim.controls.copy()
        u[channel] += 0.5
        return cub.step(u, n_steps=12)[frames.RATES_BODY]  # 0.1 s

    assert rates_after(1)[1] < -0.05  # elevator +: pitch rate q negative, nose down
    assert rates_after(0)[0] > 0.05  # aileron +: roll rate p positive, right wing down


def test_the_predictor_follows_the_live_cub(cub):
    """The copy of the live state (rigid body exact, engine spun up to its steady state) predicts
    an up-elevator step 1 s ahead within 1 mm and 0.001 deg of what the live aircraft then flies
    (measured: 9e-6 m, 3e-5 deg)."""
    trim = cub.trim(CUB_MPS, ALT_M)
    cub.set_state_ned(trim.state_ned(), trim.controls)
    cub.step(trim.controls, n_steps=120)  # 1 s of trimmed flight: the live engine is its own
    u = trim.controls.copy()
    u[1] -= 0.5
    n = 120
    predicted = cub.predict_at((np.array([0.0]), u[None, :]), np.array([n * cub.dt_s]))[0]
    live = cub.step(u, n_steps=n)
    assert np.linalg.norm(predicted[frames.POS] - live[frames.POS]) < 1e-3
    assert abs(math.degrees(predicted[frames.PITCH] - live[frames.PITCH])) < 1e-3
    assert math.degrees(live[frames.PITCH] - trim.pitch_rad) > 5.0  # the step did pitch it up


def _balance_n(params: QuadParams, speed, climb, tilt, thrust_n):
    """The net force [N] on the platform in steady flight, written here from first principles:
    thrust along body -z, linear drag on the body velocity, gravity (pitch = -tilt: nose down)."""
    c, s = math.cos(-tilt), math.sin(-tilt)
    r = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # NED <- FRD, pitch only
    v = np.array([speed, 0.0, -climb])
    drag = -r @ (np.diag(params.linear_drag_n_per_mps) @ (r.T @ v))
    return r @ np.array([0, 0, -thrust_n]) + drag + np.array([0, 0, params.mass_kg * params.gravity_mps2])


def test_the_platforms_steady_flight_balances_the_forces():
    params = QuadParams()
    hover = steady_flight(params, 0.0)
    assert hover.tilt_rad == pytest.approx(0.0, abs=1e-12) and hover.thrust_fraction == pytest.approx(params.hover_fraction)
    for speed, climb in ((18.0, 0.0), (30.0, 3.0), (5.0, -2.0)):
        s = steady_flight(params, speed, climb)
        assert np.linalg.norm(_balance_n(params, speed, climb, s.tilt_rad, s.thrust_n)) < 1e-8
    top = top_speed_mps(params, 0.8)
    assert steady_flight(params, top).tilt_rad == pytest.approx(0.8, abs=1e-6)
    # More tilt, more speed; a heavier quad (less thrust-to-weight) climbs less.
    assert top_speed_mps(params, 0.9) > top
    heavy = QuadParams(mass_kg=3.0)
    assert top_climb_mps(heavy, 0.8, 18.0) < top_climb_mps(params, 0.8, 18.0)


MPC = {"mass_kg": 2.0, "max_thrust_per_motor_n": 9.81, "max_tilt_rad": 0.8}


def test_the_cessna_at_cruise_is_refused_naming_both_speeds(tmp_path):
    check = check_target({"aircraft": "c172p", "initial_airspeed_mps": 55.0, "initial_altitude_m": ALT_M}, MPC)
    assert not check.ok
    assert "55 m/s" in check.refusals[0] and f"{check.top_speed_mps:.1f} m/s" in check.refusals[0]
    assert check.top_speed_mps == pytest.approx(50.5, abs=0.1)
    cessna = ["/**.aircraft=c172p", "/**.initial_airspeed_mps=55"]
    opts = dict(out_dir=tmp_path / "run", overrides=launch.parse_set(cessna))
    with pytest.raises(cfg.ConfigError, match=r"c172p trimmed at 55 m/s.*reaches 50\.5 m/s at most.*--allow-beyond-envelope"):
        launch.plan_run(launch.RunOptions(**opts), env={"ROS_DOMAIN_ID": "7"})
    # Overridden: planned, the refusal kept in the plan (and the report).
    plan = launch.plan_run(launch.RunOptions(**opts, allow_beyond_envelope=True), env={"ROS_DOMAIN_ID": "7"})
    assert plan.target_check["refusals"]
    # Slower, the same Cessna is within the platform's reach.
    assert check_target({"aircraft": "c172p", "initial_airspeed_mps": 40.0, "initial_altitude_m": ALT_M}, MPC).ok


def test_the_cub_and_the_x8_are_within_the_envelope_and_a_missing_trim_is_refused(tmp_path):
    cub = check_target({"aircraft": "J3Cub", "initial_airspeed_mps": CUB_MPS, "initial_altitude_m": ALT_M}, MPC)
    assert cub.ok and cub.top_climb_mps > cub.full_throttle_climb_mps > 0.0
    x8 = launch.plan_run(launch.RunOptions(out_dir=tmp_path / "run"), env={"ROS_DOMAIN_ID": "7"}).target_check
    assert x8["aircraft"] == "x8" and not x8["refusals"]
    slow = launch.parse_set(["/**.aircraft=J3Cub", "/**.initial_airspeed_mps=8"])
    with pytest.raises(cfg.ConfigError, match=r"no J3Cub trim at 8 m/s"):
        launch.plan_run(launch.RunOptions(out_dir=tmp_path / "run", overrides=slow), env={"ROS_DOMAIN_ID": "7"})


def test_full_throttle_climb_of_the_cub_is_its_excess_power(cub):
    """The excess-power climb estimate against a JSBSim climb trim: at full throttle the Cub
    trims at the flight path angle asin(climb / V) (within 10 %)."""
    trim = cub.trim(CUB_MPS, ALT_M)
    climb = full_throttle_climb_mps(cub, trim)
    steep = cub.trim(CUB_MPS, ALT_M, flight_path_rad=math.asin(0.9 * climb / CUB_MPS))
    assert steep.controls[2] < 1.0
    with pytest.raises(RuntimeError):
        cub.trim(CUB_MPS, ALT_M, flight_path_rad=math.asin(1.1 * climb / CUB_MPS))


def test_the_cub_trims_a_climbing_turn_as_physics_says(cub):
    """JSBSim's turn trim: the coordinated turn's rate g tan(bank) / V, the climb at its angle."""
    bank, gamma = math.radians(20.0), math.radians(3.0)
    turn = cub.trim(CUB_MPS, ALT_M, bank_rad=bank, flight_path_rad=gamma)
    assert turn.roll_rad == pytest.approx(bank, abs=1e-3)
    assert turn.turn_rate_radps == pytest.approx(9.81 * math.tan(bank) / CUB_MPS, rel=0.01)
    level = cub.trim(CUB_MPS, ALT_M)
    assert turn.controls[2] > level.controls[2]  # the climb takes throttle
