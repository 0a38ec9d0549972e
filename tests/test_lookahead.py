"""The reference predictor carried on between ticks (q2p_target_model.lookahead): X8.predict_at
whenever it starts again (to 1e-6: its own JSBSim instance, where X8.predict_at's also served the
trim), within its drift tolerance of it while carried on, and it starts again whenever the controls,
the live aircraft or the drift say so."""

import numpy as np
import pytest
from q2p_target_model.geodesy import GeodeticOrigin
from q2p_target_model.sources import JsbsimTarget
from q2p_target_model.target import reference_offsets_s
from q2p_target_model.x8 import X8

from q2p_msgs_py import frames
from q2p_target_model import jsbsim_fdm, lookahead

OFFSETS_S = reference_offsets_s(1.0, 20)
TICK_S = 0.02
RESTART_ATOL = 1e-5  # measured 9.4e-7 m (down), the other components below 1e-9


def _same(a, b):
    np.testing.assert_allclose(a, b, rtol=0.0, atol=RESTART_ATOL)


def _target(reuse=True):
    target = JsbsimTarget(1.0 / 120.0, 18.0, 200.0, predictor_reuse=reuse)
    target.engage(np.zeros(3), 0.0)
    return target


def _window(t_s, trim, pulse=(2.0, 2.5), elevator=-0.3):
    """The scenario player's command at t_s: one schedule (a 0.5 s elevator pulse), seen over 1 s."""
    offsets = np.arange(51) * TICK_S
    values = np.tile(trim, (offsets.size, 1))
    values[(t_s + offsets >= pulse[0]) & (t_s + offsets < pulse[1]), 1] += elevator
    return offsets, values


def _fly(target, ticks, command=_window):
    """References of `ticks` lock-step ticks, each beside X8.predict_at's fresh one."""
    carried, fresh = [], []
    for k in range(ticks):
        t_s = k * TICK_S
        target.advance_to(t_s)
        target.set_command(t_s, *command(t_s, target.trim.controls))
        carried.append(target.reference(t_s, OFFSETS_S))
        lookahead_of = target.lookahead
        target.lookahead = None  # the same reference from a fresh prediction
        fresh.append(target.reference(t_s, OFFSETS_S))
        target.lookahead = lookahead_of
    return np.array(carried), np.array(fresh)


def test_one_schedule_is_carried_on_within_the_tolerance_of_fresh_predictions():
    target = _target()
    carried, fresh = _fly(target, 400)
    la = target.lookahead
    assert (la.restarts, la.carried) == (1, 399)  # started once, at the first reference
    _same(carried[0], fresh[0])
    error = np.abs(carried - fresh).max(axis=(0, 1))
    # Measured 2e-3 m/s at most over 8 s (the pulse included): the fresh instance's derivative
    # history against the carried one's.
    assert np.all(error <= lookahead.DRIFT_TOLERANCE), error
    assert 0.0 < error.max()  # carried on indeed, not restarted


def test_a_restart_is_x8_predict_at():
    """A command that changes at every tick (a policy exploring) restarts every reference: each
    equals the fresh prediction exactly."""
    target = _target()
    rng = np.random.default_rng(3)

    def exploring(t_s, trim):
        offsets = np.array([0.0])
        return offsets, (trim + rng.uniform(-0.05, 0.05, 4))[None, :]

    carried, fresh = _fly(target, 30, exploring)
    assert target.lookahead.restarts == 30 and target.lookahead.carried == 0
    assert target.lookahead.last_restart_reason == "the controls changed"
    _same(carried, fresh)


def test_drift_beyond_the_tolerance_restarts(monkeypatch):
    monkeypatch.setattr(lookahead, "DRIFT_TOLERANCE", np.full(12, 1e-15))
    target = _target()
    carried, fresh = _fly(target, 60)
    la = target.lookahead
    assert la.restarts > 30 and la.last_restart_reason == "drifted from the live aircraft"
    _same(carried, fresh)


