# Profile "rehearsal": the field profile against a PX4-like vehicle on 127.0.0.1, started by the
# launcher: JSBSim X8 target -> t2p-MPC -> mavlink_bridge -> MAVLink UDP -> px4_like_vehicle.
# This file holds the parameters of the two q2p_mavlink_bridge nodes; config/profiles.yaml gives
# both the vehicle file and one free UDP port per run in both connection strings (parallel
# rehearsals), and target_model engage_from_platform: the vehicle starts carried at 18 m/s north
# (initial_velocity_enu_mps below), the X8 spawns at its first odometry, then the vehicle is carried
# with the X8 (follow_target_until_offboard) until the bridge engages, as quad_sim's
# engage_from_target does in the sim.
mavlink_bridge:
  ros__parameters:
    connection: "udpin:127.0.0.1:24540"   # not PX4 SITL's 14540, so a SITL on this machine is untouched
    allow_remote_host: false
    system_id: 1
    component_id: 191
    target_system: 1
    target_component: 1
    setpoint_rate_hz: 50.0
    telemetry_rate_hz: 50.0
    startup_heartbeat_timeout_s: 15.0
    stream_before_offboard_s: 1.5
    allow_arm: true                       # rehearsal: the bridge arms the PX4-like vehicle
    require_mpc_for_offboard: true
    mode_timeout_s: 1.0
    heartbeat_timeout_s: 1.5
    failsafe_mode: hold
    geofence_half_width_m: 600.0          # the X8 flies 18 m/s: a 30 s scenario covers 540 m
    geofence_half_height_m: 50.0
    thrust_map: linear                    # the PX4-like vehicle is linear; px4_hover_thrust is its
                                          # hover fraction, derived by the launcher (RULES)
    thrust_min: 0.05
    thrust_max: 0.95
    rate_lookahead_s: 0.05                # rates 50 ms ahead in the plan (bridge.py: 0 would not fly)
    max_rate_radps: 3.5

px4_like_vehicle:
  ros__parameters:
    connection: "udpout:127.0.0.1:24540"  # PX4 SITL's side: sends to the bridge's port
    system_id: 1
    component_id: 1
    sim_dt_s: 0.004                       # 250 Hz physics and rate loop
    telemetry_rate_hz: 50.0
    stream_odometry: true
    offboard_stream_required_s: 1.0       # PX4's rule
    setpoint_gap_s: 0.5
    offboard_loss_timeout_s: 1.0          # COM_OF_LOSS_T
    offboard_loss_mode: position          # COM_OBL_RC_ACT default
    rate_gain_per_s: 30.0
    rate_integral_per_s2: 10.0
    attitude_gain_per_s: 6.5
    max_rate_radps: 3.8
    motor_time_constant_s: 0.02
    initial_position_enu_m: [0.0, 0.0, 100.0]
    initial_yaw_enu_rad: 1.5707963267948966   # facing north
    initial_velocity_enu_mps: [0.0, 18.0, 0.0]  # the X8's cruise, north: the target engages from it
    start_armed: false
    initial_mode: hold
    ground_altitude_m: 0.0
    follow_target_until_offboard: true    # flies with the X8 until armed in OFFBOARD

# PX4's attitude and rate loops fly the bridge's setpoints, not the MPC's motor plan, so the
# disturbance estimator (sim.yaml) would read PX4's moments as a disturbance: off until it models them.
mpc:
  ros__parameters:
    estimate_disturbance: false
