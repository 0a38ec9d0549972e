"""Compile a CasADi function to C once, with the system compiler, and cache the shared library.

The cache key is a hash of the serialized function (so any change of problem, weights or vehicle
gives a new library) plus the casadi version and the compiler flags. Without a compiler, or when the
build fails, the interpreted function is returned: slower, same numbers.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

LOG = logging.getLogger("q2p_mpc_node.codegen")
# -O1 builds in a fraction of -O3's time; the generated code is straight-line and gains little more.
CFLAGS = ("-O1", "-fPIC", "-shared")
# Set by the last maybe_compile call: "compiled", "cached", or why the interpreted function is used.
last_outcome = ""


def cache_dir(configured: str = "") -> Path:
    path = configured or os.environ.get("Q2P_CACHE_DIR") or str(Path.home() / ".cache" / "q2p")
    return Path(path).expanduser()


def function_key(fn: ca.Function) -> str:
    digest = hashlib.sha256()
    digest.update(fn.serialize().encode())
    digest.update(ca.__version__.encode())
    digest.update(" ".join(CFLAGS).encode())
    return digest.hexdigest()[:16]


def compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def library_path(fn: ca.Function, configured_dir: str = "") -> Path:
    return cache_dir(configured_dir) / f"{fn.name()}_{function_key(fn)}.so"


def maybe_compile(fn: ca.Function, config) -> ca.Function:
    """The compiled twin of fn (built now or loaded from the cache), or fn itself."""
    global last_outcome
    lib = library_path(fn, getattr(config, "cache_dir", ""))
    if lib.exists():
        last_outcome = "cached"
        return ca.external(fn.name(), str(lib))
    cc = compiler()
    if cc is None:
        last_outcome = "no C compiler: interpreted"
        LOG.warning("no C compiler found; using the interpreted %s", fn.name())
        return fn
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        # CodeGenerator writes into the given directory (fn.generate would write into the cwd).
        generator = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
        generator.add(fn)
        generator.generate(f"{tmp}/")
        source = Path(tmp) / f"{fn.name()}.c"
        built = Path(tmp) / lib.name
        result = subprocess.run(
            [cc, *CFLAGS, str(source), "-o", str(built), "-lm"],
            capture_output=True,
            text=True,
        )
        if result.returncode != 0:
            last_outcome = "compile failed: interpreted"
            LOG.warning("compiling %s failed, using the interpreted one: %s", fn.name(), result.stderr[-500:])
            return fn
        # Atomic: a concurrent build of the same key just replaces an identical file.
        os.replace(built, lib)
    last_outcome = "compiled"
    return ca.external(fn.name(), str(lib))
