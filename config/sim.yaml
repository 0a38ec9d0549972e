# Profile "sim": the whole loop in simulation. JSBSim X8 target -> t2p-MPC -> quad simulator.
# A ROS 2 parameter file: every node of the run gets it (`--params-file`), the launcher reads the
# q2p_launch section. Scenarios (config/scenarios/*.yaml) come after it and override it.
q2p_launch:
  ros__parameters:
    modes: [lockstep, realtime]          # the first is the default
    clock_owner: quad_sim                # docs/lockstep.md: the simulator owns /clock
    default_scenario: pitch_disturbance
    # Booleans set to (mode == lockstep) on the command line, as use_sim_time is.
    lockstep_params: [quad_sim.lockstep, target_model.lockstep_wait_for_policy]
    processes:                           # node name: executable, started in this order
      quad_sim: {executable: quad_sim_node}
      mpc: {executable: mpc_node}
      target_model: {executable: target_model_node}
      scenario_player: {executable: scenario_player}
    # The vehicle, once: the simulator flies it and the MPC models it (the paper's quad, T/W = 2).
    # Merged into both nodes' sections below (the launcher expands YAML merges when it writes the
    # run's copy of this file).
    vehicle: &vehicle
      mass_kg: 2.0
      arm_length_m: 0.25
      inertia_kg_m2: [0.03, 0.03, 0.05]
      max_thrust_per_motor_n: 9.81       # thrust-to-weight 2: 4 * 9.81 N / (2 kg * 9.81 m/s^2)
      yaw_moment_per_thrust_m: 0.016
      linear_drag_n_per_mps: [0.40, 0.40, 0.60]
      angular_drag_nm_per_radps: [0.01, 0.01, 0.01]
      gravity_mps2: 9.81

quad_sim:
  ros__parameters:
    <<: *vehicle
    integrator: rk4
    sim_dt_s: 0.005
    motor_lag: false                     # the paper's T_lag = 1/30 s: scenarios motor_lag_*
    motor_lag_s: 0.0333333333
    engage_from_target: true             # spawn at the X8's position, heading and velocity
    lockstep_timeout_s: 2.0
    startup_timeout_s: 120.0
    tick_period_s: 0.02                  # = 1 / mpc.control_rate_hz

mpc:
  ros__parameters:
    <<: *vehicle
    horizon_s: 1.0                       # the paper's T
    nodes: 20
    thrust_weight: 0.5                   # the paper's thrust cost weight
    solver: rti
    control_rate_hz: 50.0

target_model:
  ros__parameters:
    source: jsbsim
    rate_hz: 120.0
    horizon_s: 1.0                       # = mpc.horizon_s
    reference_nodes: 20                  # = mpc.nodes
    initial_airspeed_mps: 18.0
    initial_altitude_m: 100.0
    lockstep_timeout_s: 2.0

scenario_player:
  ros__parameters:
    scenario: trim_hold
    horizon_s: 1.0
