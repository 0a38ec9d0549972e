"""The simulator has ground: below it the quad has crashed, the simulator stops integrating, and
the run's report carries the crash verdict (the launcher turns it into exit code EXIT_CRASH)."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_bringup.launch import EXIT_CRASH, EXIT_OK
from q2p_bringup.metrics import Track
from q2p_bringup.report import crash_verdict
from q2p_msgs_py.status import PlatformStatus
from q2p_quad_sim.sim import QuadSim
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames

PARAMS = QuadParams()
DT_S = 0.02


def _falling(ground_altitude_m):
    x0 = np.zeros(12)
    x0[frames.DOWN] = -100.0  # 100 m up
    return QuadSim(PARAMS, x0_ned=x0, ground_altitude_m=ground_altitude_m)


def test_free_fall_through_the_ground_is_a_crash_and_freezes_the_state():
    sim = _falling(ground_altitude_m=90.0)
    steps = 0
    while not sim.crashed and steps < 500:
        sim.step(np.zeros(4), DT_S)
        steps += 1
    assert sim.crashed
    # 10 m of fall against the linear drag c = k_z / m: z(t) = (g / c) (t - (1 - exp(-c t)) / c)
    g, c = PARAMS.gravity_mps2, PARAMS.linear_drag_n_per_mps[2] / PARAMS.mass_kg
    t = np.linspace(0.0, 3.0, 300001)
    t_hit = t[np.argmax((g / c) * (t - (1.0 - np.exp(-c * t)) / c) >= 10.0)]
    assert sim.crash_time_s == pytest.approx(t_hit, abs=DT_S)
    frozen = sim.state
    assert -frozen[2] < 90.0 and -frozen[2] > 89.0  # where it went through, not further
    for _ in range(10):
        np.testing.assert_array_equal(sim.step(np.ones(4), DT_S), frozen)
    assert sim.time_s == pytest.approx((steps + 10) * DT_S)


def test_without_ground_the_fall_goes_on():
    sim = _falling(ground_altitude_m=None)
    for _ in range(100):
        sim.step(np.zeros(4), DT_S)
    assert not sim.crashed and -sim.state[frames.DOWN] < 90.0


def test_reset_clears_the_crash():
    sim = _falling(ground_altitude_m=99.9)
    for _ in range(20):
        sim.step(np.zeros(4), DT_S)
    assert sim.crashed
    sim.reset(sim.state + np.array([0, 0, -50.0] + [0.0] * 9))
    assert not sim.crashed and sim.crash_time_s is None


def test_ground_must_be_finite():
    with pytest.raises(ValueError):
        QuadSim(PARAMS, ground_altitude_m=float("nan"))


class _Run:
    def __init__(self, statuses, platform_down_m=(), target_down_m=()):
        self.statuses = statuses
        self.platform, self.target = (_track(d) for d in (platform_down_m, target_down_m))


def _track(down_m) -> Track:
    """A track at 1 s a sample, down (NED) as given."""
    x = np.zeros((len(down_m), 12))
    x[:, 2] = down_m
    return Track.from_samples(np.arange(len(down_m), dtype=np.int64) * 1_000_000_000, x)


def _status(sim_time_s, crash_after_s=None, ground_altitude_m=50.0) -> dict:
    """quad_sim's status values (q2p_msgs_py.status): crashed when crash_after_s is given."""
    return PlatformStatus(sim_time_s=sim_time_s, crashed=crash_after_s is not None, late_commands=0,
                          crash_after_s=crash_after_s, ground_altitude_m=ground_altitude_m).values()


def test_report_verdict_is_the_first_crashed_status():
    ok = _status(1.0)
    crash = _status(3.5, crash_after_s=3.2)
    assert crash_verdict(_Run({"quad_sim": [ok, ok]})) == {"crashed": False}
    assert crash_verdict(_Run({})) == {"crashed": False}
    verdict = crash_verdict(_Run({"quad_sim": [ok, crash, dict(crash, sim_time_s=4.0)]}))
    assert verdict["crashed"] is True
    assert {k: verdict["crash"][k] for k in ("crash_after_s", "ground_altitude_m", "sim_time_s")} == {
        "crash_after_s": 3.2, "ground_altitude_m": 50.0, "sim_time_s": 3.5}
    assert EXIT_CRASH != EXIT_OK


def test_the_verdict_says_whether_the_aircraft_took_the_platform_to_the_ground():
    crash = _status(4.5, crash_after_s=4.0)
    # The aircraft glides down through the ground at 3 s; the platform follows it through at 4 s.
    followed = crash_verdict(_Run({"quad_sim": [crash]}, [-70, -60, -55, -51, -49], [-70, -58, -52, -49, -45]))
    assert followed["crash"]["target_below_ground_s"] == 3.0
    assert followed["crash"]["platform_below_ground_s"] == 4.0
    assert followed["crash"]["aircraft_reached_ground"] is True
    # The platform falls while the aircraft flies level: the platform's own loss.
    fell = crash_verdict(_Run({"quad_sim": [crash]}, [-70, -60, -40], [-70, -70, -70]))
    assert fell["crash"]["target_below_ground_s"] is None
    assert fell["crash"]["platform_below_ground_s"] == 2.0
    assert fell["crash"]["aircraft_reached_ground"] is False
    assert fell["crash"]["target_height_at_crash_m"] == 20.0
    # The platform a step ahead of a descending aircraft (the 600 s glide of pitch_disturbance: the
    # target went through 17 ms later), 0.5 m above the ground then: the aircraft's descent.
    ahead = crash_verdict(_Run({"quad_sim": [crash]}, [-70, -60, -49.9, -45], [-70, -60, -50.5, -49.5]))
    assert ahead["crash"]["platform_below_ground_s"] == 2.0 and ahead["crash"]["target_below_ground_s"] == 3.0
    assert ahead["crash"]["target_height_at_crash_m"] == 0.5
    assert ahead["crash"]["aircraft_reached_ground"] is True
