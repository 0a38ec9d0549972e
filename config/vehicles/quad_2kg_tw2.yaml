# The paper's platform: a 2 kg quad with thrust-to-weight ~2 (= QuadParams' defaults). A ROS 2
# parameter file whose wildcard section reaches every node of a run: the nodes that fly or model the
# vehicle (quad_sim, mpc, mavlink_bridge, px4_like_vehicle) declare these names, the others ignore
# them. Before a flight, a copy with the real quad's numbers goes in place of this file.
/**:
  ros__parameters:
    mass_kg: 2.0
    arm_length_m: 0.25
    inertia_kg_m2: [0.03, 0.03, 0.05]
    max_thrust_per_motor_n: 9.81       # 4 * 9.81 N / (2 kg * 9.81 m/s^2) = 2
    yaw_moment_per_thrust_m: 0.016
    linear_drag_n_per_mps: [0.40, 0.40, 0.60]
    angular_drag_nm_per_radps: [0.01, 0.01, 0.01]
    gravity_mps2: 9.81
