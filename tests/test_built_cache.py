"""The MPC's built functions kept on disk (Ocp.memo's persist, compiled.built_once): a solver on a
problem built before loads them and solves bit for bit as the one that built them; another problem is
another key; a broken file is built again; a problem on an injected model is never kept."""

from __future__ import annotations

import logging

import numpy as np
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.ocp import Ocp
from q2p_mpc_node.rti import RtiSolver
from q2p_vehicle.dynamics import casadi_dynamics
from q2p_vehicle.params import QuadParams

from q2p_mpc_node import references

PARAMS = QuadParams()


def _config(tmp_path, **values) -> MpcConfig:
    return MpcConfig(nodes=5, codegen=False, cache_dir=str(tmp_path), **values)


def _plans(ocp: Ocp) -> list[np.ndarray]:
    """Three closed-loop-like solves from a 1 m offset: the plans, for bit-for-bit comparison."""
    solver = RtiSolver(ocp)
    line = references.straight_line()
    x0 = line.at(0.0)
    x0[2] += 1.0
    plans = []
    for k in range(3):
        solution = solver.solve(x0, line.horizon(0.02 * k, ocp.N, ocp.dt_s))
        plans.append(solution.u_plan.copy())
    return plans


def _built_files(tmp_path) -> list:
    return sorted(tmp_path.glob("built_*"))


def test_a_problem_built_before_is_loaded_and_solves_bit_for_bit(tmp_path):
    config = _config(tmp_path)
    first = _plans(Ocp(config, PARAMS))
    files = _built_files(tmp_path)
    assert files, "nothing was kept"
    inodes = [f.stat().st_ino for f in files]
    again = _plans(Ocp(config, PARAMS))  # a fresh Ocp: its memo is empty, the disk is not
    assert [f.stat().st_ino for f in _built_files(tmp_path)] == inodes  # read, not written again
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)


def test_another_problem_is_another_key(tmp_path):
    _plans(Ocp(_config(tmp_path), PARAMS))
    before = set(_built_files(tmp_path))
    _plans(Ocp(_config(tmp_path, thrust_weight=0.25), PARAMS))
    assert set(_built_files(tmp_path)) > before
    before = set(_built_files(tmp_path))
    _plans(Ocp(_config(tmp_path), QuadParams(mass_kg=PARAMS.mass_kg * 1.2)))
    assert set(_built_files(tmp_path)) > before


def test_a_broken_file_is_built_again(tmp_path, caplog):
    config = _config(tmp_path)
    first = _plans(Ocp(config, PARAMS))
    for path in _built_files(tmp_path):
        path.write_bytes(path.read_bytes()[:100])  # truncated: as a killed writer would never leave it
    with caplog.at_level(logging.WARNING, logger="q2p_vehicle.compiled"):
        again = _plans(Ocp(config, PARAMS))
    assert "does not load" in caplog.text
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    # Replaced by whole files: the next problem loads them without a warning.
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="q2p_vehicle.compiled"):
        _plans(Ocp(config, PARAMS))
    assert "does not load" not in caplog.text


def test_an_injected_model_is_never_kept(tmp_path):
    ocp = Ocp(_config(tmp_path), PARAMS, casadi_dynamics(PARAMS))
    assert ocp.problem_key is None
    _plans(ocp)
    assert _built_files(tmp_path) == []


def test_a_build_unused_for_a_week_is_removed_when_another_is_written(tmp_path):
    import os
    import time

    from q2p_vehicle import compiled

    stale, used = tmp_path / "built_stale.pkl.z", tmp_path / "built_used.pkl.z"
    for path in (stale, used):
        path.write_bytes(b"")
    week_ago = time.time() - compiled.BUILT_KEPT_S - 60.0
    os.utime(stale, (week_ago, week_ago))
    _plans(Ocp(_config(tmp_path), PARAMS))
    assert not stale.exists() and used.exists()


def test_a_cache_that_cannot_be_written_builds_and_says_so(tmp_path, monkeypatch, caplog):
    from q2p_vehicle import compiled

    def refused(*args, **kwargs):
        raise PermissionError("read-only file system")

    monkeypatch.setattr(compiled.os, "replace", refused)
    with caplog.at_level(logging.WARNING, logger="q2p_vehicle.compiled"):
        plans = _plans(Ocp(_config(tmp_path), PARAMS))
    assert "not caching" in caplog.text and "read-only" in caplog.text
    assert _built_files(tmp_path) == []  # nor a partial file left behind
    assert plans[0].shape == (5, 4)
