# The classical X8 autopilot (q2p_target_model/autopilot.py) in the scenario player's slot: from
# the spawn (heading 0, 200 m) it turns to heading 120 deg and climbs to 215 m, on the target's
# odometry; the baseline a trained heading-task policy is scored against (scripts/eval_policy.py).
q2p_launch:
  ros__parameters:
    duration_s: 40.0
    description: "X8 autopilot: heading 0 -> 120 deg, 200 -> 215 m"

scenario_player:
  ros__parameters:
    scenario: autopilot
    target_heading_deg: 120.0
    target_altitude_m: 215.0
