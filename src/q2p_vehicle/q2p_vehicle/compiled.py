"""Compile a CasADi function to C once, with the system compiler, cache the shared library, and
call it on NumPy buffers (no ROS import).

It lives beside the platform dynamics because both their users compile with it: the MPC (its
problem functions, q2p_mpc_node) and the simulator (its integration step, sim.py).

The cache key is a hash of the serialized function (so any change of problem, weights or vehicle
gives a new library) plus the casadi version and the compiler flags. Without a compiler, or when the
build fails, the interpreted function is returned: slower, same numbers.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import pickle
import tempfile
import time
import zlib
from pathlib import Path

import casadi as ca
import numpy as np

import q2p_native as native

# One home for the cache, the compiler lookup and the compile step: q2p_native (cache_dir
# and compiler re-exported: callers and tests use them here).
cache_dir, compiler = native.cache_dir, native.compiler
LOG = logging.getLogger("q2p_vehicle.compiled")
# -O1 builds in a fraction of -O3's time; the generated code is straight-line and gains little more.
CFLAGS = ("-O1", "-fPIC", "-shared")
# Set by the last maybe_compile call: "compiled", "cached", or why the interpreted function is used.
last_outcome = ""


_KEYS: dict[int, tuple] = {}  # id(fn) -> (fn, key): fn held, so its id stays its own


def function_key(fn: ca.Function) -> str:
    """The cache key of fn's generated code (0.13 s to serialize an RTI function: once per fn)."""
    known = _KEYS.get(id(fn))
    if known is not None and known[0] is fn:
        return known[1]
    key = _function_key(fn)
    _KEYS[id(fn)] = (fn, key)
    return key


def _function_key(fn: ca.Function) -> str:
    digest = hashlib.sha256()
    digest.update(fn.serialize().encode())
    digest.update(ca.__version__.encode())
    digest.update(" ".join(CFLAGS).encode())
    return digest.hexdigest()[:16]


def remember_key(fn: ca.Function, key: str) -> None:
    """fn's cache key, known already (a built function loaded from disk with the key it had)."""
    _KEYS[id(fn)] = (fn, key)


def source_digest(*modules) -> str:
    """A hash of the sources (.py, .c) of the given packages: what a built function depends on."""
    digest = hashlib.sha256()
    for module in modules:
        root = Path(module.__file__).parent
        for path in sorted(root.rglob("*")):
            if path.suffix in (".py", ".c", ".h"):
                digest.update(str(path.relative_to(root)).encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()


def built_once(key: str, build, configured_dir: str = ""):
    """What build() returns (CasADi functions and sparsities, in any picklable structure), read from
    the cache when a process built it under this key before. The key must name everything the build
    depends on (the problem and the sources that build it, see source_digest). Building the MPC's
    functions is seconds of symbolic work (common subexpressions over the horizon); loading them is a
    tenth of that, so every node start, episode set-up and test after the first skips it."""
    path = cache_dir(configured_dir) / f"built_{hashlib.sha256(key.encode()).hexdigest()[:24]}.pkl.z"
    try:
        value, keys = pickle.loads(zlib.decompress(path.read_bytes()))
    except FileNotFoundError:
        pass
    except Exception as exc:  # a truncated or foreign file: built again and replaced
        LOG.warning("rebuilding %s: the cached build does not load (%s)", path.name, exc)
    else:
        for fn, fn_key in zip(_functions_in(value), keys, strict=True):
            remember_key(fn, fn_key)
        try:
            os.utime(path)  # used: kept by the pruning below
        except OSError:  # a read-only cache: used as it is
            pass
        return value
    value = build()
    keys = [function_key(fn) for fn in _functions_in(value)]
    try:
        data = zlib.compress(pickle.dumps((value, keys), protocol=pickle.HIGHEST_PROTOCOL), 1)
    except Exception as exc:  # not picklable: used as built, not cached
        LOG.warning("not caching %s: %s", key[:80], exc)
        return value
    tmp_name = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # Written beside and moved in atomically: a concurrent build of the same key writes the same bytes.
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=path.name, delete=False) as tmp:
            tmp_name = tmp.name
            tmp.write(data)
        os.replace(tmp_name, path)
    except OSError as exc:  # a cache that cannot be written: the next start builds again
        LOG.warning("not caching %s: %s", path.name, exc)
        if tmp_name is not None and os.path.exists(tmp_name):
            os.unlink(tmp_name)
        return value
    _prune_built(path.parent)
    return value


BUILT_KEPT_S = 7 * 24 * 3600.0  # a build unused this long (an old version of the code) is removed


def _prune_built(directory: Path) -> None:
    now = time.time()
    for old in directory.glob("built_*.pkl.z"):
        try:
            if now - old.stat().st_mtime > BUILT_KEPT_S:
                old.unlink()
        except OSError:  # removed meanwhile by another process
            pass


def _functions_in(value) -> list:
    """The CasADi functions in value (nested tuples, lists, dicts), in a fixed order."""
    if isinstance(value, ca.Function):
        return [value]
    if isinstance(value, dict):
        value = list(value.values())
    if isinstance(value, (tuple, list)):
        return [fn for item in value for fn in _functions_in(item)]
    return []


def library_path(fn: ca.Function, configured_dir: str = "") -> Path:
    return cache_dir(configured_dir) / f"{fn.name()}_{function_key(fn)}.so"