def test_the_live_aircraft_set_elsewhere_restarts():
    target = _target()
    _fly(target, 5)
    target.engage(np.array([100.0, 0.0, -200.0]), 1.0)  # a new episode: the same X8, set again
    assert target.lookahead.restarts == 0  # a new engagement brings a new lookahead
    carried, fresh = _fly(target, 3)
    _same(carried[0], fresh[0])

    la = lookahead.Lookahead(target.x8)
    schedule = _window(0.0, target.trim.controls)
    la.predict_at(schedule, OFFSETS_S)
    target.x8.set_state_ned(target.x8.state_ned())  # the same aircraft put back: another epoch
    la.predict_at(schedule, OFFSETS_S)
    assert la.restarts == 2 and la.last_restart_reason == "the live aircraft was set"


def test_off_no_lookahead():
    target = _target(reuse=False)
    assert target.lookahead is None
    carried, fresh = _fly(target, 3)
    _same(carried, fresh)  # both fresh (a reused JSBSim instance repeats itself to ~1e-16)


@pytest.mark.parametrize("reuse", [True, False])
def test_the_node_parameter_reaches_the_source(reuse):
    from q2p_target_model.config import TargetConfig
    from q2p_target_model.target import Target

    assert TargetConfig().predictor_reuse is True
    target = Target.from_config(TargetConfig.from_values({"predictor_reuse": reuse}))
    target.engage_at_spawn()
    assert (target.source.lookahead is not None) == reuse


@pytest.mark.parametrize("origin", [GeodeticOrigin(), GeodeticOrigin(lat_deg=47.4, lon_deg=8.5, alt_m=400.0)])
def test_recorded_steps_convert_to_the_geodesy_and_rotation_of_their_properties(origin):
    """csrc/q2p_jsbsim_state.c over random properties around a real step (heights, speeds, every
    attitude): the position is geodesy's LocalNed of the geodetic point, the attitude the origin's
    NED <- local NED <- body rotation's Euler angles, speeds in m/s; a batch is its rows."""
    fdm = X8(origin=origin).new_instance()
    rng = np.random.default_rng(2)
    raws = []
    for _ in range(500):
        raw = np.array(fdm.raw_state())
        raw[:2] += rng.normal(size=2) * 1e-4
        raw[2] = rng.uniform(-100.0, 5000.0)
        raw[3:6] = rng.uniform(-3.0, 3.0, 3) * rng.choice([1.0, 1e-3])
        raw[4] = np.clip(raw[4], -1.4, 1.4)  # away from gimbal lock, where roll and yaw are not unique
        raw[6:12] = rng.normal(size=6) * 30.0
        raws.append(tuple(float(v) for v in raw))
    batch = fdm.x_ned_from_raws(raws)
    for raw, x in zip(raws, batch, strict=True):
        lat, lon, h_ft = raw[:3]
        np.testing.assert_allclose(x[frames.POS], fdm.frame.ned_from_geodetic(lat, lon, h_ft * jsbsim_fdm.M_PER_FT),
                                   rtol=0, atol=1e-6)
        rot = fdm.frame.r_ned0_from_local(lat, lon) @ frames.euler_to_rotation(*raw[3:6])
        np.testing.assert_allclose(frames.euler_to_rotation(*x[frames.EULER]), rot, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(x[frames.VEL_BODY], np.array(raw[6:9]) * jsbsim_fdm.M_PER_FT)
        np.testing.assert_array_equal(x[frames.RATES_BODY], raw[9:12])
    assert np.array_equal(batch[7], fdm.x_ned_from_raw(raws[7]))


def test_a_point_above_the_origin_is_straight_up_with_its_attitude():
    """At the origin's latitude and longitude the local NED is the origin's: 100 m above it is
    (0, 0, -100), and JSBSim's Euler angles are the state's."""
    origin = GeodeticOrigin(lat_deg=47.4, lon_deg=8.5, alt_m=400.0)
    fdm = X8(origin=origin).new_instance()
    raw = (np.radians(47.4), np.radians(8.5), 500.0 / jsbsim_fdm.M_PER_FT, 0.1, -0.2, 2.5, 60.0, 1.0, -2.0, 0.1, 0.2, 0.3)
    x = fdm.x_ned_from_raw(raw)
    np.testing.assert_allclose(x[frames.POS], [0.0, 0.0, -100.0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(x[frames.EULER], [0.1, -0.2, 2.5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(x[frames.VEL_BODY], [18.288, 0.3048, -0.6096], rtol=1e-15)
