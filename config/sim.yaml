# Parameters of the sim profile's nodes, a ROS 2 parameter file (no YAML anchors: rcl refuses them).
# config/profiles.yaml lists the processes; every node of the run gets this file, then the vehicle
# (config/vehicles/*.yaml), then the scenario (config/scenarios/*.yaml), which overrides both.
#
# Values that nodes must share are written once. The wildcard section below reaches every node that
# declares the name; a node's own section beats it (keep this section first in the file: rcl applies
# sections in the order it first meets them). Parameters that carry a shared value under another
# name (quad_sim.tick_period_s = 1 / control_rate_hz, target_model.reference_nodes = mpc.nodes) are
# derived by the launcher (q2p_bringup.config.RULES), which refuses a run where they disagree.
# On a command line after this file, `-p NAME:=VALUE` goes to rcl's wildcard entry and loses to a
# node's own section here: `-p NODE:NAME:=VALUE` wins (or set what no section below sets).
/**:
  ros__parameters:
    horizon_s: 1.0                       # the paper's T: the MPC plans over it, the target predicts
                                         # over it, the scenario player's command windows cover it
    control_rate_hz: 50.0                # the MPC's step; the target's reference and the player's
                                         # commands come at it (lock-step: one tick of quad_sim)
    initial_airspeed_mps: 18.0           # the X8's trim: target_model flies it, scenario_player
    initial_altitude_m: 200.0            # trims at it
    aircraft: x8                         # the target: x8, a JSBSim package aircraft (J3Cub, ...) or
                                         # an aircraft directory (q2p_target_model/aircraft.py)
    lockstep_timeout_s: 10.0             # a miss breaks determinism: generous on a loaded machine

quad_sim:
  ros__parameters:
    integrator: rk4
    sim_dt_s: 0.005
    motor_lag: false                     # the paper's T_lag = 1/30 s: scenarios motor_lag_*
    motor_lag_s: 0.0333333333
    engage_from_target: true             # spawn at the X8's position, heading and velocity
    startup_timeout_s: 120.0

mpc:
  ros__parameters:
    nodes: 20
    thrust_weight: 0.5                   # the paper's thrust cost weight
    # Position weight 10 (the paper: 1, i.e. w_x = [1, 1, 1, 0, ...]): tracking on the ALFA flight
    # 0-116 s goes from MSE [0.0100, 0.0132, 0.0106] (0-20 s, weight 1) to [0.0034, 0.0050, 0.0002]
    # m^2, the pitch step's max error from 0.31 to 0.14 m; weight 100 makes the one-iteration RTI
    # diverge on the ALFA reference, 30 is no better than 10. (Those ALFA figures are with the
    # former Hermite reference; with the smoothing fit, 0-60 s: [0.00015, 0.00011, 0.00012] m^2.)
    # Yaw unweighted: a yaw weight of 1 holds the heading within 3 deg of the aircraft's after the
    # 5 m offset start (unweighted it drifts to 90 deg) but cost the full-aileron edge case 8.0 m of
    # altitude (3.8 m unweighted) and the real flight 0.062 m of altitude departure (0.046 m):
    # src/q2p_mpc_node/README.md, "Robustness".
    state_weights: [10.0, 10.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # Rate weight 0.1 (= the node's default; explicit because it was measured with weight 10): real_flight
    # 0-60 s MSE [0.00015, 0.00011, 0.00012] m^2, 0 failed solves; 1.0 gave [0.0020, 0.0018, 0.0010]
    # (x above the paper's 0.00182). The MPC README's failed solves with 0.1 are from 5 m offset starts.
    rate_weight: 0.1
    # Command change weight 2: the first control's change from the command flown now.
    # The full envelope grid (make envelope): cells with motor chatter above 2 % 18 -> 4 of 160,
    # worst 4.6 -> 2.9 %; and every demo scenario tracks better (pitch max 0.136 -> 0.113 m, real
    # flight MSE z 1.04e-4 -> 7.3e-5 m^2). Weight 5 chattered less at the edge but the pitch RMSE
    # and the real flight got worse (max 0.106 -> 0.124 m): src/q2p_mpc_node/README.md.
    command_change_weight: 2.0
    # The first control's change bounded too: 25 /s, 0.5 per 20 ms command (the period
    # is mpc_node's control_rate_hz). The full envelope grid: cells with chatter above 2 % 5 -> 0
    # (above 1 %: 17 -> 0, worst 3.5 -> 0.9 %), none lost, the demo scenarios unchanged (it never
    # binds there): src/q2p_mpc_node/README.md, "First control change bound".
    max_command_rate_per_s: 25.0
    # Offset-free tracking: the MPC estimates the force and moment its model misses and
    # predicts with it; the steady error under drag x1.5, mass +-20 %, thrust -10 % or 5 m/s of wind
    # goes from 3-17 cm to under 1.2 cm (src/q2p_mpc_node/README.md, "Robustness"; make bench-robust).
    estimate_disturbance: true
    # The motor model (motor_time_constant_s) stays off (0): against the thrust lag it models the
    # steady error is unchanged and the max error 1-3 cm larger, and a lag-free plant pays 1 cm of
    # max error (src/q2p_mpc_node/README.md, "Robustness"; python -m q2p_bench.motor_model).
    solver: rti
    # Past the envelope's edge: no descent faster than the quad can stop from, a 3 m horizontal
    # leash (q2p_mpc_node/governor.py; untouched inside the envelope).
    reference_governor: true

target_model:
  ros__parameters:
    source: jsbsim
    rate_hz: 120.0
    # The last resort (q2p_target_model/reengage.py): an X8 the quad has been more than 10 m from
    # for 0.5 s is moved to the quad, and the report says so. Without it the envelope's worst cells
    # (T/W 1.5, 100 % for 1 s) ended 25-29 m away; with 1 s, the X8 flew 20 m off again after some
    # re-engagements (README, "Envelope"). q2p_gym turns it off.
    reengage_error_m: 10.0
    reengage_after_s: 0.5