def maybe_compile(fn: ca.Function, config) -> ca.Function:
    """The compiled twin of fn (built now or loaded from the cache), or fn itself."""
    lib = compiled_library(fn, config)
    return fn if lib is None else ca.external(fn.name(), str(lib))


def compiled_library(fn: ca.Function, config) -> Path | None:
    """The shared library of fn (built now or found in the cache), or None (no compiler, or the
    build failed: last_outcome says which)."""
    global last_outcome
    lib = library_path(fn, getattr(config, "cache_dir", ""))
    if lib.exists():
        last_outcome = "cached"
        return lib
    cc = compiler()
    if cc is None:
        last_outcome = "no C compiler: interpreted"
        LOG.warning("no C compiler found; using the interpreted %s", fn.name())
        return None
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        # CodeGenerator writes into the given directory (fn.generate would write into the cwd).
        generator = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
        generator.add(fn)
        generator.generate(f"{tmp}/")
        error = compile_into(Path(tmp) / f"{fn.name()}.c", lib)
        if error is not None:
            last_outcome = "compile failed: interpreted"
            LOG.warning("compiling %s failed, using the interpreted one: %s", fn.name(), error[-500:])
            return None
    last_outcome = "compiled"
    return lib


def compile_into(source: Path, library: Path) -> str | None:
    """Compiles C source into the shared library `library` (built beside the source, then moved
    in atomically: a concurrent build of the same key just replaces an identical file); None, or
    the compiler's error output."""
    return native.compile_to(source, library, CFLAGS, ("-lm",), compiler())


class DirectCall:
    """fn called on preallocated NumPy buffers: through its generated C entry point (ctypes, when
    compiled) or, interpreted, through CasADi with the results copied into the same buffers.

    A CasADi call from Python converts every argument and result (NumPy <-> DM, tens of us for the
    RTI's vectors); here the caller writes into `inputs[i]` (or shares another call's output array
    as an input: `inputs[i] = other.outputs[j]` before the first call) and reads `outputs[j]`.
    Every input and output must be dense (densify them when building fn)."""

    def __init__(self, fn: ca.Function, config, compiled: bool | None = None):
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise ValueError(f"{fn.name()}: input {fn.name_in(i)} is not dense")
        for i in range(fn.n_out()):
            if not fn.sparsity_out(i).is_dense():
                raise ValueError(f"{fn.name()}: output {fn.name_out(i)} is not dense")
        self.fn = fn
        self.inputs = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        lib = compiled_library(fn, config) if (config.codegen if compiled is None else compiled) else None
        self._c = None
        if lib is not None:
            self._lib = ctypes.CDLL(str(lib))
            # CasADi's generated signatures: int f_work(casadi_int *sz_arg, *sz_res, *sz_iw, *sz_w) and
            # int f(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem),
            # casadi_int a long long, casadi_real a double.
            work = getattr(self._lib, f"{fn.name()}_work")
            work.argtypes = [ctypes.POINTER(ctypes.c_longlong)] * 4
            work.restype = ctypes.c_int
            sizes = [ctypes.c_longlong(0) for _ in range(4)]
            if work(*(ctypes.byref(v) for v in sizes)) != 0:
                raise RuntimeError(f"{fn.name()}_work failed")
            n_arg, n_res, n_iw, n_w = (v.value for v in sizes)
            self._arg = (native.F64_POINTER * max(n_arg, fn.n_in()))()
            self._res = (native.F64_POINTER * max(n_res, fn.n_out()))()
            self._iw = np.zeros(max(n_iw, 1), dtype=np.int64)
            self._w = np.zeros(max(n_w, 1))
            self._c = getattr(self._lib, fn.name())
            self._c.argtypes = [ctypes.POINTER(native.F64_POINTER)] * 2 + [native.I64_POINTER, native.F64_POINTER,
                                                                           ctypes.c_int]
            self._c.restype = ctypes.c_int
        self._bind()

    def _bind(self) -> None:
        """Points the call's argument and result tables at the buffers (bound once: a call passes
        the same typed pointers)."""
        if self._c is None:
            return
        for i, a in enumerate(self.inputs):
            self._arg[i] = native.pointer(a)
        for i, r in enumerate(self.outputs):
            self._res[i] = native.pointer(r)
        self._call_args = (self._arg, self._res, native.pointer(self._iw, native.I64_POINTER),
                           native.pointer(self._w), 0)

    @property
    def compiled(self) -> bool:
        return self._c is not None

    def share_input(self, i: int, array: np.ndarray) -> None:
        """Input i reads `array` itself (another call's output, say): no copy per call."""
        if array.dtype != np.float64 or array.shape != self.inputs[i].shape or not array.flags.c_contiguous:
            raise ValueError(f"{self.fn.name()}: input {i} needs a contiguous float64 array of {self.inputs[i].shape}")
        self.inputs[i] = array
        self._bind()

    def __call__(self) -> list[np.ndarray]:
        if self._c is not None:
            if self._c(*self._call_args) != 0:
                raise RuntimeError(f"{self.fn.name()} failed")
        else:
            for out, value in zip(self.outputs, self.fn.call(self.inputs), strict=True):
                out[:] = np.asarray(value).ravel(order="F")
        return self.outputs
