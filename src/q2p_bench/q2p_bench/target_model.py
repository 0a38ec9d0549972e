"""Speed figures of the X8 core (prints them; no assertions): `python -m q2p_bench.target_model`.

- predict: 1 s horizon, 20 reference nodes, on the private second JSBSim instance (what the node uses)
- save/restore: the same roll-out on the live instance, then the live state put back (the
  alternative the second instance replaces), and how far the live aircraft then departs from an
  undisturbed twin after 1 s
- step, trim
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from q2p_target_model.x8 import X8

from q2p_msgs_py import frames
from q2p_target_model import scenarios


def _per_call_ms(fn, repeats: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats * 1e3


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args(argv)
    x8 = X8.load()
    trim = x8.trim(18.0, 200.0)
    schedule = scenarios.roll_disturbance(trim, at_s=0.3)
    x8.set_state_ned(trim.state_ned(), trim.controls)
    for k in range(60):
        x8.step(schedule.value_at(k * x8.dt_s))
    window = schedule.window(x8.time_s, 1.0)

    predict_ms = _per_call_ms(lambda: x8.predict(window, 1.0, 0.05), 200)

    live = x8.fdm

    def save_run_restore():
        saved = live.full_state()
        for k, u in enumerate(np.repeat(window[1][:1], 120, axis=0)):
            live.set_controls(u)
            live.run(1)
            if (k + 1) % 6 == 0:  # the same 20 node reads as predict
                live.x_ned()
        live.set_full_state(saved)

    restore_ms = _per_call_ms(save_run_restore, 200)
    twin = X8.load()
    twin.set_full_state(x8.full_state())
    x8.set_full_state(x8.full_state())  # both start from a fresh reset: identical histories
    for k in range(120):
        u = schedule.value_at(0.5 + k * x8.dt_s)
        if k == 30:
            save_run_restore()
        x8.step(u)
        twin.step(u)
    disturbance_m = float(np.linalg.norm(x8.state_ned()[frames.POS] - twin.state_ned()[frames.POS]))

    step_us = _per_call_ms(lambda: x8.step(trim.controls), 2000) * 1e3
    trim_ms = _per_call_ms(lambda: x8.trim(18.0, 200.0), 20)
    turn_ms = _per_call_ms(lambda: x8.trim(18.0, 200.0, np.radians(20), np.radians(3)), 20)
    print(f"predict 1 s / 20 nodes (second instance): {predict_ms:.2f} ms per call")
    print(f"save + roll out + restore on the live instance: {restore_ms:.2f} ms per call, "
          f"live aircraft then off its undisturbed twin by {disturbance_m:.2e} m after 1 s")
    print(f"live step incl. state read: {step_us:.1f} us; level trim {trim_ms:.1f} ms; climbing-turn trim {turn_ms:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
