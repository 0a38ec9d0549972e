"""The real-time solve schedule (pure): one solve per new odometry, at most one per control period."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_mpc_node.inputs import RealtimeSchedule

PERIOD = 20_000_000  # 50 Hz


def _solved_stamps(schedule, stamps):
    out = []
    for stamp in stamps:
        if schedule.due(stamp):
            schedule.solved(stamp)
            out.append(stamp)
    return out


def test_each_new_odometry_at_the_control_rate_is_solved_despite_jitter():
    rng = np.random.default_rng(7)
    # 50 Hz telemetry, each sample up to 3.5 ms early or late (the default slack, 0.4 periods,
    # covers +-4 ms).
    stamps = np.arange(1, 501) * PERIOD + rng.integers(-3_500_000, 3_500_001, 500)
    assert _solved_stamps(RealtimeSchedule(PERIOD), stamps) == list(stamps)


@pytest.mark.parametrize("odom_period", [1_000_000, 5_000_000, 7_000_000, 10_000_000, 13_000_000])
def test_faster_odometry_is_solved_at_most_at_the_control_rate(odom_period):
    stamps = np.arange(1, 4001) * odom_period
    solved = np.array(_solved_stamps(RealtimeSchedule(PERIOD), stamps))
    # In any window of odometry time: at most window / period + 1.4 solves...
    for window in (5 * PERIOD, 50 * PERIOD):
        for start in stamps[::7]:
            count = np.count_nonzero((solved >= start) & (solved <= start + window))
            assert count <= window / PERIOD + 1.4
    # ...and no gap longer than a period plus one odometry sample.
    assert np.max(np.diff(solved)) <= PERIOD + odom_period


def test_a_repeated_or_older_odometry_is_not_solved_again_and_a_gap_restarts_the_grid():
    schedule = RealtimeSchedule(PERIOD)
    assert _solved_stamps(schedule, [0, 0, PERIOD, PERIOD - 1]) == [0, PERIOD]
    # A 1 s gap (a stalled link), then 200 Hz: the grid restarts at the first sample after it (no
    # catch-up burst); then one solve per period, at the first sample within 8 ms of its slot.
    late = [PERIOD + 1_000_000_000 + k * 5_000_000 for k in range(9)]
    assert _solved_stamps(schedule, late) == [late[0], late[3], late[7]]


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        RealtimeSchedule(0)
    with pytest.raises(ValueError):
        RealtimeSchedule(PERIOD, slack=1.0)
