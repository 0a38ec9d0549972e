"""Code generation: compiled once into a cache keyed by the problem, same numbers, and a working
fallback without a compiler. Uses a small function so the compile takes well under a second."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from q2p_mpc_node.config import MpcConfig

from q2p_mpc_node import codegen
from q2p_vehicle import compiled


def _function(scale: float) -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function("q2p_codegen_probe", [x], [scale * ca.sin(x) * ca.sumsqr(x)])


@pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler on this machine")
def test_compiled_function_matches_and_is_cached(tmp_path):
    config = MpcConfig(cache_dir=str(tmp_path))
    fn = _function(2.0)
    built = compiled.maybe_compile(fn, config)
    assert compiled.last_outcome == "compiled"
    x = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(np.asarray(built(x)), np.asarray(fn(x)), rtol=1e-14)
    compiled.maybe_compile(fn, config)
    assert compiled.last_outcome == "cached"
    # A different problem is a different key, never a stale library.
    assert compiled.library_path(_function(3.0), str(tmp_path)) != compiled.library_path(fn, str(tmp_path))


def test_without_a_compiler_the_interpreted_function_is_used(tmp_path, monkeypatch):
    monkeypatch.setattr(compiled, "compiler", lambda: None)
    fn = _function(2.0)
    assert compiled.maybe_compile(fn, MpcConfig(cache_dir=str(tmp_path))) is fn
    assert compiled.last_outcome.startswith("no C compiler")
    assert not list(tmp_path.iterdir())


def test_failed_compile_falls_back(tmp_path, monkeypatch):
    monkeypatch.setattr(compiled, "compiler", lambda: "false")  # /bin/false: exits 1
    fn = _function(2.0)
    assert compiled.maybe_compile(fn, MpcConfig(cache_dir=str(tmp_path))) is fn
    assert compiled.last_outcome.startswith("compile failed")


# --- IPOPT's NLP, compiled in the background (codegen.BackgroundNlpBuild) ---------------------------
@pytest.fixture
def background_builds(monkeypatch):
    monkeypatch.setenv(codegen.NLP_BUILD_ENV, "1")  # conftest turns them off for the other tests


def _ipopt_problem(tmp_path, **config):
    """A small problem (2 nodes, the fewest the config takes: its NLP compiles in seconds) and a
    state 2 m off a hover reference."""
    from q2p_mpc_node.ipopt_solver import IpoptSolver
    from q2p_mpc_node.ocp import Ocp
    from q2p_vehicle.params import QuadParams

    ocp = Ocp(MpcConfig(nodes=2, solver="ipopt", cache_dir=str(tmp_path), **config), QuadParams())
    x0 = np.zeros(12)
    x0[:3] = [2.0, -1.0, -9.0]
    reference = np.zeros((ocp.N + 1, 12))
    reference[:, 2] = -10.0
    return ocp, IpoptSolver(ocp, warm=False), x0, reference


def _wait_for_build(build, timeout_s: float = 300.0):
    import time

    deadline = time.monotonic() + timeout_s
    while build.process.poll() is None:
        assert time.monotonic() < deadline, "the NLP build did not finish"
        time.sleep(0.2)


@pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler on this machine")
def test_ipopt_nlp_compiled_in_the_background_gives_the_same_numbers(background_builds, tmp_path):
    ocp, solver, x0, reference = _ipopt_problem(tmp_path)
    interpreted = solver.solve(x0, reference)  # the first solve starts the build, and does not wait
    build = solver.cold_build
    assert build.outcome == "building: interpreted meanwhile"
    assert build.lock.exists()
    _wait_for_build(build)
    assert build.process.returncode == 0, build.log_path().read_text()
    assert build.library.exists() and not build.lock.exists()
    assert not build.library.with_suffix(".casadi").exists()  # the serialized solver is removed
    solver.reset()
    compiled = solver.solve(x0, reference)
    assert build.outcome == "compiled"
    assert compiled.success and interpreted.success
    assert compiled.iterations == interpreted.iterations
    np.testing.assert_array_equal(compiled.u_plan, interpreted.u_plan)  # bit for bit
    np.testing.assert_array_equal(compiled.x_plan, interpreted.x_plan)
    # Another solver on the same problem (another process, say) loads the cached library at once.
    _, other, _, _ = _ipopt_problem(tmp_path)
    other.solve(x0, reference)
    assert other.cold_build.outcome == "compiled"


def test_ipopt_nlp_build_failure_keeps_the_interpreted_solver(background_builds, tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "false")  # the child's compiler: /bin/false exits 1
    _, solver, x0, reference = _ipopt_problem(tmp_path)
    first = solver.solve(x0, reference)
    _wait_for_build(solver.cold_build)
    second = solver.solve(x0, reference)
    assert solver.cold_build.outcome.startswith("build failed")
    assert first.success and second.success
    assert not solver.cold_build.library.exists() and not solver.cold_build.lock.exists()


def test_ipopt_nlp_build_is_not_run_twice_at_once(background_builds, tmp_path):
    _, solver, x0, reference = _ipopt_problem(tmp_path)
    solver.cold_build.lock.parent.mkdir(parents=True, exist_ok=True)
    solver.cold_build.lock.touch()  # another process is building this problem
    assert solver.solve(x0, reference).success
    assert solver.cold_build.outcome == "another process builds it: interpreted meanwhile"
    assert not solver.cold_build.library.with_suffix(".casadi").exists()


def _compiled_files(cache) -> list:
    """What a build left in the cache besides the built functions (compiled.built_once's files)."""
    return [p for p in cache.iterdir() if not p.name.startswith("built_")]


def test_ipopt_nlp_not_compiled_when_codegen_is_off(tmp_path):
    _, solver, x0, reference = _ipopt_problem(tmp_path, codegen=False)
    assert solver.solve(x0, reference).success
    assert solver.cold_build.outcome == "disabled: interpreted"
    assert _compiled_files(tmp_path) == []


def test_ipopt_nlp_background_builds_can_be_turned_off(tmp_path, monkeypatch):
    monkeypatch.setenv(codegen.NLP_BUILD_ENV, "0")
    _, solver, x0, reference = _ipopt_problem(tmp_path)
    assert solver.solve(x0, reference).success
    assert solver.cold_build.outcome.startswith("not built")
    assert _compiled_files(tmp_path) == []
