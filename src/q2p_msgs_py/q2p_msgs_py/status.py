"""Typed status of the contract: the values a node's status topic carries that another program
reads, as dataclasses encoded (`values()`) and decoded (`from_values`) here and nowhere else.

A status topic is a DiagnosticArray of key/value text (convert.status_bytes / status_from_bytes,
readable by any ROS tool); these types say which keys a reader may rely on, with what type, and
what a missing one means: a field without a default is a key every status has (missing: refused,
StatusError naming it), a field with one is an optional key (missing: the default). A part typed
on its own is there by one key (SolveStatus: saturated_fraction, ShieldCounts: "shield" True,
PolicyTask: task_return) and then needs all of its keys. A node may publish more keys than its
type names (diagnostics for people). `values()` gives plain Python
numbers: the codec writes a numpy scalar's repr ("np.float64(1.5)"), which reads back as text.

    status topic             node              type
    /q2p/mpc/status          mpc               MpcStatus (its last solve: SolveStatus)
    /q2p/platform/status     quad_sim          PlatformStatus
    /q2p/target/status       target_model      TargetStatus (its shield's: ShieldCounts)
    /q2p/bridge/status       mavlink_bridge    BridgeStatus
    /q2p/scenario/status     scenario_player   ScenarioStatus (a policy's task: PolicyTask)
and in each, the fault counts the report sums per node: FaultCounts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


class StatusError(ValueError):
    """A status that lacks a key its type requires, or holds a value of the wrong kind."""


def _kind(values: Mapping[str, Any], name: str, kind: type):
    value = values[name]
    if kind is bool:  # the codec gives True/False back as bools: anything else is not one
        if not isinstance(value, bool):
            raise StatusError(f"status {name!r} = {value!r} is not a bool")
        return value
    try:
        return kind(value)
    except (TypeError, ValueError):
        raise StatusError(f"status {name!r} = {value!r} is not a {kind.__name__}") from None


def _required(values: Mapping[str, Any], name: str, kind: type):
    if name not in values:
        raise StatusError(f"status has no {name!r} (it has: {', '.join(sorted(values))})")
    return _kind(values, name, kind)


def _optional(values: Mapping[str, Any], name: str, kind: type, default=None):
    """The key's value, or `default` where the status has none (a wrong kind is still refused)."""
    return _kind(values, name, kind) if name in values else default


def _none_if_negative(value: float | None) -> float | None:
    """A time that the wire writes -1.0 for when there is none (not yet: a crash, a re-engagement)."""
    return None if value is None or value < 0.0 else value


@dataclass(frozen=True)
class FaultCounts:
    """The fault counters of a node's status, summed per node by the report (deadline_misses_per_node,
    rejected_messages); the last status of a run has the run's counts."""

    deadline_misses: int | None = None  # ticks or solves past their deadline; None: the node has none (the bridge)
    rejected_total: int | None = None  # messages refused (validation.RejectionCounter); None: not counted

    def values(self) -> dict[str, Any]:
        out = {}
        if self.deadline_misses is not None:
            out["deadline_misses"] = int(self.deadline_misses)
        if self.rejected_total is not None:
            out["rejected_total"] = int(self.rejected_total)
        return out

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> FaultCounts:
        return cls(deadline_misses=_optional(values, "deadline_misses", int),
                   rejected_total=_optional(values, "rejected_total", int))


@dataclass(frozen=True)
class SolveStatus:
    """The MPC's last solve, on /q2p/mpc/status (mpc_node) and in the in-process loop's ticks."""

    solver_status: str
    iterations: int
    success: bool
    fallback: str  # "" when the solve's plan was flown, else the fallback that was (guard.py)
    saturated_fraction: float  # the plan's share of motor values on a bound [-]
    solve_time_ms: float
    # The online margin (q2p_mpc_node.margin): nan where the MPC computes none.
    mimicry_margin: float = math.nan

    def values(self) -> dict[str, Any]:
        """The status keys (mimicry_margin only where the MPC computes one)."""
        out = {"solver_status": self.solver_status, "iterations": self.iterations, "success": self.success,
               "fallback": self.fallback, "saturated_fraction": self.saturated_fraction,
               "solve_time_ms": self.solve_time_ms}
        if not math.isnan(self.mimicry_margin):
            out["mimicry_margin"] = self.mimicry_margin
        return out

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> SolveStatus | None:
        """The solve a status describes; None for a status sent before the first solve (it has no
        saturated_fraction); StatusError naming the key when one of a solve's keys is missing."""
        if "saturated_fraction" not in values:
            return None
        margin = values.get("mimicry_margin", math.nan)
        return cls(
            solver_status=_required(values, "solver_status", str), iterations=_required(values, "iterations", int),
            success=_required(values, "success", bool), fallback=_required(values, "fallback", str),
            saturated_fraction=_required(values, "saturated_fraction", float),
            solve_time_ms=_required(values, "solve_time_ms", float),
            mimicry_margin=float(margin) if isinstance(margin, (int, float)) else math.nan,
        )


