# The real-flight comparison: the target replays the ALFA Carbon-Z flight in data/ (its powered
# part, 0-116 s) instead of simulating the X8; the quad mimics it through the MPC. The paper's bar
# is its 60 s climbing turn's per-axis position MSE; make demo's table (docs/results.md) compares.
# The reference is the least-squares smoothing fit of the log's positions and 19 Hz velocities
# (q2p_target_model.flight_log / log_fit): an interpolating spline would add acceleration wiggle.
# The log ships in data/ with its README (licence, citation);
# ${data_dir} is $Q2P_DATA_DIR if set, else the repository's data/ (q2p_bringup.config.data_dir).
q2p_launch:
  ros__parameters:
    duration_s: 116.0
    description: "ALFA carbonZ 2018-07-18-15-53-31 flight replay, powered 0-116 s"

target_model:
  ros__parameters:
    source: flight_log
    flight_log_path: ${data_dir}/alfa-carbonz-2018-07-18-15-53-31
    flight_log_format: alfa
    flight_log_start_s: 0.0
    flight_log_end_s: 116.0

scenario_player:
  ros__parameters:
    scenario: trim_hold                  # a flight log needs no policy; the player keeps ticking
