"""The reference predictor carried on from one tick to the next, no ROS.

X8.predict_at restarts a second JSBSim instance from the live aircraft at every reference and flies
it the whole horizon: 120 steps per reference at 120 Hz and T = 1 s, the largest share of a lock-step
tick's CPU. Between two policy commands that agree, the next reference is the last one a control
period on: the same aircraft, flown the same controls. Lookahead keeps its instance where the last
prediction ended and flies it only the steps the new horizon adds (2-3 per 20 ms tick).

It starts again from the live aircraft as X8.predict_at does (and then gives its answer to 1e-6 m:
its JSBSim instance is another one, X8.predict_at's also serves the trim), when
- the controls the new schedule gives a step it already flew differ from those it flew (a new
  command, or one gone stale: any difference, compared exactly),
- its state at the live aircraft's step has drifted from the live state by more than DRIFT_TOLERANCE
  (an instance started mid-flight integrates with a fresh derivative history, and differs from the
  live one by ~1e-3 m/s after one step; carried on for 20 s, by 6 mm),
- the live aircraft was set to another state (X8.epoch), or moved back.
So a reference differs from X8.predict_at's by at most DRIFT_TOLERANCE at its first point plus what
the two instances' integration histories make of it over the horizon (measured: tests/test_lookahead.py).
"""

from __future__ import annotations

import numpy as np

from q2p_msgs_py import frames

from .x8 import X8, StepGrid, schedule_controls

# Per state component [n e d (m), u v w (m/s), roll pitch yaw (rad), p q r (rad/s)]: how far the
# carried instance may be from the live aircraft at the live step. Well under the MPC's tracking
# error (cm) and of the order of a fresh prediction's own first-step difference (~1e-3).
DRIFT_TOLERANCE = np.array([2e-3] * 3 + [5e-3] * 3 + [1e-3] * 3 + [5e-3] * 3)


class Lookahead:
    def __init__(self, aircraft: X8):
        self.aircraft = aircraft
        self._fdm = None  # its own JSBSim instance, made at the first prediction
        self._epoch: int | None = None
        self._raw: dict[int, tuple] = {}  # live step index -> the instance's properties there
        self._states: dict[int, np.ndarray] = {}  # ... and those converted (_state)
        self._controls = np.zeros((0, 4))  # the controls flown from steps _first.._end - 1
        self._first = 0
        self._end: int | None = None  # the step the instance is at
        self._last_u: np.ndarray | None = None
        self.restarts = 0
        self.carried = 0  # predictions that carried the last one on
        self.last_restart_reason = ""

    def predict_at(self, schedule, times_s) -> np.ndarray:
        """X8.predict_at(schedule, times_s) of the live aircraft, carried on where it can be."""
        x8 = self.aircraft
        grid = StepGrid.of(times_s, x8.dt_s)
        now = x8.steps
        u_steps = schedule_controls(schedule, x8.time_s, grid.n_steps, x8.dt_s)
        why = self._why_restart(now, u_steps)
        if why:
            self._restart(now)
            self.restarts += 1
            self.last_restart_reason = why
        else:
            self.carried += 1
        fdm = self._fdm
        new_steps = range(self._end, now + grid.n_steps)
        if len(new_steps):
            flown = u_steps[self._end - now:]
            # Only changes are set (as X8.predict_at: the first step's always).
            changed = np.ones(len(flown), dtype=bool)
            changed[1:] = np.any(flown[1:] != flown[:-1], axis=1)
            if self._last_u is not None:
                changed[0] = bool(np.any(flown[0] != self._last_u))
            raw, run_once, read = self._raw, fdm.step, fdm.raw_state
            for i, step in enumerate(new_steps):
                if changed[i]:
                    fdm.set_controls(flown[i])
                run_once()
                # The properties only; a step is converted when a reference first asks for it
                # (~40 of its 120; the ticks after it for most of the rest).
                raw[step + 1] = read()
            self._last_u = flown[-1].copy()
            self._controls = np.concatenate([self._controls[now - self._first:], flown])
            self._first, self._end = now, now + grid.n_steps
        for store in (self._raw, self._states):
            for step in [s for s in store if s < now]:
                del store[step]
        states = self._states
        missing = [now + k for k in grid.needed if now + k not in states]
        if missing:  # converted at once (in C where it is built)
            states.update(zip(missing, self._fdm.x_ned_from_raws([self._raw[step] for step in missing]), strict=True))
        return grid.interpolate({k: states[now + k] for k in grid.needed})

    def _state(self, step: int) -> np.ndarray:
        """The instance's 12-state at a recorded step (converted once, when first asked for)."""
        x = self._states.get(step)
        if x is None:
            x = self._states[step] = self._fdm.x_ned_from_raw(self._raw[step])
        return x

    def _why_restart(self, now: int, u_steps: np.ndarray) -> str:
        x8 = self.aircraft
        if self._fdm is None or self._epoch != x8.epoch:
            return "the live aircraft was set"
        if now not in self._raw:
            return "the live aircraft is not on the carried steps"
        n_flown = min(self._end, now + len(u_steps)) - now
        flown = self._controls[now - self._first: now - self._first + n_flown]
        if np.any(flown != u_steps[:n_flown]):
            return "the controls changed"
        error = self._state(now) - x8.state_ned()
        error[frames.EULER] = frames.wrap_angle_rad(error[frames.EULER])
        if np.any(np.abs(error) > DRIFT_TOLERANCE):
            return "drifted from the live aircraft"
        return ""

    def _restart(self, now: int) -> None:
        x8 = self.aircraft
        if self._fdm is None:
            self._fdm = x8.new_instance()
        self._fdm.set_full_state(x8.full_state())
        self._epoch = x8.epoch
        self._raw = {now: self._fdm.raw_state()}
        self._states = {}
        self._controls = np.zeros((0, 4))
        self._first = self._end = now
        self._last_u = None
