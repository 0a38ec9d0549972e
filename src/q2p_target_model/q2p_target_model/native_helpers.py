"""This package's fixed C helpers (q2p_native builds them at setup)."""

from q2p_native import Helper

# JSBSim's properties to the 12-state in the origin's NED (jsbsim_fdm.py).
JSBSIM_STATE = Helper("q2p_target_model", "csrc/q2p_jsbsim_state.c")
HELPERS = (JSBSIM_STATE,)
