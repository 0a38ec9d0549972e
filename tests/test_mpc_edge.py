"""Held at the edge of the envelope, without ROS: a target the quad cannot follow must
not lose it. The real-time iteration alone flips the quad and loses it on both references below
(measured before the divergence rescue of rti.py: tilt 164 deg, error > 1e6 m, motors chattering
between 0 and 1 at 10-30 % of the steps); with it the quad stays flyable and recaptures.

Criteria (stated in src/q2p_mpc_node/README.md, "Held at the edge"): tilt below 80 deg (the MPC's
soft bound is 46 deg; the rescue's converged plans go up to ~73 deg at the envelope's edge, never
towards the inverted flip of a lost platform), chatter (rescue.CHATTER_*) below 2 % of the
steps, altitude error bounded, position error back under 1 m within a stated time of the target
being flyable again, no fallback plan.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from q2p_bringup.config import load_profile
from q2p_mpc_node.closed_loop import run_closed_loop
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.references import SampledTrajectory
from q2p_mpc_node.rti import RtiSolver
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim, level_state_from_world_velocity
from q2p_vehicle.params import QuadParams

from q2p_mpc_node import references
from q2p_msgs_py import frames

REPO = Path(__file__).resolve().parents[1]
PARAMS = QuadParams()
MAX_TILT_DEG = 80.0
MAX_CHATTER = 0.02


def _sim_config(**extra) -> MpcConfig:
    """The MPC as the sim profile runs it (config/sim.yaml's mpc section), interpreted CasADi."""
    section = load_profile("sim").params_for("mpc")  # its own section and the wildcard's, as rcl merges them
    known = set(MpcConfig.__dataclass_fields__)
    return MpcConfig.from_mapping({**{k: v for k, v in section.items() if k in known}, "codegen": False, **extra})


def _engage(reference: SampledTrajectory) -> np.ndarray:
    x = reference.at(0.0)
    return level_state_from_world_velocity(x[:3], x[8], frames.velocity_world_from_state_ned(x))


def _fly(reference, duration_s, params=PARAMS, **config):
    controller = SafeController(make_solver(_sim_config(**config), params))
    sim = QuadSim(params, x0_ned=_engage(reference))
    return controller, run_closed_loop(controller, sim, reference, duration_s)


def _x8_aileron_pulse(fraction: float, duration_s: float, at_s: float = 5.0, flown_s: float = 18.0):
    """The X8 (JSBSim) trimmed at 18 m/s, 200 m, with a left-aileron pulse: what the scenario
    player and the target model make of config/scenarios/aileron_pulse_full.yaml in lock-step."""
    from q2p_target_model.x8 import X8

    from q2p_target_model import scenarios

    x8 = X8.load()
    level = x8.trim(18.0, 200.0)
    x8.set_state_ned(level.state_ned(), level.controls)
    schedule = scenarios.roll_disturbance(level, at_s=at_s, duration_s=duration_s, fraction=fraction)
    steps = int(round(flown_s / x8.dt_s))
    states = [x8.state_ned()]
    for k in range(steps):
        states.append(x8.step(schedule.value_at(k * x8.dt_s)))
    return SampledTrajectory(np.arange(steps + 1) * x8.dt_s, np.array(states))


def _assert_held(controller, result, max_alt_err_m, recapture_after_s, recapture_within_s):
    err = np.linalg.norm(result.position_error_m, axis=1)
    assert np.all(np.isfinite(err))
    assert result.failures == 0
    assert np.degrees(result.tilt_rad.max()) < MAX_TILT_DEG
    assert result.chatter_fraction < MAX_CHATTER
    assert np.abs(result.position_error_m[:, 2]).max() < max_alt_err_m
    assert result.recapture_time_s(recapture_after_s) < recapture_within_s
    assert controller.solver.rescues > 0  # the case is beyond the iteration alone
    assert controller.solver.last_divergence  # and why is kept


@pytest.fixture(scope="module")
def aileron_run():
    reference = _x8_aileron_pulse(fraction=1.0, duration_s=0.7)
    return _fly(reference, 15.0)


def test_full_aileron_pulse_is_held_and_recaptured(aileron_run):
    """Full left aileron for 0.7 s: the X8 rolls past 90 deg and dives. Measured: max error
    4.6 m, altitude error 3.8 m, tilt 72.6 deg, back under 1 m 4.85 s after the pulse."""
    controller, result = aileron_run
    _assert_held(controller, result, max_alt_err_m=6.0, recapture_after_s=5.7, recapture_within_s=6.5)


def test_full_aileron_pulse_is_held_with_the_heading_weighted():
    """The yaw weighted (1, the heading option of the MPC README): the reference's heading fades
    out past 60 deg of bank (governor.fade_heading). Measured: altitude error 6.67 m, back under
    1 m 6.70 s after the pulse (the unweighted yaw: 5.27 m, 5.25 s); before the command change
    cost (config/sim.yaml) 4.6 m and 5.05 s, and without the fade 8.0 m."""
    weights = list(_sim_config().state_weights)
    weights[frames.YAW] = 1.0
    controller, result = _fly(_x8_aileron_pulse(fraction=1.0, duration_s=0.7), 15.0, state_weights=weights)
    assert controller.governor.heading_faded_steps > 0
    _assert_held(controller, result, max_alt_err_m=7.5, recapture_after_s=5.7, recapture_within_s=7.5)


def test_velocity_reversal_of_40_mps_in_2_s_is_held_and_recaptured():
    """Measured: max error 17.1 m, altitude 6.2 m, tilt 65 deg, back under 1 m 3.45 s after the turn
    (IPOPT at every step: 18.2 m, 5.4 m, 66 deg, 3.55 s)."""
    controller, result = _fly(references.velocity_reversal(), 14.0)
    _assert_held(controller, result, max_alt_err_m=8.0, recapture_after_s=5.0, recapture_within_s=5.0)


def test_thrust_to_weight_1_5_against_a_full_aileron_half_second():
    """A weaker vehicle at the paper's roll manoeuvre made harder (full aileron, 0.5 s)."""
    params = QuadParams(max_thrust_per_motor_n=1.5 * PARAMS.weight_n / 4.0)
    controller, result = _fly(_x8_aileron_pulse(fraction=1.0, duration_s=0.5), 15.0, params=params)
    _assert_held(controller, result, max_alt_err_m=12.0, recapture_after_s=5.5, recapture_within_s=8.5)


def test_divergence_check_rejects_a_plan_that_is_not_the_model():
    solver = RtiSolver(make_solver(_sim_config(), PARAMS).ocp)
    ocp = solver.ocp
    x0 = _engage(references.velocity_reversal())
    w = ocp.cold_guess(x0)  # the hover rollout: gap-free
    assert solver.diverged(w) == ""
    bad = w.copy()
    bad[ocp.x_index[5][0]] += 5.0  # a 5 m jump between two nodes
    assert "gap" in solver.diverged(bad)
    flipped = w.copy()
    flipped[ocp.x_index[-1][6]] = 3.5  # rolled past the singularity, consistent or not
    assert solver.diverged(flipped) != ""
