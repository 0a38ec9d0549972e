"""C for q2p, loaded with ctypes (no ROS): the fixed helpers of every package, built when the
workspace is set up, and the compile step of the generated code built on first use.

Fixed helpers: a package with C sources of its own lists them in its `native_helpers` module
(HELPERS, a tuple of Helper), and HELPER_MODULES names those modules. `make setup` runs
`python -m q2p_native build`, which compiles every one of them; a module that calls one
only loads the built library (`load`), and raises NotBuilt, naming the command to run, when it is
missing. There is no Python stand-in: each conversion those helpers do exists in C only.

Generated code (the MPC's and the simulator's CasADi functions, q2p_vehicle.compiled) depends on
the configuration, so it is built on first use into the cache (cache_dir) through compile_to.

A library's file name carries a hash of its source, its flags and what it links, so a changed
source or flag needs a new build (and never loads a stale one).
"""

from __future__ import annotations

import argparse
import ctypes
import hashlib
import importlib
import importlib.util
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# No contraction into fused multiply-adds: a helper's bits do not depend on the compiler's choice.
HELPER_CFLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")
# The modules that declare the fixed helpers of each package (HELPERS in each).
HELPER_MODULES = ("q2p_msgs_py.native_helpers", "q2p_target_model.native_helpers", "q2p_mpc_node.native_helpers")
# Beside the source, in the package's own directory (ignored by git): every process that imports
# the package finds it, whatever Q2P_CACHE_DIR or the working directory say.
BUILD_DIR_NAME = "build"
SETUP_COMMAND = "make setup"
BUILD_COMMAND = "python -m q2p_native build"

# Argument types of array parameters, checked by ctypes at each call (~2.5 us an argument): for
# calls off the hot path, such as a workspace's creation.
F64_ARRAY = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
I32_ARRAY = np.ctypeslib.ndpointer(dtype=np.int32, flags="C_CONTIGUOUS")
# Typed pointers for the hot calls: a buffer bound once (`pointer`, checked then) or a fresh array
# at each call (`argument`, checked there at a third of an ndpointer's cost).
F64_POINTER = ctypes.POINTER(ctypes.c_double)
I32_POINTER = ctypes.POINTER(ctypes.c_int32)
I64_POINTER = ctypes.POINTER(ctypes.c_int64)
_POINTER_DTYPES = {F64_POINTER: np.float64, I32_POINTER: np.int32, I64_POINTER: np.int64}


def _checked(array, pointer_type) -> np.ndarray:
    dtype = _POINTER_DTYPES[pointer_type]
    if not isinstance(array, np.ndarray) or array.dtype != dtype or not array.flags.c_contiguous:
        raise TypeError(f"need a C-contiguous {np.dtype(dtype)} array, got {type(array).__name__} "
                        f"{getattr(array, 'dtype', '')}")
    return array


def pointer(array: np.ndarray, pointer_type=F64_POINTER):
    """A typed pointer to array's data (which it keeps alive), for a buffer bound once."""
    return _checked(array, pointer_type).ctypes.data_as(pointer_type)


def argument(array: np.ndarray, pointer_type=F64_POINTER):
    """array's data as an argument of type pointer_type, for a fresh array at each call: a ctypes
    array over the same memory (it keeps array alive), a third of data_as's or ndpointer's cost."""
    array = _checked(array, pointer_type)
    if not array.flags.writeable:  # from_buffer takes writable memory only
        return array.ctypes.data_as(pointer_type)
    return (pointer_type._type_ * array.size).from_buffer(array)


class NotBuilt(RuntimeError):
    """A fixed helper's library is missing or cannot be loaded."""


class BuildError(RuntimeError):
    """A fixed helper could not be built (no compiler, or the compiler failed)."""


@dataclass(frozen=True)
class Helper:
    """A fixed C helper: its source (a path inside `package`) and how it is compiled and linked
    (key: anything else its build depends on, such as a linked library's version)."""

    package: str
    source: str
    flags: tuple[str, ...] = HELPER_CFLAGS
    link: tuple[str, ...] = ("-lm",)
    key: str = ""

    @property
    def source_path(self) -> Path:
        spec = importlib.util.find_spec(self.package)
        if spec is None or not spec.submodule_search_locations:
            raise NotBuilt(f"package {self.package} (of helper {self.source}) is not importable")
        return Path(next(iter(spec.submodule_search_locations))).resolve() / self.source

    def library(self, root: Path | None = None) -> Path:
        """Where its library is: in root (a test's directory) or beside the source."""
        source = self.source_path
        digest = hashlib.sha256(source.read_bytes())
        digest.update(" ".join([*self.flags, "|", *self.link, "|", self.key]).encode())
        return (root or source.parent / BUILD_DIR_NAME) / f"{source.stem}_{digest.hexdigest()[:16]}.so"


