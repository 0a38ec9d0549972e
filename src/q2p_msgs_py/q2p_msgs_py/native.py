"""Small C helpers, built once with the system compiler into q2p's cache and loaded with ctypes
(no ROS). The home of the cache directory, the compiler lookup and the compile step for every q2p
package: the MPC's and the simulator's generated code (q2p_vehicle.compiled), the HPIPM shim
(q2p_mpc_node), the wire's state arithmetic (wire.py, csrc/q2p_wire.c) and the predictor's
(q2p_target_model) all build through here.

A library's file name carries a hash of its source, its flags and what it links, so a change of
any of them builds a new one. Without a compiler, or when the build fails, `build` returns None and
the caller keeps its Python path (the same numbers, slower). Q2P_NATIVE=0 in the environment keeps
every caller of `load` on its Python path.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

LOG = logging.getLogger("q2p_msgs_py.native")
CSRC = Path(__file__).resolve().parent / "csrc"
# No contraction into fused multiply-adds: the helpers must give the bits of the Python arithmetic
# they stand in for.
HELPER_CFLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")


def cache_dir(configured: str = "") -> Path:
    path = configured or os.environ.get("Q2P_CACHE_DIR") or str(Path.home() / ".cache" / "q2p")
    return Path(path).expanduser()


def compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def library_for(source: Path, flags: Sequence[str], link: Sequence[str] = (), key: str = "",
                configured_dir: str = "") -> Path:
    """Where the library of source built with flags and link lives in the cache (key: anything
    else its build depends on, such as a linked library's version)."""
    digest = hashlib.sha256()
    digest.update(Path(source).read_bytes())
    digest.update(" ".join([*flags, "|", *link, "|", key]).encode())
    return cache_dir(configured_dir) / f"{Path(source).stem}_{digest.hexdigest()[:16]}.so"


def build(source: Path, flags: Sequence[str] = HELPER_CFLAGS, link: Sequence[str] = ("-lm",), key: str = "",
          configured_dir: str = "", cc: str | None = None) -> Path | None:
    """The shared library of a C source (found in the cache, or built now: beside the cache, then
    moved in atomically, so a concurrent build of the same key just replaces an identical file);
    None without a compiler or when the build fails (logged with the compiler's output)."""
    lib = library_for(source, flags, link, key, configured_dir)
    if lib.exists():
        return lib
    cc = cc or compiler()
    if cc is None:
        LOG.warning("no C compiler for %s: its Python path is used", Path(source).name)
        return None
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            error = compile_to(Path(source), lib, flags, link, cc, build_dir=Path(tmp))
    except OSError as exc:  # a cache that cannot be written, a compiler that cannot run
        LOG.warning("building %s into %s failed: %s", Path(source).name, lib.parent, exc)
        return None
    if error is not None:
        LOG.warning("building %s failed: %s", Path(source).name, error[-500:])
        return None
    return lib


def compile_to(source: Path, library: Path, flags: Sequence[str], link: Sequence[str], cc: str,
               build_dir: Path | None = None) -> str | None:
    """The compile step of every q2p build: source into the shared library `library`, built in
    build_dir (default: beside the source) and moved in atomically, so a concurrent build of the
    same key just replaces an identical file. None, or the compiler's error output."""
    built = (build_dir or source.parent) / library.name
    result = subprocess.run([cc, *flags, str(source), "-o", str(built), *link], capture_output=True, text=True)
    if result.returncode != 0:
        return result.stderr or f"exit {result.returncode}"
    os.replace(built, library)
    return None


def load(source: Path) -> ctypes.CDLL | None:
    """The C helper at source built with HELPER_CFLAGS and loaded, or None (no compiler, a failed
    build, or Q2P_NATIVE=0)."""
    if os.environ.get("Q2P_NATIVE", "1") == "0":
        return None
    lib = build(Path(source))
    if lib is None:
        return None
    try:
        return ctypes.CDLL(str(lib))
    except OSError as exc:  # a cached file that is not a loadable library
        LOG.warning("loading %s failed: %s", lib, exc)
        return None
