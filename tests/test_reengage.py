"""The target model's last resort (q2p_target_model/reengage.py): when it is due, and what it does
to the aircraft. The same tick in the graph as in the loop: tests/test_envelope.py."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_target_model.reengage import ReengageMonitor
from q2p_target_model.sources import JsbsimTarget
from q2p_target_model.target import Target

from q2p_msgs_py import frames

MS = 1_000_000


def test_due_only_after_the_platform_was_far_for_the_whole_time():
    m = ReengageMonitor(10.0, 1.0)
    near, far = np.zeros(3), np.array([0.0, 10.5, 0.0])
    assert not m.due(0, near, far)
    assert not m.due(980 * MS, near, far)
    assert not m.due(990 * MS, near, near + 1.0)  # back within 10 m: the time starts again
    assert not m.due(1000 * MS, near, far)
    assert not m.due(1980 * MS, near, far)
    assert m.due(2000 * MS, near, far)
    assert (m.count, m.times_ns) == (1, [2000 * MS])
    assert not m.due(2020 * MS, near, far)  # a new second after a re-engagement
    assert m.last_s(engage_ns=500 * MS) == 1.5  # target time: since the engagement
    assert not ReengageMonitor(10.0, 0.0).due(10_000 * MS, near, far)  # 0 s: off


def test_a_lost_platform_state_counts_as_far():
    m = ReengageMonitor(10.0, 0.02)
    assert not m.due(0, np.zeros(3), np.full(3, np.nan))
    assert m.due(20 * MS, np.zeros(3), np.full(3, np.nan))


@pytest.fixture
def target():
    t = JsbsimTarget(1 / 120, 18.0, 200.0)
    t.engage(np.zeros(3), 0.0)
    return t


def test_reengaged_at_the_platform_along_its_motion_with_the_clock_running_on(target):
    target.advance_to(1.0)
    t_before, epoch = target.time_s, target.x8.epoch
    x = target.reengage(np.array([30.0, -40.0, -15.0]), np.radians(120.0), 22.0, 0.1)
    assert target.time_s == t_before and target.x8.epoch == epoch + 1
    np.testing.assert_allclose(x[frames.POS], [30.0, -40.0, -15.0])
    v_ned = frames.velocity_world_from_state_ned(x)
    assert np.linalg.norm(v_ned) == pytest.approx(22.0)
    assert np.degrees(np.arctan2(v_ned[1], v_ned[0])) == pytest.approx(120.0, abs=1.0)
    assert np.arctan2(-v_ned[2], np.hypot(*v_ned[:2])) == pytest.approx(0.1, abs=1e-3)  # climbing with it
    # Trimmed: without a command it flies on steadily (its new trim's controls), from the new place.
    x_later = target.advance_to(1.5)[-1][1]
    assert np.linalg.norm(frames.velocity_world_from_state_ned(x_later) - v_ned) < 0.5


def test_the_target_reengages_at_the_platform_when_due_and_never_a_replay():
    p = {"horizon_s": 1.0, "nodes": 20}
    target = Target(JsbsimTarget(1 / 120, 18.0, 200.0), **p, reengage_error_m=10.0, reengage_after_s=0.1)
    target.engage(np.zeros(3), 0.0, None, engage_ns=0)
    target.advance(200 * MS)
    platform = np.zeros(12)
    platform[frames.POS] = [5.0, 20.0, -3.0]
    platform[frames.VEL_U] = 4.0  # slower than the X8 flies: its configured airspeed, its yaw
    assert target.reengage_if_lost(100 * MS, platform) is None
    x = target.reengage_if_lost(200 * MS, platform)
    np.testing.assert_allclose(x[frames.POS], platform[frames.POS])
    assert np.linalg.norm(frames.velocity_world_from_state_ned(x)) == pytest.approx(18.0)
    assert target.reengage.count == 1 and target.needs_platform

    class Replay:  # a source without reengage(): a flight log
        pass

    assert not Target(Replay(), **p, reengage_after_s=0.1).needs_platform
