"""IPOPT's NLP compiled in a background process, and the compiled MPC functions' cache.

Compiling one CasADi function and calling it on NumPy buffers is q2p_vehicle.compiled (shared with
the simulator's integration step); this module adds what only the MPC needs: an nlpsol whose C
source takes a minute of gcc, built off the control loop's thread.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
from pathlib import Path

import casadi as ca

from q2p_vehicle import compiled

LOG = logging.getLogger("q2p_mpc_node.codegen")


# --- an nlpsol's functions, compiled off the caller's thread ------------------------------------
# IPOPT spends 95 % of a rescue in CasADi's interpreter evaluating the NLP's Hessian and Jacobian
# (2.2 + 1.0 ms per iteration, 20-40 iterations). Compiled they take a third of that, and give the
# same numbers bit for bit (the generated C is the interpreter's algorithm). But their source is
# 11 MB of C: 66 s of gcc -O1 at N = 20, far too long to wait for at start-up. So the build runs in
# a child process (niced: it only takes CPU the control loop leaves) and the interpreted solver
# serves until the library is in the cache; from then on every process loads it at once.
NLP_BUILD_STALE_S = 30 * 60.0  # a lock older than this is a build that died
# Set to "0": no background builds (a cached library is still loaded). The test suite sets it.
NLP_BUILD_ENV = "Q2P_BACKGROUND_NLP_BUILD"


def nlp_library_path(nlp_key_fn: ca.Function, solver_name: str, options_repr: str, configured_dir: str = "") -> Path:
    """Where the compiled NLP of an nlpsol lives: keyed by its problem (nlp_key_fn: the cost and
    constraints as one function, quick to serialize, unlike the nlpsol itself), its options and
    the casadi version and flags (function_key)."""
    digest = hashlib.sha256(f"{compiled.function_key(nlp_key_fn)}|{solver_name}|{options_repr}".encode()).hexdigest()[:16]
    return compiled.cache_dir(configured_dir) / f"{solver_name}_nlp_{digest}.so"


class BackgroundNlpBuild:
    """The compiled twin of an nlpsol (ca.nlpsol(name, plugin, library)), built by a child process
    (python -m q2p_mpc_node.nlp_build) the first time it is asked for, loaded once it is cached."""

    def __init__(self, solver: ca.Function, plugin: str, options: dict, library: Path, enabled: bool = True):
        self.solver, self.plugin, self.options, self.library = solver, plugin, options, Path(library)
        self.enabled = enabled and compiled.compiler() is not None
        self.compiled: ca.Function | None = None
        self.process: subprocess.Popen | None = None  # the build this process started, if any
        self._asked = False
        self.outcome = "not asked" if self.enabled else "disabled: interpreted"

    @property
    def lock(self) -> Path:
        return self.library.with_suffix(".building")

    def get(self) -> ca.Function:
        """The compiled solver when its library is cached; otherwise the interpreted one, and a
        build started (once) unless another process is building it."""
        if self.compiled is not None:
            return self.compiled
        if not self.enabled:
            return self.solver
        if self.library.exists():
            self.compiled = ca.nlpsol(self.solver.name(), self.plugin, str(self.library), self.options)
            self.outcome = "compiled"
            return self.compiled
        if not self._asked:
            self._asked = True
            if os.environ.get(NLP_BUILD_ENV, "1") == "0":
                self.outcome = f"not built ({NLP_BUILD_ENV}=0): interpreted"
            else:
                self._start()
        elif self.process is not None and self.process.poll() not in (None, 0):
            self.enabled = False  # the build failed: interpreted from now on (its log says why)
            self.outcome = f"build failed (exit {self.process.returncode}): interpreted"
            LOG.warning("compiling %s failed; using the interpreted NLP (see %s)", self.solver.name(), self.log_path())
        return self.solver

    def log_path(self) -> Path:
        return self.library.with_suffix(".log")

    def _start(self) -> None:
        import sys
        import time

        self.library.parent.mkdir(parents=True, exist_ok=True)
        try:
            if self.lock.exists() and time.time() - self.lock.stat().st_mtime > NLP_BUILD_STALE_S:
                self.lock.unlink()
            fd = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            self.outcome = "another process builds it: interpreted meanwhile"
            return
        os.close(fd)
        source = self.library.with_suffix(".casadi")
        source.write_text(self.solver.serialize())  # ~1.5 s at N = 20, once per problem
        # Niced by nice(1), not a preexec_fn (not safe in a process with threads: a node's executor).
        nice = shutil.which("nice")
        command = [sys.executable, "-m", "q2p_mpc_node.nlp_build", str(source), str(self.library), str(self.lock)]
        with open(self.log_path(), "w") as log:
            self.process = subprocess.Popen(
                ([nice, "-n", "19"] if nice else []) + command,
                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                start_new_session=True,  # it may finish after this process: the next one loads it
            )
        self.outcome = "building: interpreted meanwhile"
