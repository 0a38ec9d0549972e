# The paper's pitch disturbance (Experiments, "Disturbance Tracking"): the X8 flies trimmed, then
# at 5 s an up-elevator step of 50 % of full deflection for 0.2 s. Paper: the quad tracks it well;
# we require max position error < 1 m.
q2p_launch:
  ros__parameters:
    duration_s: 15.0
    description: "X8 trim, 0.2 s up-elevator step of 50 % at 5 s"

scenario_player:
  ros__parameters:
    scenario: pitch_disturbance
    disturbance_time_s: 5.0
    disturbance_duration_s: 0.2
    disturbance_fraction: 0.5
