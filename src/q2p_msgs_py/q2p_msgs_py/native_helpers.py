"""This package's fixed C helpers (q2p_native builds them at setup)."""

from q2p_native import Helper

# The wire's state conversions (wire.py).
WIRE = Helper("q2p_msgs_py", "csrc/q2p_wire.c")
HELPERS = (WIRE,)
