"""The node's input bookkeeping (pure): lock-step decisions, stale stamps, reference resampling."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_mpc_node.inputs import RESEND, SOLVE, InputLatch
from q2p_msgs_py.validation import LENGTH, STALE, MessageRejected

TICK = 20_000_000


def _ref(latch, stamp_ns, value=0.0):
    times = np.linspace(0.0, 1.0, 21)
    states = np.zeros((21, 12))
    states[:, 0] = value + 18.0 * times  # north grows at 18 m/s
    latch.set_reference(stamp_ns, times, states)


def test_solve_once_both_inputs_of_a_tick_are_held_then_resend():
    latch = InputLatch()
    assert latch.lockstep_action() is None
    assert latch.lockstep_wait_reason() == "waiting for reference and odometry"
    latch.set_odometry(0, np.zeros(12))
    assert latch.lockstep_wait_reason() == "waiting for a reference"
    _ref(latch, 0)
    assert latch.lockstep_action() == (SOLVE, 0)
    latch.solved("answer of t_0")
    assert latch.lockstep_action() == (RESEND, 0)  # t_0 again (a re-sent input): re-send, no solve
    assert latch.ticks.resend() == "answer of t_0"
    latch.set_odometry(TICK, np.zeros(12))
    assert latch.lockstep_action() is None
    assert "reference of tick 20000000" in latch.lockstep_wait_reason()
    _ref(latch, TICK)
    assert latch.lockstep_action() == (SOLVE, TICK)


def test_older_stamps_and_short_references_are_rejected_and_the_held_input_kept():
    latch = InputLatch()
    _ref(latch, 2 * TICK, value=5.0)
    with pytest.raises(MessageRejected) as err:
        _ref(latch, TICK)
    assert err.value.kind == STALE
    with pytest.raises(MessageRejected) as err:
        latch.set_reference(3 * TICK, [0.0], np.zeros((1, 12)))
    assert err.value.kind == LENGTH
    assert latch.reference_held.stamp_ns == 2 * TICK and latch.reference.states_ned[0, 0] == 5.0


def test_reference_is_resampled_at_the_solve_time():
    latch = InputLatch()
    _ref(latch, 1_000_000_000)
    horizon = latch.horizon_at(1_000_000_000 + 10_000_000, 20, 0.05)  # 10 ms after the stamp
    np.testing.assert_allclose(horizon[:, 0], 18.0 * (0.01 + 0.05 * np.arange(21)).clip(max=1.0))


def test_real_time_timeout_is_reported():
    latch = InputLatch()
    latch.set_odometry(0, np.zeros(12), received_ns=0)
    latch.set_reference(0, [0.0, 1.0], np.zeros((2, 12)), received_ns=0)
    assert latch.waiting_reason(now_ns=100_000_000, timeout_ns=500_000_000) == ""
    assert "timed out" in latch.waiting_reason(now_ns=600_000_000, timeout_ns=500_000_000)
