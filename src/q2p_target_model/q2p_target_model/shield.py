"""The shield: a predictive safety filter between the policy and the X8 (no ROS).

Before the X8 flies a policy command window, the shield predicts what the X8 would do over the
horizon under it (the reference the target publishes anyway) and judges whether the quad can fly
that *from its own state now*: the thrust (against gravity and drag), tilt and body rates of the
path that leaves the quad's position and velocity and joins the prediction within closing_time_s
(q2p_vehicle.feasibility, the MPC's mimicry-margin terms). When the smallest of those normalised
terms, the shield margin, is below shield_margin_min, the shield changes the command as little as it
can along the line from the policy's command to a recovery command (wings level, pitch to trim, trim
throttle, from the X8's state now): u(alpha) = u_policy + alpha (u_recovery - u_policy), the
smallest alpha whose prediction meets the bound, found by secant steps on the predicted margin. The X8 then flies
u(alpha): its physics stay the aircraft's own. When not even the recovery meets the bound, the X8
flies whichever of the two came closer, and the decision says the command was infeasible.

After Wabersich & Zeilinger, "A predictive safety filter for learning-based control of
constrained nonlinear dynamical systems" (Automatica 2021), and the flight-envelope protection of
fly-by-wire aircraft.

A decision is kept while the policy holds the same command (an env step's action is held over
several ticks): the X8 flies the same blended command, whose prediction is carried on from tick to
tick (lookahead.py) and checked against the quad's state of each tick; a check below the bound
decides again. So a command the quad can follow costs one margin evaluation per tick (~0.12 ms) and
no extra prediction; a new command that passes costs none either (its prediction is the
reference), one the shield changes costs one or two more (the recovery, the secant step).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from q2p_msgs_py.params import Param, ParamConfig, check_values, dataclass_params, param_field
from q2p_msgs_py.status import ShieldCounts
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames
from q2p_vehicle import feasibility

# The recovery command from the X8's state: aileron against roll and roll rate, elevator against
# the pitch's departure from trim and the pitch rate (positive elevator: nose down), trim throttle.
# Held over the horizon (a command window, not a feedback law), so gains that level a 60 deg bank
# within about the horizon rather than in a snap: the search blends toward it only as far as needed.
RECOVERY_ROLL_GAIN = 0.3  # aileron per rad of roll
RECOVERY_ROLL_RATE_GAIN = 0.1  # aileron per rad/s of roll rate
RECOVERY_PITCH_GAIN = 0.3  # elevator per rad of pitch above trim
RECOVERY_PITCH_RATE_GAIN = 0.05  # elevator per rad/s of pitch rate
VEHICLE_FIELDS = ("mass_kg", "max_thrust_per_motor_n", "gravity_mps2", "linear_drag_n_per_mps",
                  "quadratic_drag_n_per_mps2")
# A decision aims this far above the bound, so that the ticks that carry it on (checked against
# the bound itself, from the quad's newer state) seldom have to decide again: each decision costs
# predictions, a check costs none.
DECISION_BUFFER = 0.05


@dataclass(frozen=True)
class ShieldConfig(ParamConfig):
    """The shield's settings: the target model's parameters of these names."""

    shield: bool = param_field(False, "fly the policy's command only as far as the quad can follow it from its state "
                               "(q2p_target_model/shield.py); false: the policy's command as it is")
    shield_margin_min: float = param_field(0.1, "the shield's bound on the predicted margin (1 far from the quad's "
                                           "thrust, tilt and body-rate limits, 0 at them) [-]", 0.0, 0.95)
    shield_closing_time_s: float = param_field(1.0, "the quad is judged joining the prediction from its state within "
                                               "this [s]", 0.05, 30.0)
    # One secant step: measured against three on uniform actions, twice the env's speed and no tick
    # without a candidate that meets the bound (three fly closer to the edge, whence even the
    # recovery cannot always meet it), at a larger mean change (0.80 against 0.64).
    shield_search_steps: int = param_field(1, "predictions of the search between the policy's and the recovery "
                                           "command, after those two", 0, 20)
    # The platform's limits: the vehicle file's values (the names every vehicle-modelling node declares).
    mass_kg: float = QuadParams().mass_kg
    max_thrust_per_motor_n: float = QuadParams().max_thrust_per_motor_n
    gravity_mps2: float = QuadParams().gravity_mps2
    linear_drag_n_per_mps: tuple[float, float, float] = QuadParams().linear_drag_n_per_mps
    quadratic_drag_n_per_mps2: tuple[float, float, float] = QuadParams().quadratic_drag_n_per_mps2

    def __post_init__(self):
        for name in ("linear_drag_n_per_mps", "quadratic_drag_n_per_mps2"):  # a parameter's list, as QuadParams
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))

    @classmethod
    def params(cls) -> list[Param]:
        """The parameters the target model declares for the shield: its own, then the vehicle's
        (declared as every vehicle-modelling node declares them, so one vehicle block reaches all)."""
        vehicle = {p.name: p for p in dataclass_params(QuadParams) if p.name in VEHICLE_FIELDS}
        return [*dataclass_params(cls), *(vehicle[n] for n in VEHICLE_FIELDS)]

    @classmethod
    def from_values(cls, values: Mapping) -> ShieldConfig:
        return cls(**check_values(cls.params(), values))

    @property
    def limits(self) -> feasibility.Limits:
        return feasibility.Limits.of_params(self)


def _above(a: float, b: float) -> bool:
    """a > b, a non-finite margin below every finite one."""
    return bool(np.isfinite(a) and (not np.isfinite(b) or a > b))


@dataclass(frozen=True)
class ShieldMargin:
    value: float  # min of the terms (nan: a non-finite prediction)
    limiting: str
    terms: dict


@dataclass(frozen=True)
class ShieldDecision:
    """What the shield made of the policy command held at a tick."""

    alpha: float  # 0: the policy's command, 1: the recovery
    feasible: bool  # the applied command's margin meets the bound
    margin_policy: float  # the policy's command's predicted margin (at its decision)
    margin_applied: float  # the applied command's, this tick
    limiting: str  # the term that sets margin_applied
    predictions: int  # predictions made for this tick beyond the reference's own
    values: np.ndarray = field(repr=False)  # the applied command's values (m, 4)


@dataclass
class ShieldCounters:
    ticks: int = 0
    decisions: int = 0  # new policy commands judged (or judged again)
    interventions: int = 0  # ticks that flew a changed command
    infeasible: int = 0  # ticks where no candidate met the bound
    predictions: int = 0  # extra predictions
    alpha_sum: float = 0.0

    def counts(self) -> ShieldCounts:
        """What the target's status says of the shield to other programs (q2p_msgs_py.status)."""
        return ShieldCounts(ticks=self.ticks, decisions=self.decisions, interventions=self.interventions,
                            infeasible=self.infeasible)

    def diagnostics(self) -> dict:
        """The shield's other status keys, for people."""
        return {"shield_predictions": self.predictions,
                "shield_alpha_mean": self.alpha_sum / self.ticks if self.ticks else 0.0}


