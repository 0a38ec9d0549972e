# motor_lag (roll): the paper's roll disturbance with a first-order motor lag T_lag = 1/30 s in the
# simulator only (the MPC's model has none). Paper: noisier motor commands, tracking unchanged; we
# require tracking within 20 % of the lag-free run (roll_disturbance).
q2p_launch:
  ros__parameters:
    duration_s: 15.0
    description: "motor lag 1/30 s in the sim; X8 trim, 0.2 s left-aileron step of 50 % at 5 s"

scenario_player:
  ros__parameters:
    scenario: roll_disturbance
    disturbance_time_s: 5.0
    disturbance_duration_s: 0.2
    disturbance_fraction: 0.5

quad_sim:
  ros__parameters:
    motor_lag: true
    motor_lag_s: 0.0333333333
