# Beyond the envelope: at 5 s full left aileron for 0.7 s. The X8 rolls past 90 deg and
# dives at ~15 m/s, faster than a thrust-to-weight-2 quad can follow; the real-time iteration
# alone would flip the quad; its divergence rescue (rti.py) holds it. The criteria are checked by
# tests/test_mpc_edge.py and tests/test_beyond_envelope_e2e.py; python -m q2p_bench.mpc_edge measures it.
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