class Shield:
    def __init__(self, config: ShieldConfig, offsets_s):
        self.config = config
        self.limits = config.limits
        self.offsets_s = np.asarray(offsets_s, dtype=float)
        self.dt_s = float(self.offsets_s[1] - self.offsets_s[0])
        self.counters = ShieldCounters()
        self.last: ShieldDecision | None = None
        self._policy = None  # the policy command last decided on (a HeldCommand)
        self._recovery: np.ndarray | None = None
        self._alpha = 0.0
        self._margin_policy = float("nan")

    # --- the judgement ------------------------------------------------------------------------
    def margin(self, states_ned, x_platform_ned=None) -> ShieldMargin:
        """The shield margin of a prediction (m, 12) at self.offsets_s, from the platform's state
        (None: the prediction alone)."""
        states = np.asarray(states_ned, dtype=float)
        v_world = frames.velocity_world_from_state_ned(states)
        if x_platform_ned is not None:
            x_p = np.asarray(x_platform_ned, dtype=float)
            v_world = feasibility.closing_velocities(
                self.offsets_s, states[:, frames.POS], v_world, x_p[frames.POS],
                frames.velocity_world_from_state_ned(x_p), self.config.shield_closing_time_s)
        lim = self.limits
        need = feasibility.requirements(v_world, self.dt_s, lim.mass_kg, lim.gravity_mps2, lim.window_s, lim.drag)
        terms = feasibility.terms(*need, lim)
        values = np.array(list(terms.values()))
        if not np.all(np.isfinite(values)):
            return ShieldMargin(float("nan"), "non-finite", terms)
        i = int(np.argmin(values))
        return ShieldMargin(float(values[i]), tuple(terms)[i], terms)

    def _meets(self, m: ShieldMargin, buffer: float = 0.0) -> bool:
        return bool(m.value >= self.config.shield_margin_min + buffer)

    @staticmethod
    def recovery_controls(x_ned, trim) -> np.ndarray:
        """Wings level, pitch to the trim's, trim throttle: a command (4,) from the X8's state."""
        x = np.asarray(x_ned, dtype=float)
        roll = float(frames.wrap_angle_rad(x[frames.ROLL]))
        p, q = float(x[frames.RATES_BODY][0]), float(x[frames.RATES_BODY][1])
        u = np.array(trim.controls, dtype=float)
        u[0] = np.clip(-(RECOVERY_ROLL_GAIN * roll + RECOVERY_ROLL_RATE_GAIN * p), -1.0, 1.0)
        u[1] = np.clip(u[1] + RECOVERY_PITCH_GAIN * (float(x[frames.PITCH]) - trim.pitch_rad)
                       + RECOVERY_PITCH_RATE_GAIN * q, -1.0, 1.0)
        return u

    # --- one tick -----------------------------------------------------------------------------
    def reference(self, source, t_s: float, x_platform_ned=None) -> np.ndarray:
        """The reference at t_s of the command the X8 will fly: the policy's held command, or the
        shield's change of it. Holds that command in `source` (a JsbsimTarget) and records the
        decision in self.last."""
        command = source.command
        if command is None or source.command_is_stale(t_s):  # the X8 flies its trim: nothing to judge
            self.last = None
            return source.reference(t_s, self.offsets_s)
        policy_values = command.values
        self.counters.ticks += 1
        predictions = 0
        if self._policy is not None and self._same_as_decided(command):
            values = self._blend(policy_values, self._alpha)
            source.hold_values(values)
            states = source.reference(t_s, self.offsets_s)
            m = self.margin(states, x_platform_ned)
            if self._meets(m):
                return self._record(states, m, values, predictions)
        # A new decision: the policy's command first (its prediction is the reference if it passes).
        self.counters.decisions += 1
        self._policy, self._alpha = command, 0.0
        source.hold_values(policy_values)
        states = source.reference(t_s, self.offsets_s)
        m0 = self.margin(states, x_platform_ned)
        self._margin_policy = m0.value
        if self._meets(m0, DECISION_BUFFER):
            return self._record(states, m0, policy_values, predictions)
        self._recovery = self.recovery_controls(source.state_ned(), source.trim)

        def candidate(alpha: float):
            nonlocal predictions
            values = self._blend(policy_values, alpha)
            source.hold_values(values)
            predicted = source.reference(t_s, self.offsets_s)
            predictions += 1
            return self.margin(predicted, x_platform_ned), predicted

        m1, states1 = candidate(1.0)
        if self._meets(m1) and not self._meets(m1, DECISION_BUFFER):
            best = (1.0, m1, states1)  # only the recovery meets the bound
        elif not self._meets(m1):
            # Nothing on the line meets the bound: the nearer of its ends. The recovery is no refuge
            # from every state (cutting to trim throttle from a fast climb asks the quad to brake
            # harder than the policy's command would). A held command is no backup either: held over
            # the horizon, a command that banks the aircraft rolls it over.
            best = (0.0, m0, states) if _above(m0.value, m1.value) else (1.0, m1, states1)
        else:
            lo, m_lo = 0.0, m0.value
            best = hi = (1.0, m1, states1)
            for _ in range(self.config.shield_search_steps):
                a_hi, m_hi = hi[0], hi[1].value
                # Secant on the margin between the bounds, kept off them by an eighth of the gap.
                aim = self.config.shield_margin_min + DECISION_BUFFER
                a = lo + (a_hi - lo) * (aim - m_lo) / (m_hi - m_lo) if m_hi > m_lo else 0.5 * (lo + a_hi)
                gap = a_hi - lo
                a = float(np.clip(a, lo + gap / 8.0, a_hi - gap / 8.0))
                m, predicted = candidate(a)
                if self._meets(m, DECISION_BUFFER):
                    hi = (a, m, predicted)
                else:
                    lo, m_lo = a, m.value
            best = hi
        self._alpha, m, states = best
        values = self._blend(policy_values, self._alpha)
        source.hold_values(values)
        return self._record(states, m, values, predictions)

    def _blend(self, policy_values: np.ndarray, alpha: float) -> np.ndarray:
        if alpha == 0.0:
            return policy_values
        return policy_values + alpha * (self._recovery[None, :] - policy_values)

    def _same_as_decided(self, command) -> bool:
        """Whether `command` gives every one of its times the values of the command last decided on
        (the same schedule sent again from a later tick, as the env and the player do)."""
        decided = self._policy
        if command is decided:
            return True
        times = command.stamp_s + command.offsets_s
        return bool(np.array_equal(decided.value_at(times), command.values))

    def _record(self, states, m: ShieldMargin, values, predictions: int) -> np.ndarray:
        feasible = self._meets(m)
        self.last = ShieldDecision(self._alpha, feasible, self._margin_policy, m.value, m.limiting, predictions,
                                   np.array(values, dtype=float))
        c = self.counters
        c.interventions += self._alpha > 0.0
        c.infeasible += not feasible
        c.predictions += predictions
        c.alpha_sum += self._alpha
        return states

