# Profiles: which processes a run starts, and the parameter files they all get (launcher only;
# format: src/q2p_bringup/q2p_bringup/config.py). Adding a profile is adding an entry here.
#
# The vehicle is written once and given to every node that flies or models it.
vehicles:
  quad_2kg_tw2: &quad_2kg_tw2          # the paper's platform: thrust-to-weight ~2 (QuadParams)
    mass_kg: 2.0
    arm_length_m: 0.25
    inertia_kg_m2: [0.03, 0.03, 0.05]
    max_thrust_per_motor_n: 9.81       # 4 * 9.81 N / (2 kg * 9.81 m/s^2) = 2
    yaw_moment_per_thrust_m: 0.016
    linear_drag_n_per_mps: [0.40, 0.40, 0.60]
    angular_drag_nm_per_radps: [0.01, 0.01, 0.01]
    gravity_mps2: 9.81

profiles:
  # JSBSim X8 target -> t2p-MPC -> quad simulator; lock-step (quad_sim owns /clock) or real time.
  sim:
    modes: [lockstep, realtime]
    clock_owner: quad_sim
    default_scenario: pitch_disturbance
    lockstep_params: [quad_sim.lockstep, target_model.lockstep_wait_for_policy]
    params_files: [sim.yaml]
    node_params:
      quad_sim: *quad_2kg_tw2
      mpc: *quad_2kg_tw2
    processes:
      quad_sim: {executable: quad_sim_node}
      mpc: {executable: mpc_node}
      target_model: {executable: target_model_node}
      scenario_player: {executable: scenario_player}

  # The field: the quad simulator is swapped for the MAVLink bridge to PX4, nothing else changes.
  # The vehicle block must be the real quad's (mass, max thrust) before a flight.
  field:
    modes: [realtime]
    default_scenario: pitch_disturbance
    params_files: [sim.yaml, field.yaml]
    node_params:
      mpc: *quad_2kg_tw2
      mavlink_bridge: *quad_2kg_tw2
      target_model: {engage_from_platform: true}   # the X8 starts at the quad's state
    processes:
      mavlink_bridge: {executable: mavlink_bridge_node}
      mpc: {executable: mpc_node}
      target_model: {executable: target_model_node}
      scenario_player: {executable: scenario_player}

  # The field profile against a PX4-like vehicle on 127.0.0.1 (one free UDP port per run).
  rehearsal:
    modes: [realtime]
    default_scenario: pitch_disturbance
    params_files: [sim.yaml, rehearsal.yaml]
    node_params:
      px4_like_vehicle:
        <<: *quad_2kg_tw2
        connection: "udpout:127.0.0.1:${free_udp_port}"
      mavlink_bridge:
        <<: *quad_2kg_tw2
        connection: "udpin:127.0.0.1:${free_udp_port}"
      mpc: *quad_2kg_tw2
      target_model: {engage_from_platform: true}   # the X8 spawns at the vehicle's first odometry
    processes:
      px4_like_vehicle: {executable: px4_like_vehicle}
      mavlink_bridge: {executable: mavlink_bridge_node}
      mpc: {executable: mpc_node}
      target_model: {executable: target_model_node}
      scenario_player: {executable: scenario_player}
