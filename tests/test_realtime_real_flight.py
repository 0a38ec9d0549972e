"""The real flight in real time through the launcher: `q2p-launch --profile sim
--scenario real_flight --mode realtime` diverged (max error > 1000 m, motors saturated from the
first command) because the flight-log replay started at the target node's start, ~3 s before the
controller's first command, and the platform joined it in the flight's tightest turn (52 deg, 1.8 g:
beyond a level quad's reach). Now the replay is held at its start until that command, whose stamp
is its time 0 and the instant the platform starts flying (docs/lockstep.md, "Real time").

Real time on a shared machine: the tracking bar is 1 m, far above what the loop does
on an idle machine (~0.1 m, as in lock-step); the engagement checks are exact."""

from __future__ import annotations

import numpy as np
import pytest

from q2p_bringup import bag, launch
from q2p_msgs_py import contract, convert

pytestmark = [pytest.mark.ros, pytest.mark.slow]

# The flight's tightest turn (52 deg, 1.8 g), where a platform that joined late met it, is at 2-5 s
# of the log, the climb from its start: 10 s fly both and 5 s of what follows.
DURATION_S = 10.0


@pytest.fixture(scope="module")
def run(tmp_path_factory, alfa_dir):
    result = launch.run(launch.RunOptions(
        profile="sim", scenario="real_flight", mode="realtime", out_dir=tmp_path_factory.mktemp("rt") / "run",
        duration_s=DURATION_S, plots=False, quiet=True,
    ))
    assert result.exit_code == 0, result.failure
    return result


def _odometry(messages):
    out = sorted((convert.state_ned_from_odometry(m.msg) for m in messages), key=lambda xs: xs[1])
    return np.array([s for _, s in out], dtype=np.int64), np.array([x for x, _ in out])


def test_real_flight_in_real_time_tracks_within_1_m(run):
    report = run.report
    assert report["complete"] and report["failure"] is None
    assert report["sim_time_s"] >= DURATION_S - 0.5
    print(
        f"real time real_flight: max error {report['max_position_error_m']:.3f} m, "
        f"RMSE {report['position_rmse_m']:.3f} m, MPC {report['mpc_solve_ms']}, "
        f"deadline misses {report['deadline_misses_per_node']}"
    )
    assert report["max_position_error_m"] < 1.0


def test_the_replay_and_the_platform_start_at_the_first_motor_command(run):
    msgs = bag.read_bag(run.out_dir / "bag", [contract.MOTOR_COMMAND.name, contract.TARGET_ODOM.name,
                                               contract.PLATFORM_ODOM.name])
    first_ns = min(
        convert.joint_trajectory_to_controls(m.msg, contract.MOTOR_JOINTS)[0] for m in msgs[contract.MOTOR_COMMAND.name]
    )
    t_target, x_target = _odometry(msgs[contract.TARGET_ODOM.name])
    t_platform, x_platform = _odometry(msgs[contract.PLATFORM_ODOM.name])
    start = x_target[0, 0:3]
    # Before the first command the target is held at the log's start (time 0 of the replay) ...
    held = t_target <= first_ns
    assert np.any(t_target == first_ns), "no target odometry at the first command's stamp"  # its time 0
    np.testing.assert_allclose(x_target[held, 0:3], np.broadcast_to(start, (held.sum(), 3)), atol=1e-9)
    # ... from which it flies at the log's speed (~18 m/s), from the first step on (the recorder
    # may drop a message on a loaded machine: the speed is judged between the samples it kept).
    later = int(np.searchsorted(t_target, first_ns + 100_000_000))
    assert later < len(t_target)
    speed = np.linalg.norm(x_target[later, 0:3] - start) / ((t_target[later] - first_ns) * 1e-9)
    assert 12.0 < speed < 25.0, (speed, (t_target[later] - first_ns) * 1e-9)
    # The platform waits there too: every odometry up to the first command's stamp is the start.
    before = t_platform <= first_ns
    np.testing.assert_allclose(x_platform[before, 0:3], np.broadcast_to(start, (before.sum(), 3)), atol=1e-6)
    # The MPC converged its cold start unpublished (its command would have landed 50-200 ms after
    # its stamp, behind odometry that was still held): the first command is a warm solve.
    statuses = [convert.status_values(m.msg) for m in bag.read_bag(run.out_dir / "bag", [contract.MPC_STATUS.name])[
        contract.MPC_STATUS.name]]
    solved = [s for s in statuses if s.get("solves", 0) >= 1]
    assert solved and np.isfinite(solved[0]["cold_start_ms"])
