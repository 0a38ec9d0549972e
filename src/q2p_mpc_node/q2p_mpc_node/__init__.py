"""The t2p-MPC: CasADi NMPC core, the paper's SLSQP reference solver, the mpc node."""
