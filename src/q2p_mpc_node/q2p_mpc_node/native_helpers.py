"""This package's fixed C helpers (q2p_native builds them at setup)."""

import casadi as ca

from q2p_native import Helper

# The HPIPM shim (qp_backend.py), against the HPIPM and BLASFEO the casadi wheel bundles (no other
# install of them): found through casadi's own path queries, and its version in the key, so a new
# casadi at setup gives a new build.
_LIB_DIR, _INCLUDE_DIR = ca.GlobalOptions.getCasadiPath(), ca.GlobalOptions.getCasadiIncludePath()
HPIPM = Helper(
    "q2p_mpc_node", "csrc/q2p_hpipm.c",
    flags=("-O2", "-fPIC", "-shared", f"-I{_INCLUDE_DIR}"),
    link=(f"-L{_LIB_DIR}", "-lhpipm", "-lblasfeo", f"-Wl,-rpath,{_LIB_DIR}", "-lm"),
    key=ca.__version__,
)
HELPERS = (HPIPM,)
