"""Lock-step runs of one short pitch disturbance through the launcher, shared by test_launch_e2e (a
run's bag and report, two runs' determinism, the reference of the lagged run) and
test_lockstep_start (the start of each): most of a short run's time is the graph's start-up, so the
suite starts it three times for both instead of five (conftest's `short_pitch_runs`)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from q2p_bringup import launch

DURATION_S = 2.0
# A short pitch disturbance: the step at 0.5 s so that 2 s of sim time hold the response.
SHORT_PITCH = {"scenario_player": {"disturbance_time_s": 0.5}}


def launch_short_pitch(out_dir: Path, extra_overrides: dict | None = None, **kw) -> launch.RunResult:
    overrides = {**SHORT_PITCH, **(extra_overrides or {})}
    opts = launch.RunOptions(
        scenario="pitch_disturbance", mode="lockstep", out_dir=out_dir, duration_s=DURATION_S,
        overrides=overrides, plots=False, quiet=True, **kw,
    )
    return launch.run(opts)


class ShortPitchRuns:
    """runs(i): the i-th run, launched the first time a test asks for it and kept once it exited 0.
    A run that did not raises with its failure (as a test's own assertion on it would) and is
    launched again when asked again, as by the rerun of a start refused (conftest): launches[i]
    counts them, so test_lockstep_start sees a refused start that a rerun elsewhere covered."""

    def __init__(self, base_dir: Path):
        self.base_dir = Path(base_dir)
        self.launches: Counter[int] = Counter()
        self._runs: dict[int, launch.RunResult] = {}

    def __call__(self, i: int) -> launch.RunResult:
        if i not in self._runs:
            self.launches[i] += 1
            res = launch_short_pitch(self.base_dir / f"run{i:02d}_launch{self.launches[i]}")
            assert res.exit_code == 0, (i, res.failure)
            self._runs[i] = res
        return self._runs[i]
