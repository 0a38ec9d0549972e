"""The contract's typed status: what a node publishes is what a reader decodes, through the wire's
codec, and a status that lacks a solve's key is refused by name."""

from __future__ import annotations

import math

import pytest
from q2p_msgs_py.status import SolveStatus, StatusError

from q2p_msgs_py import convert

SOLVE = SolveStatus(solver_status="Solve_Succeeded", iterations=3, success=True, fallback="",
                    saturated_fraction=0.25, solve_time_ms=0.7, mimicry_margin=0.42)


def _through_the_wire(values: dict) -> dict:
    _stamp, decoded = convert.status_from_bytes(convert.status_bytes("mpc", values, 20_000_000))
    return decoded


def test_a_solve_comes_back_as_published_among_other_keys():
    decoded = _through_the_wire({"solves": 7, **SOLVE.values(), "cost": 1.5})
    assert SolveStatus.from_values(decoded) == SOLVE


def test_no_margin_is_nan_and_not_published():
    solve = SolveStatus("x", 1, False, "hover", 1.0, 2.0)
    assert "mimicry_margin" not in solve.values()
    back = SolveStatus.from_values(_through_the_wire(solve.values()))
    assert math.isnan(back.mimicry_margin) and back.fallback == "hover" and back.success is False


def test_a_status_before_the_first_solve_has_none():
    assert SolveStatus.from_values(_through_the_wire({"solves": 0, "waiting_for": "odometry"})) is None


@pytest.mark.parametrize("key", ["solver_status", "iterations", "success", "fallback", "solve_time_ms"])
def test_a_solve_without_one_of_its_keys_is_refused_naming_it(key):
    values = _through_the_wire(SOLVE.values())
    del values[key]
    with pytest.raises(StatusError, match=repr(key)):
        SolveStatus.from_values(values)


def test_a_wrong_kind_is_refused():
    values = _through_the_wire(SOLVE.values()) | {"success": "yes"}
    with pytest.raises(StatusError, match="'success'.*not a bool"):
        SolveStatus.from_values(values)
