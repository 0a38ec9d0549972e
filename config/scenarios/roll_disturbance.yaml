# The paper's roll disturbance: at 5 s a left-aileron step of 50 % for 0.2 s. Paper: the quad's
# motors saturate from 5.5 s to 10 s and it departs 10 m in altitude (thrust-to-weight 2).
q2p_launch:
  ros__parameters:
    duration_s: 15.0
    description: "X8 trim, 0.2 s left-aileron step of 50 % at 5 s"

scenario_player:
  ros__parameters:
    scenario: roll_disturbance
    disturbance_time_s: 5.0
    disturbance_duration_s: 0.2
    disturbance_fraction: 0.5
