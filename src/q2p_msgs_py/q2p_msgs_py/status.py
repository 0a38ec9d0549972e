"""Typed status of the contract: the values a node's status topic carries that another program
reads, as dataclasses encoded (`values()`) and decoded (`from_values`) here and nowhere else.

A status topic is a DiagnosticArray of key/value text (convert.status_bytes / status_from_bytes,
readable by any ROS tool); these types say which keys a reader may rely on, with what type, and
what a missing one means. A node may publish more keys than its type names (diagnostics for
people, the report's counters).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


class StatusError(ValueError):
    """A status that lacks a key its type requires, or holds a value of the wrong kind."""


def _required(values: Mapping[str, Any], name: str, kind: type):
    if name not in values:
        raise StatusError(f"status has no {name!r} (it has: {', '.join(sorted(values))})")
    value = values[name]
    if kind is bool:  # the codec gives True/False back as bools: anything else is not one
        if not isinstance(value, bool):
            raise StatusError(f"status {name!r} = {value!r} is not a bool")
        return value
    try:
        return kind(value)
    except (TypeError, ValueError):
        raise StatusError(f"status {name!r} = {value!r} is not a {kind.__name__}") from None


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
