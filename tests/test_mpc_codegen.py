"""Code generation: compiled once into a cache keyed by the problem, same numbers, and a working
fallback without a compiler. Uses a small function so the compile takes well under a second."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from q2p_mpc_node.config import MpcConfig

from q2p_mpc_node import codegen


def _function(scale: float) -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function("q2p_codegen_probe", [x], [scale * ca.sin(x) * ca.sumsqr(x)])


@pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on this machine")
def test_compiled_function_matches_and_is_cached(tmp_path):
    config = MpcConfig(cache_dir=str(tmp_path))
    fn = _function(2.0)
    compiled = codegen.maybe_compile(fn, config)
    assert codegen.last_outcome == "compiled"
    x = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(np.asarray(compiled(x)), np.asarray(fn(x)), rtol=1e-14)
    codegen.maybe_compile(fn, config)
    assert codegen.last_outcome == "cached"
    # A different problem is a different key, never a stale library.
    assert codegen.library_path(_function(3.0), str(tmp_path)) != codegen.library_path(fn, str(tmp_path))


def test_without_a_compiler_the_interpreted_function_is_used(tmp_path, monkeypatch):
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    fn = _function(2.0)
    assert codegen.maybe_compile(fn, MpcConfig(cache_dir=str(tmp_path))) is fn
    assert codegen.last_outcome.startswith("no C compiler")
    assert not list(tmp_path.iterdir())


def test_failed_compile_falls_back(tmp_path, monkeypatch):
    monkeypatch.setattr(codegen, "compiler", lambda: "false")  # /bin/false: exits 1
    fn = _function(2.0)
    assert codegen.maybe_compile(fn, MpcConfig(cache_dir=str(tmp_path))) is fn
    assert codegen.last_outcome.startswith("compile failed")
