"""Lock-step start-up: the clock owner starts the clock only once its /clock and odometry
publishers are matched with every subscription the launcher counted (its recorder's among them)
and the launcher has released it (lockstep_start_held) once its recorder's side of the match is
there too, so each bag has the first tick of every loop stream and no start is repeated.

The suite judges Q2P_LOCKSTEP_STARTS starts of the graph (default 3, ~10 s each on an idle
machine): the short pitch-disturbance runs test_launch_e2e judges too (tests/lockstep_runs.py:
two lag-free, the third with the simulator's motor lag, the same start), so with it in the session
this test launches none of its own. Twenty in a row prove it:
`Q2P_LOCKSTEP_STARTS=20 .venv/bin/python -m pytest tests/test_lockstep_start.py`."""

from __future__ import annotations

import os

import pytest

from q2p_bringup import bag, launch

pytestmark = [pytest.mark.ros, pytest.mark.slow]

STARTS = int(os.environ.get("Q2P_LOCKSTEP_STARTS", "3"))


# (run index, lagged) of the starts judged: test_launch_e2e's three runs first.
RUNS = [(0, False), (1, False), (0, True)] + [(i, False) for i in range(2, STARTS)]


@pytest.mark.timeout(STARTS * 180)
def test_lockstep_starts_in_a_row_none_restarted(short_pitch_runs):
    for i, lagged in RUNS[:STARTS]:
        res = short_pitch_runs(i, lagged)  # exited 0, or fails here naming the failure (a start refused)
        # Launched once: a start refused in test_launch_e2e, whose rerun launched it again, is one here.
        assert short_pitch_runs.launches[i, lagged] == 1, (i, lagged)
        assert res.report["start_attempts"] == 1, (i, lagged)
        stamps = bag.read_stamps(res.out_dir / "bag", launch._START_TOPICS)
        # The first tick is t_0 = 0: every loop stream's first recorded message carries it.
        assert {t: s[0][0] for t, s in stamps.items()} == {t: 0 for t in launch._START_TOPICS}, (i, lagged)