def helpers() -> tuple[Helper, ...]:
    """Every fixed helper of the workspace."""
    return tuple(h for name in HELPER_MODULES for h in importlib.import_module(name).HELPERS)


def load(helper: Helper) -> ctypes.CDLL:
    """The built library of helper; NotBuilt (saying what to run) when it is missing."""
    lib = helper.library()
    how = (f"run `{SETUP_COMMAND}` in the workspace (after changing a helper's source: "
           f"`{BUILD_COMMAND}`)")
    if not lib.exists():
        raise NotBuilt(f"{helper.source_path.name} is not built ({lib} is missing): {how}")
    try:
        return ctypes.CDLL(str(lib))
    except OSError as exc:  # a file that is not a loadable library
        raise NotBuilt(f"{lib} does not load ({exc}): {how}") from exc


def compiler() -> str | None:
    """The C compiler command: $CC, else gcc or cc on PATH, else None."""
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def require_compiler() -> list[str]:
    """The compiler command as an argv prefix, or BuildError naming what is missing."""
    cc = os.environ.get("CC")
    if cc:
        argv = shlex.split(cc)
        if not argv or shutil.which(argv[0]) is None:
            raise BuildError(f"the C compiler CC={cc!r} was not found: install it, or set CC to a C compiler")
        return argv
    found = shutil.which("gcc") or shutil.which("cc")
    if found is None:
        raise BuildError("no C compiler: neither gcc nor cc is on PATH; install one (e.g. gcc) or set CC to one")
    return [found]


def build(helper: Helper, root: Path | None = None) -> Path:
    """Compiles helper into its library (root: elsewhere than beside its source) and removes
    that helper's older builds there; the library, or BuildError with the compiler's output."""
    argv = require_compiler()
    lib = helper.library(root)
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        error = compile_to(helper.source_path, lib, helper.flags, helper.link, argv, build_dir=Path(tmp))
    if error is not None:
        raise BuildError(f"building {helper.source_path} failed:\n{error.strip()}")
    for old in lib.parent.glob(f"{helper.source_path.stem}_*.so"):
        if old != lib:
            old.unlink(missing_ok=True)
    return lib


def build_all(root: Path | None = None) -> list[Path]:
    return [build(h, root) for h in helpers()]


def cache_dir(configured: str = "") -> Path:
    """The cache of generated code: configured, else $Q2P_CACHE_DIR, else ~/.cache/q2p."""
    path = configured or os.environ.get("Q2P_CACHE_DIR") or str(Path.home() / ".cache" / "q2p")
    return Path(path).expanduser()


def compile_to(source: Path, library: Path, flags: Sequence[str], link: Sequence[str], cc: str | Sequence[str],
               build_dir: Path | None = None) -> str | None:
    """The compile step of every q2p build: source into the shared library `library`, built in
    build_dir (default: beside the source) and moved in atomically, so a concurrent build of the
    same key just replaces an identical file. None, or the compiler's error output."""
    built = (build_dir or source.parent) / library.name
    argv = [cc] if isinstance(cc, str) else list(cc)
    try:
        result = subprocess.run([*argv, *flags, str(source), "-o", str(built), *link], capture_output=True, text=True)
    except OSError as exc:  # a compiler that cannot run
        return str(exc)
    if result.returncode != 0:
        return result.stderr or f"exit {result.returncode}"
    os.replace(built, library)
    return None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m q2p_native", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    cmd = sub.add_parser("build", help="compile every package's fixed C helpers")
    cmd.add_argument("--into", type=Path, default=None, help="a directory instead of beside each source (tests)")
    args = parser.parse_args(argv)
    try:
        for lib in build_all(args.into):
            print(f"built {lib}")
    except BuildError as exc:
        print(f"q2p: {exc}", file=sys.stderr)
        return 1
    return 0

