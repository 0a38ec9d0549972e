# Profile "field": JSBSim X8 target -> t2p-MPC -> mavlink_bridge -> PX4 over MAVLink. In the field
# the quad simulator is swapped for the bridge and nothing else changes (config/profiles.yaml: the
# processes, the vehicle file, target_model.engage_from_platform). This file holds the bridge's
# parameters; the other nodes get sim.yaml's.
# With no autopilot answering, mavlink_bridge_node logs "no autopilot HEARTBEAT from system 1 on
# <connection> within 15.0 s" and exits with code 3, so the launcher stops the graph and says why.
mavlink_bridge:
  ros__parameters:
    # The link, always explicit in the field. PX4 SITL / a MAVLink router on this computer:
    # udpin:127.0.0.1:14540 (PX4's offboard port). A companion on the flight controller's TELEM2:
    # serial:/dev/ttyTHS1:921600 (needs pyserial). A remote host needs allow_remote_host: true.
    connection: "udpin:127.0.0.1:14540"
    allow_remote_host: false
    system_id: 1                          # the companion shares the vehicle's system id...
    component_id: 191                     # ...as MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: 1
    target_component: 1
    setpoint_rate_hz: 50.0                # SET_ATTITUDE_TARGET, body rates + thrust
    telemetry_rate_hz: 50.0               # asked of PX4 with MAV_CMD_SET_MESSAGE_INTERVAL
    startup_heartbeat_timeout_s: 15.0
    stream_before_offboard_s: 1.5         # PX4 wants > 1 s of setpoints before OFFBOARD
    allow_arm: false                      # the pilot arms; the bridge only asks for OFFBOARD
    require_mpc_for_offboard: true
    mode_timeout_s: 1.0                   # still stale -> request failsafe_mode
    heartbeat_timeout_s: 1.5              # PX4 heartbeats at 1 Hz: one missed by half a period
    failsafe_mode: hold                   # hold (AUTO.LOITER), position (POSCTL) or land
    geofence_half_width_m: 300.0          # box around the engagement point, north/east: the X8
                                          # flies 18 m/s (270 m in a 15 s scenario); size it to the site
    geofence_half_height_m: 30.0          # and down
    # Thrust map (thrust_map.py): mean motor fraction -> PX4 normalized thrust, anchored at hover.
    # linear if PX4's THR_MDL_FAC matches the motors, sqrt for THR_MDL_FAC = 0 on real props.
    thrust_map: linear
    px4_hover_thrust: 0.5                 # set to the vehicle's MPC_THR_HOVER
    thrust_min: 0.05
    thrust_max: 0.95
    rate_lookahead_s: 0.05                # rates 50 ms ahead in the MPC plan (bridge.py)
    max_rate_radps: 3.5

# PX4's attitude and rate loops fly the bridge's setpoints, not the MPC's motor plan, so the
# disturbance estimator (sim.yaml) would read PX4's moments as a disturbance: off until it models them.
mpc:
  ros__parameters:
    estimate_disturbance: false
