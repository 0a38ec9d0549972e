# Profiles: which processes a run starts, and the ROS parameter files they all get, in order
# (launcher only; format: src/q2p_bringup/q2p_bringup/config.py). Adding a profile is adding an
# entry here. The vehicle is one parameter file (config/vehicles/), given to every node: those that
# fly or model it declare its parameters, the others ignore them.
#
# Real-time scheduling per process (applied by the launcher when it starts the process, in real-time
# mode only; `q2p-launch --no-scheduling` starts them without): `cpu_affinity` (CPU indices; a CPU
# the computer does not have is refused before anything starts), `sched_policy` fifo|rr with
# `sched_priority` 1-99 (runs before every ordinary process on its CPU: the camera, the logger, a
# build), `nice` (-20..19: the fallback where the real-time class is not permitted, e.g. without
# CAP_SYS_NICE; the launcher says which it got). The control chain is real-time, highest first: the
# MPC, the platform link (it flies the MPC's plan and streams the odometry the MPC answers), the
# target model (the reference), the policy. The MPC and the platform link share CPU 1: they take
# turns (odometry -> solve -> command), and CPU 0 takes the rest; any computer with 2 or more CPUs.
# The sim profile's quad_sim is the vehicle (PX4 has a processor of its own): it runs on CPU 0, since
# below the MPC on CPU 1 it would take each command late and the MPC's estimator would read that as a
# disturbance. `make bench-realtime` measures the deadlines (figures: docs/results.md).

profiles:
  # JSBSim X8 target -> t2p-MPC -> quad simulator; lock-step (quad_sim owns /clock) or real time.
  sim:
    modes: [lockstep, realtime]
    clock_owner: quad_sim
    platform: [quad_sim]                 # real time: started last, once the bag hears the others
    default_scenario: pitch_disturbance
    lockstep_params: [quad_sim.lockstep, target_model.lockstep_wait_for_policy]
    params_files: [sim.yaml, vehicles/quad_2kg_tw2.yaml]
    processes:
      quad_sim: {executable: quad_sim_node, cpu_affinity: [0], sched_policy: fifo, sched_priority: 70, nice: -10}
      mpc: {executable: mpc_node, cpu_affinity: [1], sched_policy: fifo, sched_priority: 80, nice: -15}
      target_model: {executable: target_model_node, sched_policy: fifo, sched_priority: 60, nice: -5}
      scenario_player: {executable: scenario_player, sched_policy: fifo, sched_priority: 50, nice: -5}

  # The field: the quad simulator is swapped for the MAVLink bridge to PX4, nothing else changes.
  # The vehicle file must be the real quad's (mass, max thrust) before a flight.
  field:
    modes: [realtime]
    platform: [mavlink_bridge]           # started last, once the bag hears the others
    default_scenario: pitch_disturbance
    params_files: [sim.yaml, vehicles/quad_2kg_tw2.yaml, field.yaml]
    node_params:
      target_model: {engage_from_platform: true}   # the X8 starts at the quad's state
    processes:
      mavlink_bridge: {executable: mavlink_bridge_node, cpu_affinity: [1], sched_policy: fifo, sched_priority: 70, nice: -10}
      mpc: {executable: mpc_node, cpu_affinity: [1], sched_policy: fifo, sched_priority: 80, nice: -15}
      target_model: {executable: target_model_node, sched_policy: fifo, sched_priority: 60, nice: -5}
      scenario_player: {executable: scenario_player, sched_policy: fifo, sched_priority: 50, nice: -5}

  # The field profile against a PX4-like vehicle on 127.0.0.1 (one free UDP port per run).
  rehearsal:
    modes: [realtime]
    platform: [px4_like_vehicle, mavlink_bridge]  # started last, once the bag hears the others
    default_scenario: pitch_disturbance
    params_files: [sim.yaml, vehicles/quad_2kg_tw2.yaml, rehearsal.yaml]
    node_params:
      px4_like_vehicle: {connection: "udpout:127.0.0.1:${free_udp_port}"}
      mavlink_bridge: {connection: "udpin:127.0.0.1:${free_udp_port}"}
      target_model: {engage_from_platform: true}   # the X8 spawns at the vehicle's first odometry
    processes:
      # The autopilot stand-in: PX4 has a processor of its own; here it runs above the companion's
      # chain on the other CPU, so that its lateness is not mistaken for the controller's.
      px4_like_vehicle: {executable: px4_like_vehicle, cpu_affinity: [0], sched_policy: fifo, sched_priority: 85, nice: -15}
      mavlink_bridge: {executable: mavlink_bridge_node, cpu_affinity: [1], sched_policy: fifo, sched_priority: 70, nice: -10}
      mpc: {executable: mpc_node, cpu_affinity: [1], sched_policy: fifo, sched_priority: 80, nice: -15}
      target_model: {executable: target_model_node, sched_policy: fifo, sched_priority: 60, nice: -5}
      scenario_player: {executable: scenario_player, sched_policy: fifo, sched_priority: 50, nice: -5}