@dataclass(frozen=True)
class MpcStatus:
    """The MPC's whole status, on /q2p/mpc/status (mpc_node; the in-process loop's per tick): how
    many solves, the last one (SolveStatus) and what the MPC made of it, its timing and counts."""

    solves: int  # since the start (0: none yet)
    solve: SolveStatus | None = None  # the last solve; None before the first
    standing_in: bool | None = None  # the last solve's stand-in verdict (q2p_mpc_node.standin); None: no verdict yet
    rescues: int | None = None  # RTI steps re-solved by IPOPT after a divergence; None: a solver without them
    failures: int | None = None  # solves the guard refused (q2p_mpc_node.guard); None: not counted (the in-process loop)
    # The last solve's input (its odometry) in -> its motor command out; nan: no solve yet, or not timed.
    feedback_ms: float = math.nan
    # Real time only (nan, None in lock-step): node clock at the solve's start minus its odometry's
    # stamp, the same at the command's publication, and odometry a newer one replaced before a solve.
    state_age_ms: float = math.nan
    command_age_ms: float = math.nan
    odometry_skipped: int | None = None
    counts: FaultCounts = field(default_factory=FaultCounts)

    def values(self) -> dict[str, Any]:
        out: dict[str, Any] = {"solves": int(self.solves)}
        if self.solve is not None:
            out.update(self.solve.values())
        if self.standing_in is not None:
            out["standing_in"] = bool(self.standing_in)
        if self.rescues is not None:
            out["rescues"] = int(self.rescues)
        if self.failures is not None:
            out["failures"] = int(self.failures)
        if not math.isnan(self.feedback_ms):
            out["feedback_ms"] = float(self.feedback_ms)
        if self.odometry_skipped is not None:  # real time: the ages go with it, nan until measured
            out.update(state_age_ms=float(self.state_age_ms), command_age_ms=float(self.command_age_ms),
                       odometry_skipped=int(self.odometry_skipped))
        out.update(self.counts.values())
        return out

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> MpcStatus:
        return cls(
            solves=_required(values, "solves", int), solve=SolveStatus.from_values(values),
            standing_in=_optional(values, "standing_in", bool), rescues=_optional(values, "rescues", int),
            failures=_optional(values, "failures", int),
            feedback_ms=_optional(values, "feedback_ms", float, math.nan),
            state_age_ms=_optional(values, "state_age_ms", float, math.nan),
            command_age_ms=_optional(values, "command_age_ms", float, math.nan),
            odometry_skipped=_optional(values, "odometry_skipped", int), counts=FaultCounts.from_values(values),
        )


@dataclass(frozen=True)
class PlatformStatus:
    """The platform simulator's (quad_sim), on /q2p/platform/status: its time, the commands it got
    late, and the crash verdict the launcher ends a run with (q2p_bringup.report, recorder)."""

    sim_time_s: float  # the platform's simulated time
    crashed: bool  # went below its ground: the run's verdict whatever else it says
    late_commands: int  # commands after their tick's deadline (lock-step: its deadline misses)
    crash_after_s: float | None = None  # since engagement; None: no crash (-1.0 on the wire)
    ground_altitude_m: float | None = None  # map frame, up; None: no ground (nan on the wire)
    counts: FaultCounts = field(default_factory=FaultCounts)

    def values(self) -> dict[str, Any]:
        return {
            "sim_time_s": float(self.sim_time_s), "late_commands": int(self.late_commands),
            "crashed": bool(self.crashed),
            "crash_after_s": -1.0 if self.crash_after_s is None else float(self.crash_after_s),
            "ground_altitude_m": math.nan if self.ground_altitude_m is None else float(self.ground_altitude_m),
            **self.counts.values(),
        }

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> PlatformStatus:
        ground = _optional(values, "ground_altitude_m", float)
        return cls(
            sim_time_s=_required(values, "sim_time_s", float), crashed=_required(values, "crashed", bool),
            late_commands=_required(values, "late_commands", int),
            crash_after_s=_none_if_negative(_optional(values, "crash_after_s", float)),
            ground_altitude_m=None if ground is None or math.isnan(ground) else ground,
            counts=FaultCounts.from_values(values),
        )


