"""Target sources without ROS: command hold, clipping, stale commands -> trim, reference lead."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_target_model.sources import JsbsimTarget
from q2p_target_model.x8 import X8

from q2p_msgs_py import frames
from q2p_target_model import scenarios


@pytest.fixture
def target():
    t = JsbsimTarget(1.0 / 120.0, 18.0, 200.0, command_timeout_s=0.295)  # stale from the step at 0.3 s
    t.engage(np.array([0.0, 0.0, -50.0]), np.radians(90.0))
    return t


def test_engagement_puts_the_trimmed_x8_at_the_spawn_with_the_configured_atmosphere(target):
    x = target.state_ned()
    np.testing.assert_allclose(x[frames.POS], [0.0, 0.0, -50.0], atol=1e-9)
    assert x[frames.YAW] == pytest.approx(np.radians(90.0))
    # 50 m up in the map, 200 m above sea level for JSBSim: the density of 200 m.
    assert target.x8.fdm.get_property("position/h-sl-meters") == pytest.approx(200.0, abs=1e-6)
    assert target.trim.density_kgm3 == pytest.approx(1.2017, abs=2e-4)


def test_out_of_bounds_values_are_clipped_and_counted(target):
    n = target.set_command(0.0, np.array([0.0, 0.5]), np.array([[2.0, 0.0, 1.5, 0.0], [0.0, -3.0, -0.2, 0.0]]))
    assert n == 4
    assert target.counters.clipped_commands == 1 and target.counters.clipped_values == 4
    np.testing.assert_array_equal(target.command.values, [[1.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0]])


def test_a_stale_command_makes_the_x8_fly_trim(target):
    """A nose-up command held past command_timeout_s: the aircraft flies exactly as a trim-only
    twin would once the command is stale."""
    schedule = scenarios.pitch_disturbance(target.trim, at_s=0.0, duration_s=10.0, fraction=0.2)
    offsets, values = schedule.window(0.0, 10.0)
    target.set_command(0.0, offsets, values)
    steps = target.advance_to(0.3)
    assert target.counters.stale_holds == 0 and not target.holding_trim
    twin = X8.load(origin=target.x8.origin)
    twin.set_full_state(target.x8.full_state())
    target.advance_to(1.3)
    assert target.holding_trim and target.counters.stale_holds == 120
    for _ in range(120):
        x_twin = twin.step(target.trim.controls)
    # The twin starts from a reset (no integrator history): equal to well under a millimetre.
    np.testing.assert_allclose(target.state_ned(), x_twin, atol=2e-3)
    assert target.x8.fdm.actuators()[1] == pytest.approx(target.trim.elevator_rad, abs=1e-6)
    assert target.controls_at(1.3, count=False) == pytest.approx(target.trim.controls)
    assert len(steps) == 36


def test_reference_starts_at_the_tick_between_steps_and_matches_the_flight(target):
    """Ticks at 50 Hz do not fall on the 120 Hz steps: the reference at t_k starts at the state
    interpolated at t_k and follows the command; the flown odometry then matches it."""
    schedule = scenarios.roll_disturbance(target.trim, at_s=0.1, duration_s=0.2)
    t_k = 0.02 * 3  # 0.06 s: between the steps at 0.05 and 0.0583
    target.advance_to(t_k)
    assert target.time_s == pytest.approx(7 / 120.0)
    offsets, values = schedule.window(t_k, 1.0)
    target.set_command(t_k, offsets, values)
    offsets_ref = np.arange(21) * 0.05
    reference = target.reference(t_k, offsets_ref)
    flown = {round(t * 120): x for t, x in target.advance_to(t_k + 1.0)}
    # Offsets where t_k + offset is a step time: (0.06 + 0.05 j) * 120 = 7.2 + 6 j: never exact;
    # compare at the flown steps through linear interpolation of the flight instead.
    times = np.array(sorted(flown)) / 120.0
    states = np.array([flown[k] for k in sorted(flown)])
    for off, x_ref in zip(offsets_ref[1:], reference[1:], strict=True):
        x_flown = np.array([np.interp(t_k + off, times, states[:, i]) for i in range(3)])
        assert np.linalg.norm(x_ref[:3] - x_flown) < 0.05


def test_a_command_arriving_before_its_tick_does_not_act_before_its_stamp(target):
    """Lock-step: the policy's command stamped t_k may reach the target before the tick t_k does.
    The steps between t_(k-1) and t_k still fly the command stamped t_(k-1)."""
    trim_u = target.trim.controls
    pulse = trim_u.copy()
    pulse[1] = -0.5
    target.set_command(0.0, np.array([0.0]), trim_u[None, :])
    target.advance_to(0.02)
    target.set_command(0.04, np.array([0.0]), pulse[None, :])  # early
    assert target.controls_at(0.03, count=False) == pytest.approx(trim_u)
    assert target.controls_at(0.04, count=False) == pytest.approx(pulse)
    before = target.advance_to(0.04)
    assert target.x8.fdm.controls()[1] == pytest.approx(trim_u[1])  # last step started at 0.0333 s
    assert len(before) == 2
    target.advance_to(0.05)
    assert target.x8.fdm.controls()[1] == pytest.approx(-0.5)
    # No command yet at all: trim.
    fresh = JsbsimTarget(1.0 / 120.0, 18.0, 200.0)
    fresh.engage(np.zeros(3), 0.0)
    assert fresh.controls_at(0.0, count=False) == pytest.approx(fresh.trim.controls)


def test_vectorised_schedule_gives_the_controls_of_the_per_step_lookup(target):
    """The predictor's controls for all steps at once (values_at) equal controls_at step by step:
    newest command from its stamp on, the previous before it, trim when stale at the reference
    time, and the same predicted states."""
    from q2p_target_model.sources import _FlownSchedule

    rng = np.random.default_rng(6)
    offsets = np.arange(50) * 0.02
    target.set_command(0.0, offsets, rng.uniform(0.0, 0.5, (50, 4)))
    target.set_command(0.1, offsets, rng.uniform(0.0, 0.5, (50, 4)))  # early: rules from 0.1 on
    target.advance_to(0.05)
    times = target.time_s + np.arange(240) / 120.0
    for t_ref in (0.05, 0.55, 0.7):  # fresh, previous stale only, both stale
        schedule = _FlownSchedule(target, t_ref)
        per_step = np.array([schedule.value_at(t) for t in times])
        assert np.array_equal(schedule.values_at(times), per_step), t_ref

    class PerStep:  # the same schedule without values_at: the per-step path of predict_at
        value_at = _FlownSchedule(target, 0.05).value_at

    # Two predictions from one state differ by ~1e-14 whatever the schedule's path (JSBSim keeps a
    # trace of the previous run through reset): compare at that level.
    lead = np.arange(21) * 0.05
    assert np.allclose(
        target.x8.predict_at(_FlownSchedule(target, 0.05), lead), target.x8.predict_at(PerStep(), lead),
        rtol=0.0, atol=1e-10,
    )
