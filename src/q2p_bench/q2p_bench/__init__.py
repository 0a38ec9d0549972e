"""q2p_bench: every benchmark of the workspace, one module each, run as `python -m q2p_bench.NAME`
(`--help` lists its flags). Outputs go to runs/bench/ of the source tree (else ./runs/bench).

    mpc              make bench: RTI vs IPOPT vs the paper's SLSQP on the X8 references
    mpc_rti          the RTI's timing alone, repeatable on a shared machine
    mpc_edge         beyond the envelope: targets the quad cannot follow
    mpc_instructions instructions per warm RTI step (callgrind)
    robust           make bench-robust: the MPC against plants it does not know
    robust_steady    the steady-error table with and without the disturbance estimate
    motor_model      the MPC's motor model against the sim's thrust lag
    margin           the mimicry margin's warning time and false alarms
    realtime         make bench-realtime: the real-time graphs, idle and with one core busy
    env              make bench-env: the Gymnasium envs' speed and exploring actions
    graph            the full graph: lock-step real-time factor and real-time deadline misses
    bag_writer       CPU per message of the recorder's bag path
    quad_sim, target_model, mavlink_bridge   speed figures of those packages' cores

Shared pieces: q2p_bench.scenarios (the X8 references) and q2p_bench.common (paths, statistics,
the closed loops' controllers and plants)."""
