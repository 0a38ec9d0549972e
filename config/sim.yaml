# Parameters of the sim profile's nodes (config/profiles.yaml lists the processes and adds the
# vehicle block to quad_sim and mpc). A ROS 2 parameter file: every node of the run gets it; the
# scenario's file (config/scenarios/*.yaml) comes after it and overrides it.

quad_sim:
  ros__parameters:
    integrator: rk4
    sim_dt_s: 0.005
    motor_lag: false                     # the paper's T_lag = 1/30 s: scenarios motor_lag_*
    motor_lag_s: 0.0333333333
    engage_from_target: true             # spawn at the X8's position, heading and velocity
    lockstep_timeout_s: 10.0                # a miss breaks determinism: generous on a loaded machine
    startup_timeout_s: 120.0
    tick_period_s: 0.02                  # = 1 / mpc.control_rate_hz

mpc:
  ros__parameters:
    horizon_s: 1.0                       # the paper's T
    nodes: 20
    thrust_weight: 0.5                   # the paper's thrust cost weight
    # Position weight 10 (the paper: 1, i.e. w_x = [1, 1, 1, 0, ...]): tracking on the ALFA flight
    # 0-116 s goes from MSE [0.0100, 0.0132, 0.0106] (0-20 s, weight 1) to [0.0034, 0.0050, 0.0002]
    # m^2, the pitch step's max error from 0.31 to 0.14 m; weight 100 makes the one-iteration RTI
    # diverge on the ALFA reference, 30 is no better than 10. (Those ALFA figures are with the
    # former Hermite reference; with the smoothing fit, 0-60 s: [0.00015, 0.00011, 0.00012] m^2.)
    state_weights: [10.0, 10.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # Rate weight 0.1 (= the node's default; explicit because it was measured with weight 10): real_flight
    # 0-60 s MSE [0.00015, 0.00011, 0.00012] m^2, 0 failed solves; 1.0 gave [0.0020, 0.0018, 0.0010]
    # (x above the paper's 0.00182). The MPC README's failed solves with 0.1 are from 5 m offset starts.
    rate_weight: 0.1
    solver: rti
    control_rate_hz: 50.0

target_model:
  ros__parameters:
    source: jsbsim
    rate_hz: 120.0
    horizon_s: 1.0                       # = mpc.horizon_s
    reference_nodes: 20                  # = mpc.nodes
    control_rate_hz: 50.0
    initial_airspeed_mps: &trim_airspeed 18.0
    initial_altitude_m: &trim_altitude 200.0
    lockstep_timeout_s: 10.0                # a miss breaks determinism: generous on a loaded machine

scenario_player:
  ros__parameters:
    scenario: trim_hold
    horizon_s: 1.0
    control_rate_hz: 50.0
    initial_airspeed_mps: *trim_airspeed # the player trims the X8 as the target does
    initial_altitude_m: *trim_altitude
    lockstep_timeout_s: 10.0                # a miss breaks determinism: generous on a loaded machine
