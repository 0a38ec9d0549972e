"""CPU per message of the recorder's bag path (BagWriter.write, and flush() once per second of a 50 Hz
lock-step tick: what Recorder does per message), over the wire bytes of every q2p topic type.

    python -m q2p_bench.bag_writer [TICKS] [REPEATS]

Prints the best of REPEATS runs of TICKS ticks (process CPU time, so other load on the machine
counts little). No ROS graph: the messages are serialized once by rclpy and written again and again.
"""

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from q2p_bringup.bag import BagWriter
from rclpy.serialization import serialize_message

from q2p_msgs_py import contract, convert


def one_tick_messages(k: int) -> list[tuple[str, bytes]]:
    """The messages of one lock-step tick (and the statuses every 5th tick), serialized."""
    t_ns = k * 20_000_000
    x = np.zeros(12)
    x[0], x[2], x[3] = k * 0.36, -100.0, 18.0
    times = np.arange(20) * 0.05
    states = np.tile(x, (21, 1))
    out = [
        (contract.CLOCK.name, convert.clock_message(t_ns)),
        (contract.POLICY_COMMAND.name, convert.controls_to_joint_trajectory(np.arange(50) * 0.02, np.zeros((50, 4)), contract.X8_CONTROL_JOINTS, t_ns)),
        (contract.TARGET_ODOM.name, convert.odometry_from_state_ned(x, t_ns, contract.TARGET_BODY_FRAME)),
        (contract.TARGET_REFERENCE.name, convert.states_to_multidof_trajectory(np.arange(21) * 0.05, states, t_ns, contract.TARGET_STATE_JOINT)),
        (contract.MOTOR_COMMAND.name, convert.controls_to_joint_trajectory(times, np.full((20, 4), 0.5), contract.MOTOR_JOINTS, t_ns)),
        (contract.PLATFORM_ODOM.name, convert.odometry_from_state_ned(x, t_ns)),
        (contract.MPC_PLAN.name, convert.states_to_multidof_trajectory(np.arange(21) * 0.05, states, t_ns, contract.PLATFORM_STATE_JOINT)),
        (contract.MPC_STATUS.name, convert.status_message("mpc", {"solve_time_ms": 1.2, "deadline_misses": 0, "rejected_total": 0}, t_ns)),
    ]
    if k % 5 == 0:
        for topic in (contract.TARGET_STATUS, contract.PLATFORM_STATUS, contract.SCENARIO_STATUS, contract.BRIDGE_STATUS):
            out.append((topic.name, convert.status_message("n", {"deadline_misses": 0, "rejected_total": 0, "engaged": True}, t_ns)))
    return [(name, serialize_message(m)) for name, m in out]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("ticks", type=int, nargs="?", default=3000, help="lock-step ticks per run")
    parser.add_argument("repeats", type=int, nargs="?", default=5, help="runs (the best is printed)")
    args = parser.parse_args(argv)
    n_ticks, repeats = args.ticks, args.repeats
    ticks = [one_tick_messages(k) for k in range(50)]  # 1 s of ticks, reused
    n_msgs = sum(len(ticks[k % 50]) for k in range(n_ticks))
    runs = []
    for _ in range(repeats):
        tmp = Path(tempfile.mkdtemp())
        writer = BagWriter(tmp / "bag")
        t0 = time.process_time()
        log_ns = 0
        for k in range(n_ticks):
            for name, raw in ticks[k % 50]:
                log_ns += 100_000
                writer.write(name, log_ns, raw)
            if k % 50 == 49:
                writer.flush()
        t_write = time.process_time() - t0
        writer.close()
        runs.append((t_write, time.process_time() - t0))
        shutil.rmtree(tmp)
    us = [1e6 * w / n_msgs for w, _ in runs]
    print(
        f"{n_msgs} messages x {repeats}: write+flush {min(us):.2f} us/msg (best; all {', '.join(f'{u:.2f}' for u in us)}), "
        f"with close {1e6 * min(a for _, a in runs) / n_msgs:.2f} us/msg"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
