"""The contract's typed status: what a node publishes is what a reader decodes, through the wire's
codec, for every node's status topic; a status that lacks a required key is refused by name, and a
missing optional key means what its type says."""

from __future__ import annotations

import math

import numpy as np
import pytest
from q2p_msgs_py.status import (
    BridgeStatus,
    FaultCounts,
    MpcStatus,
    PlatformStatus,
    PolicyTask,
    ScenarioStatus,
    ShieldCounts,
    SolveStatus,
    StatusError,
    TargetStatus,
)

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


# --- every node's status topic: what other programs read of it ---------------------------------
COUNTS = FaultCounts(deadline_misses=2, rejected_total=5)
TYPED = {
    "mpc": MpcStatus(solves=7, solve=SOLVE, standing_in=False, rescues=1, failures=0, feedback_ms=0.9,
                     state_age_ms=1.5, command_age_ms=2.5, odometry_skipped=3, counts=COUNTS),
    "quad_sim": PlatformStatus(sim_time_s=12.5, crashed=True, late_commands=4, crash_after_s=9.75,
                               ground_altitude_m=50.0, counts=COUNTS),
    "target_model": TargetStatus(reengagements=2, last_reengage_s=6.5,
                                 shield=ShieldCounts(ticks=100, decisions=10, interventions=3, infeasible=1),
                                 counts=COUNTS),
    "mavlink_bridge": BridgeStatus(engaged=True, counts=FaultCounts(rejected_total=0)),
    "scenario_player": ScenarioStatus(policy=PolicyTask(policy_path="runs/policy.onnx", decisions=40,
                                                        task_return=-3.25, task_terminated=False), counts=COUNTS),
}
# A node publishes more than its type names: diagnostics for people, the codec's own keys.
EXTRA = {"phase": "running", "waiting_for": "", "shield_alpha_mean": 0.25, "rejected_empty": 5}


@pytest.mark.parametrize("node", sorted(TYPED))
def test_every_status_comes_back_as_published_among_other_keys(node):
    status = TYPED[node]
    decoded = _through_the_wire({**EXTRA, **status.values()})
    assert type(status).from_values(decoded) == status
    assert FaultCounts.from_values(decoded) == status.counts  # the report reads every node's counts alike


def test_the_wire_keeps_its_markers_for_none():
    """No crash, no ground, no re-engagement, no shield: the text the nodes have always sent."""
    platform = PlatformStatus(sim_time_s=1.0, crashed=False, late_commands=0)
    target = TargetStatus(reengagements=0)
    decoded = _through_the_wire({**platform.values(), **target.values()})
    assert decoded["crash_after_s"] == -1.0 and math.isnan(decoded["ground_altitude_m"])
    assert decoded["last_reengage_s"] == -1.0 and decoded["shield"] is False
    assert not any(key.startswith("shield_") for key in decoded)
    assert PlatformStatus.from_values(decoded) == platform and TargetStatus.from_values(decoded) == target


def _without(values: dict, key: str) -> dict:
    return {k: v for k, v in values.items() if k != key}


@pytest.mark.parametrize(("kind", "key"), [
    (MpcStatus, "solves"),
    (MpcStatus, "solve_time_ms"),  # its solve's keys, as SolveStatus's
    (PlatformStatus, "sim_time_s"), (PlatformStatus, "crashed"), (PlatformStatus, "late_commands"),
    (TargetStatus, "reengagements"),
    (TargetStatus, "shield_interventions"),  # "shield": True needs its counts
    (BridgeStatus, "engaged"),
    (ScenarioStatus, "policy_path"), (ScenarioStatus, "task_terminated"),  # a policy's task needs every key
])
def test_a_status_without_a_required_key_is_refused_naming_it(kind, key):
    node = next(n for n, s in TYPED.items() if type(s) is kind)
    values = _without(_through_the_wire(TYPED[node].values()), key)
    with pytest.raises(StatusError, match=repr(key)):
        kind.from_values(values)


def test_a_wrong_kind_is_refused_in_every_type():
    with pytest.raises(StatusError, match="'crashed'.*not a bool"):
        PlatformStatus.from_values(_through_the_wire(TYPED["quad_sim"].values()) | {"crashed": "maybe"})
    with pytest.raises(StatusError, match="'rejected_total'.*not a int"):
        FaultCounts.from_values({"rejected_total": "many"})


def test_missing_optional_keys_mean_none():
    # Counts: the bridge has no deadline, the in-process loop neither deadlines nor rejections.
    assert FaultCounts.from_values(_through_the_wire(TYPED["mavlink_bridge"].values())).deadline_misses is None
    assert FaultCounts.from_values({}) == FaultCounts() and FaultCounts().values() == {}
    # The MPC before its first solve, in lock-step: no solve, verdict, rescues or real-time timing.
    waiting = MpcStatus.from_values(_through_the_wire({"solves": 0, "waiting_for": "odometry", "failures": 0}))
    assert waiting.solve is None and waiting.standing_in is None and waiting.rescues is None
    assert waiting.odometry_skipped is None and math.isnan(waiting.state_age_ms) and math.isnan(waiting.feedback_ms)
    assert waiting.counts == FaultCounts() and waiting.failures == 0
    # Real time: the ages go out with odometry_skipped, nan until the first solve measures them.
    realtime = MpcStatus(solves=0, odometry_skipped=0).values()
    assert {"state_age_ms", "command_age_ms", "odometry_skipped"} <= set(realtime)
    back = MpcStatus.from_values(_through_the_wire(realtime))
    assert back.odometry_skipped == 0 and math.isnan(back.command_age_ms)
    # quad_sim's crash time and ground, the target's last re-engagement and shield: none when missing.
    platform = PlatformStatus.from_values({"sim_time_s": 1.0, "crashed": False, "late_commands": 0})
    assert platform.crash_after_s is None and platform.ground_altitude_m is None
    target = TargetStatus.from_values({"reengagements": 0})
    assert target.last_reengage_s is None and target.shield is None
    # A scripted scenario's player: no policy task.
    assert ScenarioStatus.from_values(_through_the_wire({"scenario": "pitch_doublet", **COUNTS.values()})).policy is None


def test_numpy_numbers_go_out_as_numbers():
    """A core's numpy scalar as a status value: the codec would write its repr, read back as text."""
    platform = PlatformStatus(sim_time_s=np.float64(1.5), crashed=np.bool_(False), late_commands=np.int64(2))
    back = PlatformStatus.from_values(_through_the_wire(platform.values()))
    assert (back.sim_time_s, back.crashed, back.late_commands) == (1.5, False, 2)
