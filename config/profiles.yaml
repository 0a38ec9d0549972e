# Profiles: which processes a run starts, and the ROS parameter files they all get, in order
# (launcher only; format: src/q2p_bringup/q2p_bringup/config.py). Adding a profile is adding an
# entry here. The vehicle is one parameter file (config/vehicles/), given to every node: those that
# fly or model it declare its parameters, the others ignore them.

profiles:
  # JSBSim X8 target -> t2p-MPC -> quad simulator; lock-step (quad_sim owns /clock) or real time.
  sim:
    modes: [lockstep, realtime]
    clock_owner: quad_sim
    default_scenario: pitch_disturbance
    lockstep_params: [quad_sim.lockstep, target_model.lockstep_wait_for_policy]
    params_files: [sim.yaml, vehicles/quad_2kg_tw2.yaml]
    processes:
      quad_sim: {executable: quad_sim_node}
      mpc: {executable: mpc_node}
      target_model: {executable: target_model_node}
      scenario_player: {executable: scenario_player}

  # The field: the quad simulator is swapped for the MAVLink bridge to PX4, nothing else changes.
  # The vehicle file must be the real quad's (mass, max thrust) before a flight.
  field:
    modes: [realtime]
    default_scenario: pitch_disturbance
    params_files: [sim.yaml, vehicles/quad_2kg_tw2.yaml, field.yaml]
    node_params:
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
    params_files: [sim.yaml, vehicles/quad_2kg_tw2.yaml, rehearsal.yaml]
    node_params:
      px4_like_vehicle: {connection: "udpout:127.0.0.1:${free_udp_port}"}
      mavlink_bridge: {connection: "udpin:127.0.0.1:${free_udp_port}"}
      target_model: {engage_from_platform: true}   # the X8 spawns at the vehicle's first odometry
    processes:
      px4_like_vehicle: {executable: px4_like_vehicle}
      mavlink_bridge: {executable: mavlink_bridge_node}
      mpc: {executable: mpc_node}
      target_model: {executable: target_model_node}
      scenario_player: {executable: scenario_player}