@dataclass(frozen=True)
class ShieldCounts:
    """The target model's shield (q2p_target_model.shield): ticks it judged and changed."""

    ticks: int  # ticks the shield ran
    decisions: int  # policy commands judged (a new one, or one judged again)
    interventions: int  # ticks that flew a changed command
    infeasible: int  # ticks where no candidate met the margin's bound

    def values(self) -> dict[str, Any]:
        return {"shield_ticks": int(self.ticks), "shield_decisions": int(self.decisions),
                "shield_interventions": int(self.interventions), "shield_infeasible": int(self.infeasible)}

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> ShieldCounts:
        return cls(ticks=_required(values, "shield_ticks", int), decisions=_required(values, "shield_decisions", int),
                   interventions=_required(values, "shield_interventions", int),
                   infeasible=_required(values, "shield_infeasible", int))


@dataclass(frozen=True)
class TargetStatus:
    """The target model's, on /q2p/target/status (the in-process loop's at its end): its last
    resort (q2p_target_model.reengage), its shield and its counts."""

    reengagements: int  # times the aircraft was put back at the platform
    last_reengage_s: float | None = None  # target time of the last; None: none (-1.0 on the wire)
    shield: ShieldCounts | None = None  # None: the target flies without a shield ("shield": False)
    counts: FaultCounts = field(default_factory=FaultCounts)

    def values(self) -> dict[str, Any]:
        return {
            "reengagements": int(self.reengagements),
            "last_reengage_s": -1.0 if self.last_reengage_s is None else float(self.last_reengage_s),
            "shield": self.shield is not None, **(self.shield.values() if self.shield is not None else {}),
            **self.counts.values(),
        }

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> TargetStatus:
        """A missing "shield" is no shield; with "shield": True its counts are required."""
        shielded = _optional(values, "shield", bool, False)
        return cls(
            reengagements=_required(values, "reengagements", int),
            last_reengage_s=_none_if_negative(_optional(values, "last_reengage_s", float)),
            shield=ShieldCounts.from_values(values) if shielded else None, counts=FaultCounts.from_values(values),
        )


@dataclass(frozen=True)
class BridgeStatus:
    """The MAVLink bridge's, on /q2p/bridge/status: whether it is engaged (OFFBOARD confirmed, the
    platform flies the MPC's commands; the field report's tracking window) and its counts."""

    engaged: bool
    counts: FaultCounts = field(default_factory=FaultCounts)

    def values(self) -> dict[str, Any]:
        return {"engaged": bool(self.engaged), **self.counts.values()}

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> BridgeStatus:
        return cls(engaged=_required(values, "engaged", bool), counts=FaultCounts.from_values(values))


@dataclass(frozen=True)
class PolicyTask:
    """A trained policy in the scenario player's slot (q2p_gym.policy_node): the X8's task so far,
    as the env scores it."""

    policy_path: str
    decisions: int  # the policy's decisions so far
    task_return: float  # the sum of the task's rewards over them
    task_terminated: bool  # the task ended (the env's `terminated`) at one of them

    def values(self) -> dict[str, Any]:
        return {"policy_path": str(self.policy_path), "decisions": int(self.decisions),
                "task_return": float(self.task_return), "task_terminated": bool(self.task_terminated)}

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> PolicyTask | None:
        """None for a scripted scenario's status (it has no task_return); with one, every key."""
        if "task_return" not in values:
            return None
        return cls(policy_path=_required(values, "policy_path", str), decisions=_required(values, "decisions", int),
                   task_return=_required(values, "task_return", float),
                   task_terminated=_required(values, "task_terminated", bool))


@dataclass(frozen=True)
class ScenarioStatus:
    """The scenario player's, on /q2p/scenario/status: a policy's task where a policy plays, and
    its counts."""

    policy: PolicyTask | None = None  # None: a scripted scenario
    counts: FaultCounts = field(default_factory=FaultCounts)

    def values(self) -> dict[str, Any]:
        return {**(self.policy.values() if self.policy is not None else {}), **self.counts.values()}

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> ScenarioStatus:
        return cls(policy=PolicyTask.from_values(values), counts=FaultCounts.from_values(values))
