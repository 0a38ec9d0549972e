# The classical X8 autopilot through three waypoints at low altitude (q2p_gym's waypoints task's
# "car-park" box: 300 m x 300 m, 20-100 m up): the bearing to each waypoint and its altitude,
# the next one within autopilot_acceptance_radius_m horizontally.
q2p_launch:
  ros__parameters:
    duration_s: 60.0
    description: "X8 autopilot through 3 waypoints at 40-60 m, spawn at 50 m"

target_model:
  ros__parameters:
    initial_position_enu_m: [0.0, 0.0, 50.0]
    initial_altitude_m: 50.0             # the atmosphere and the trim of the spawn; the player's too

scenario_player:
  ros__parameters:
    scenario: autopilot_waypoints
    initial_altitude_m: 50.0
    waypoints_enu_m: [0.0, 100.0, 55.0, 90.0, 20.0, 45.0, -60.0, -60.0, 60.0]
