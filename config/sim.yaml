# Parameters of the sim profile's nodes, a ROS 2 parameter file (no YAML anchors: rcl refuses them).
# config/profiles.yaml lists the processes; every node of the run gets this file, then the vehicle
# (config/vehicles/*.yaml), then the scenario (config/scenarios/*.yaml), which overrides both.
#
# Values that nodes must share are written once. The wildcard section below reaches every node that
# declares the name; a node's own section beats it (keep this section first in the file: rcl applies
# sections in the order it first meets them). Parameters that carry a shared value under another
# name (quad_sim.tick_period_s = 1 / control_rate_hz, target_model.reference_nodes = mpc.nodes) are
# derived by the launcher (q2p_bringup.config.RULES), which refuses a run where they disagree.
# On a command line after this file, `-p NAME:=VALUE` goes to rcl's wildcard entry and loses to a
# node's own section here: `-p NODE:NAME:=VALUE` wins (or set what no section below sets).
/**:
  ros__parameters:
    horizon_s: 1.0                       # the paper's T: the MPC plans over it, the target predicts
                                         # over it, the scenario player's command windows cover it
    control_rate_hz: 50.0                # the MPC's step; the target's reference and the player's
                                         # commands come at it (lock-step: one tick of quad_sim)
    initial_airspeed_mps: 18.0           # the X8's trim: target_model flies it, scenario_player
    initial_altitude_m: 200.0            # trims at it
    aircraft: x8                         # the target: x8, a JSBSim package aircraft (J3Cub, ...) or
                                         # an aircraft directory (q2p_target_model/aircraft.py)
    lockstep_timeout_s: 10.0             # a miss breaks determinism: generous on a loaded machine

quad_sim:
  ros__parameters:
    integrator: rk4
    sim_dt_s: 0.005
    motor_lag: false                     # the paper's T_lag = 1/30 s: scenarios motor_lag_*
    motor_lag_s: 0.0333333333
    engage_from_target: true             # spawn at the X8's position, heading and velocity
    startup_timeout_s: 120.0

mpc:
  ros__parameters:
    nodes: 20
    thrust_weight: 0.5                   # the paper's thrust cost weight
    # Position weight 10 (the paper: 1) tracks tighter; much higher makes the one-iteration RTI
    # diverge. Yaw unweighted, as the paper: a yaw weight holds the heading but costs position and
    # altitude at the envelope's edge (src/q2p_mpc_node/README.md, "Robustness").
    state_weights: [10.0, 10.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # Absolute, not relative to state_weights: chosen with the position weight 10 above.
    rate_weight: 0.1
    # Cost on the first control's change from the command flown now: keeps the RTI from
    # chattering at the envelope's edge; much higher tracks the real flight worse.
    command_change_weight: 2.0
    # Bound on that change [1/s]: 0.5 per 20 ms command, about what a 30-50 ms rotor follows.
    max_command_rate_per_s: 25.0
    # Offset-free tracking: estimate the force and moment the model misses and predict with it.
    estimate_disturbance: true
    # motor_time_constant_s stays 0 (off): the disturbance estimate already absorbs the rotor lag.
    solver: rti
    # Past the envelope's edge: no descent faster than the quad can stop from, a 3 m horizontal
    # leash, and beyond it (recapture, on by default) an intercept of the target at the quad's
    # speed (q2p_mpc_node/governor.py; untouched inside the envelope).
    reference_governor: true

target_model:
  ros__parameters:
    source: jsbsim
    rate_hz: 120.0
    # The last resort (q2p_target_model/reengage.py): an X8 the quad has been more than 10 m from
    # for 0.5 s is moved to the quad, and the report says so. q2p_gym turns it off.
    reengage_error_m: 10.0
    reengage_after_s: 0.5
