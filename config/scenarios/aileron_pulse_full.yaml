# Beyond the envelope: at 5 s full left aileron for 0.7 s. The X8 rolls past 90 deg and
# dives at ~15 m/s, faster than a thrust-to-weight-2 quad can follow; the real-time iteration
# alone flipped the quad and lost it (tilt 164 deg). With its divergence rescue (rti.py), measured
# in the closed loop without ROS (tests/test_mpc_edge.py): max error 4.6 m, altitude error 3.8 m,
# tilt <= 73 deg, chatter 1.3 % of steps, back under 1 m 4.85 s after the pulse; through the graph
# (tests/test_beyond_envelope_e2e.py) 3.86 m, 3.14 m, 71.7 deg, 0.4 %, 4.56 s.
q2p_launch:
  ros__parameters:
    duration_s: 15.0
    description: "X8 trim, 0.7 s full left-aileron pulse at 5 s (beyond the quad's envelope)"

scenario_player:
  ros__parameters:
    scenario: roll_disturbance
    disturbance_time_s: 5.0
    disturbance_duration_s: 0.7
    disturbance_fraction: 1.0
