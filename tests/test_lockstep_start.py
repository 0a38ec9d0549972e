"""Lock-step start-up: the clock owner starts the clock only once its /clock and odometry
publishers are matched with every subscription the launcher counted (its recorder's among them)
and the launcher has released it (lockstep_start_held) once its recorder's side of the match is
there too, so each bag has the first tick of every loop stream and no start is repeated.

The suite starts the graph Q2P_LOCKSTEP_STARTS times (default 3, ~5 s each on an idle machine);
twenty in a row prove it: `Q2P_LOCKSTEP_STARTS=20 .venv/bin/python -m pytest
tests/test_lockstep_start.py`."""

from __future__ import annotations

import os

import pytest

from q2p_bringup import bag, launch

pytestmark = [pytest.mark.ros, pytest.mark.slow]

STARTS = int(os.environ.get("Q2P_LOCKSTEP_STARTS", "3"))
DURATION_S = 0.5


@pytest.mark.timeout(STARTS * 180)
def test_lockstep_starts_in_a_row_none_restarted(tmp_path):
    for i in range(STARTS):
        out = tmp_path / f"run{i:02d}"
        res = launch.run(launch.RunOptions(
            scenario="pitch_disturbance", mode="lockstep", out_dir=out, duration_s=DURATION_S,
            plots=False, quiet=True,
        ))
        assert res.exit_code == 0, (i, res.failure)
        assert res.report["start_attempts"] == 1, i
        stamps = bag.read_stamps(out / "bag", launch._START_TOPICS)
        # The first tick is t_0 = 0: every loop stream's first recorded message carries it.
        assert {t: s[0][0] for t, s in stamps.items()} == {t: 0 for t in launch._START_TOPICS}, i
