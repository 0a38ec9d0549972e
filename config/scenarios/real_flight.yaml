# The real-flight comparison: the target replays the ALFA Carbon-Z flight of 2018-07-18 15:53:31
# (its powered part, 0-116 s) instead of simulating the X8; the quad mimics it through the MPC.
# Paper (60 s climbing turn): per-axis position MSE [0.00182, 0.00357, 0.310] m^2.
# The reference is the least-squares smoothing fit of the log's positions and 19 Hz velocities
# (q2p_target_model.flight_log / log_fit); measured here, 0-60 s, MPC as in sim.yaml:
# MSE [0.00015, 0.00011, 0.00012] m^2 (north, east, down), max error 0.11 m; with the former
# Hermite-spline reference (~1.8 g RMS of spline wiggle) [0.0041, 0.0077, 0.0003].
# The log ships in data/ (data/alfa-carbonz-2018-07-18-15-53-31/README.md: licence, citation);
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
