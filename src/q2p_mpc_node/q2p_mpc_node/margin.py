"""The online mimicry margin: can the quad fly what the aircraft will do over the horizon?

No ROS import. Computed per solve from the solve's reference (N+1 NED/FRD states at T/N spacing)
and the MPC's plan; the node publishes it in its status, the in-process loop records the same.

Two groups of components, each normalised so that 1 is far from the limit and 0 is at it:

The reference against the platform (independent of the solve; Mueller, Hehn, D'Andrea, "A
computationally efficient motion primitive for quadrocopter trajectory generation", IEEE T-RO 2015,
input feasibility): from the reference's world velocities, the accelerations
a_k = (v_{k+s} - v_k) / (s dt) over a window of s nodes (REFERENCE_WINDOW_S), the mass-normalised
thrust they need f_k = a_k - g (g = (0, 0, g) NED; drag left out, as in Mueller), and the jerk
j_k = (a_{k+s} - a_k) / (s dt), which bounds the body rates needed: |omega_xy| <= |j| / |f|.
  ref_thrust     = 1 - m max|f_k| / (4 max_thrust_per_motor_n)
  ref_tilt       = 1 - max tilt(f_k) / tilt bound        tilt(f) = angle of f from the vertical
  ref_body_rate  = 1 - max(|j_k| / min(|f_k|, |f_k+s|)) / BODY_RATE_MAX_RADPS

The plan (what the MPC expects to happen, drag and motor bounds included):
  plan_thrust    = min over the plan's nodes of min(1 - u_mean, u_mean)  (collective thrust
                   headroom, u_mean = the mean of the four motors; 0 = all at 1 or all at 0)
  plan_tilt      = 1 - max planned tilt / tilt bound             tilt = acos(cos roll cos pitch)
  plan_end_error = 1 - |p_plan(T) - p_ref(T)| / END_ERROR_LIMIT_M

  mimicry_margin = min(ref_thrust, ref_tilt, ref_body_rate, plan_end_error)   (TERMS)

Positive: the reference is within the platform's thrust, tilt and rate limits and the plan ends it
within a metre; zero or below: somewhere over the horizon the quad is at or past a limit. At hover
every term is 1 except ref_thrust = 1 - u_hover: the margin is the thrust headroom (0.5 at
thrust-to-weight 2). plan_thrust, plan_tilt, the per-motor headroom (min over the plan of
1 - u_max, and u_min) and the saturated fraction are published but are not terms: a plan at its
bounds is at the limit, not past it, and one that cannot make up for it shows in plan_end_error.
Measured: the real flight's climb at 3 s plans all four motors at 1 (to 1e-6) for 0.3 s and is
tracked within 0.11 m (as a term plan_thrust put the margin at 0 to within 1e-13, an alarm decided
by rounding); after the velocity reversal and the aileron pulse the plans hold 61 deg of tilt for
seconds while the error stays near 0.1 m (as a term plan_tilt kept the alarm on 5.5 s past the
recapture, and gave the aileron pulse a false alarm).

Limits: the vehicle's max_thrust_per_motor_n and mass_kg (the MPC's QuadParams); the tilt bound
acos(m g / (4 max_thrust_per_motor_n)), the largest tilt at which full thrust still holds altitude
(60 deg at thrust-to-weight 2; the MPC's soft bound max_tilt_rad, 46 deg per axis, is a cost
deadzone inside it, and as the bound it alarmed on the roll disturbance and the real flight,
both tracked within 0.11 m: their references need 52 deg and 53 deg); BODY_RATE_MAX_RADPS (220 deg/s:
PX4's default roll and pitch rate limits, MC_ROLLRATE_MAX / MC_PITCHRATE_MAX, the platform this
drives in the field); END_ERROR_LIMIT_M (1 m: the error the report's warning time counts to).
REFERENCE_WINDOW_S = 0.5 s: a peak of acceleration shorter than that moves the position little
(the pitch disturbance's X8 needs 1.5x the quad's thrust for 0.1 s and is tracked within 0.14 m);
with the nodes' own 50 ms differences the reference terms went below 0 on every disturbance the
quad tracked within 0.14 m (python -m q2p_bench.margin measures the warnings).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.frames import velocity_world_from_state_ned

from q2p_vehicle import feasibility

from .closed_loop import saturated_fraction

ROLL, PITCH = 6, 7
BODY_RATE_MAX_RADPS = feasibility.BODY_RATE_MAX_RADPS
END_ERROR_LIMIT_M = 1.0
REFERENCE_WINDOW_S = feasibility.WINDOW_S
# The published components, in order; TERMS are those the margin is the minimum of.
COMPONENTS = ("ref_thrust", "ref_tilt", "ref_body_rate", "plan_thrust", "plan_tilt", "plan_end_error")
TERMS = ("ref_thrust", "ref_tilt", "ref_body_rate", "plan_end_error")


@dataclass(frozen=True)
class MarginLimits:
    mass_kg: float
    gravity_mps2: float
    max_collective_thrust_n: float  # 4 * max_thrust_per_motor_n
    tilt_bound_rad: float  # the level-flight tilt limit acos(m g / max collective thrust)
    body_rate_max_radps: float = BODY_RATE_MAX_RADPS
    end_error_limit_m: float = END_ERROR_LIMIT_M
    reference_window_s: float = REFERENCE_WINDOW_S
    drag: feasibility.Drag = feasibility.NO_DRAG  # the MPC's model's drag: the thrust a speed costs

    @classmethod
    def from_params(cls, params, **overrides) -> MarginLimits:
        """params: QuadParams (the MPC's model of the vehicle)."""
        vehicle = feasibility.Limits.of_params(params)
        values = dict(
            mass_kg=vehicle.mass_kg,
            gravity_mps2=vehicle.gravity_mps2,
            max_collective_thrust_n=vehicle.max_collective_thrust_n,
            tilt_bound_rad=vehicle.tilt_bound_rad,
            drag=vehicle.drag,
        )
        values.update(overrides)
        return cls(**values)


@dataclass
class MimicryMargin:
    margin: float  # min of the TERMS of `components`
    limiting: str  # the component that sets it
    components: dict  # name -> normalised value (1 far, 0 at the limit)
    # Physical values behind them:
    ref_thrust_n: float  # the largest collective thrust the reference needs
    ref_tilt_rad: float  # the largest tilt it needs
    ref_body_rate_radps: float  # the largest body rate its jerk needs (Mueller's bound)
    plan_thrust_headroom: float  # min over the plan of 1 - max motor fraction
    plan_thrust_floor: float  # min motor fraction of the plan
    plan_saturated_fraction: float
    plan_tilt_margin_rad: float  # tilt bound - max planned tilt
    plan_end_error_m: float  # |plan - reference| position at the end of the horizon

    def as_status(self) -> dict:
        """The status keys (mpc_node, mimicry_loop): flat, floats and one string."""
        out = {"mimicry_margin": self.margin, "margin_limiting": self.limiting}
        out.update({f"margin_{k}": v for k, v in self.components.items()})
        out.update(
            ref_thrust_n=self.ref_thrust_n, ref_tilt_rad=self.ref_tilt_rad,
            ref_body_rate_radps=self.ref_body_rate_radps, plan_thrust_headroom=self.plan_thrust_headroom,
            plan_thrust_floor=self.plan_thrust_floor, plan_tilt_margin_rad=self.plan_tilt_margin_rad,
            plan_end_error_m=self.plan_end_error_m,
        )
        return out


def reference_requirements(reference_ned, dt_s: float, limits: MarginLimits) -> tuple[float, float, float]:
    """(collective thrust [N], tilt [rad], body rate [rad/s]) the reference needs at most over its
    horizon: Mueller et al.'s input-feasibility quantities from its velocities (q2p_vehicle.feasibility)."""
    v_world = velocity_world_from_state_ned(np.asarray(reference_ned, dtype=float))
    return feasibility.requirements(v_world, dt_s, limits.mass_kg, limits.gravity_mps2, limits.reference_window_s,
                                    limits.drag)


def evaluate(reference_ned, x_plan, u_plan, dt_s: float, limits: MarginLimits) -> MimicryMargin:
    """The margin of one solve: reference (N+1, 12), plan states (N+1, 12), plan controls (N, 4)."""
    reference = np.asarray(reference_ned, dtype=float)
    x, u = np.asarray(x_plan, dtype=float), np.asarray(u_plan, dtype=float)
    thrust_n, tilt_rad, rate_radps = reference_requirements(reference, dt_s, limits)
    headroom = float(np.min(1.0 - u.max(axis=1)))
    floor = float(u.min())
    collective = u.mean(axis=1)
    plan_tilt = float(np.max(np.arccos(np.clip(np.cos(x[:, ROLL]) * np.cos(x[:, PITCH]), -1.0, 1.0))))
    end_error = float(np.linalg.norm(x[-1, :3] - reference[-1, :3]))
    ref = feasibility.terms(thrust_n, tilt_rad, rate_radps, limits)
    components = {
        "ref_thrust": ref["thrust"],
        "ref_tilt": ref["tilt"],
        "ref_body_rate": ref["body_rate"],
        "plan_thrust": float(min(np.min(1.0 - collective), np.min(collective))),
        "plan_tilt": 1.0 - plan_tilt / limits.tilt_bound_rad,
        "plan_end_error": 1.0 - end_error / limits.end_error_limit_m,
    }
    values = np.array([components[k] for k in TERMS])
    if np.all(np.isfinite(values)):
        i = int(np.argmin(values))
        margin, limiting = float(values[i]), TERMS[i]
    else:  # a non-finite plan or reference: nothing says the quad can fly it
        margin, limiting = float("nan"), "non-finite"
    return MimicryMargin(
        margin=margin, limiting=limiting, components=components, ref_thrust_n=thrust_n,
        ref_tilt_rad=tilt_rad, ref_body_rate_radps=rate_radps, plan_thrust_headroom=headroom,
        plan_thrust_floor=floor, plan_saturated_fraction=saturated_fraction(u),
        plan_tilt_margin_rad=limits.tilt_bound_rad - plan_tilt, plan_end_error_m=end_error,
    )


class MarginMonitor:
    """The margin of each of the mpc node's solves (the node and q2p_bringup.mimicry_loop call it
    alike): limits from the MPC's vehicle model, the node spacing from its config, the reference
    the solve was given."""

    def __init__(self, params, config, **limit_overrides):
        self.config = config
        self.limits = MarginLimits.from_params(params, **limit_overrides)

    def evaluate(self, reference_ned, solution) -> MimicryMargin:
        return evaluate(reference_ned, solution.x_plan, solution.u_plan, self.config.dt_s, self.limits)

    def of_solve(self, inputs, t_ns: int, solution) -> MimicryMargin:
        """The margin of closed_loop.solve_at(controller, inputs, t_ns)'s solution: the same
        reference, resampled from the held inputs again."""
        cfg = self.config
        return self.evaluate(inputs.horizon_at(t_ns, cfg.nodes, cfg.dt_s), solution)


def solve_status(monitor: MarginMonitor, controller, inputs, t_ns: int, solution) -> dict:
    """The status values the mpc node adds after each solve (and mimicry_loop records per tick):
    the margin and its components, the stand-in verdict (standin.py); with the RTI, its rescues so
    far, the last divergence and the last rescue's time; with the reference governor, its state."""
    cfg = monitor.config
    reference = inputs.horizon_at(t_ns, cfg.nodes, cfg.dt_s)
    out = monitor.evaluate(reference, solution).as_status()
    stand_in = getattr(controller, "stand_in", None)
    if stand_in is not None:
        out.update(stand_in.update(inputs.state_ned, reference[0], t_ns))
    solver = controller.solver
    if hasattr(solver, "rescues"):
        out.update(rescues=int(solver.rescues), last_divergence=solver.last_divergence,
                   rescue_time_ms=1e3 * float(getattr(solver, "last_rescue_time_s", 0.0)))
    if getattr(controller, "governor", None) is not None:
        out.update(controller.governor.status())
    if getattr(controller, "estimator", None) is not None:
        d = controller.estimator.estimate  # disturbance.py: world NED force, body FRD moment
        out.update(disturbance_force_ned_mps2=[float(v) for v in d[:3]],
                   disturbance_moment_frd_radps2=[float(v) for v in d[3:]])
    return out
