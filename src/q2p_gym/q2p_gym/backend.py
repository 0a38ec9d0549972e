"""What a backend returns, and the one that runs the loop in-process ("core": no ROS).

A backend flies the X8 command windows of one env step through the mimicry loop and reports, per
lock-step tick k of the step, what crossed the loop's topics (TickRecord), and at the end the X8's
odometry at the next tick (what the policy sees when it chooses the next action). Both backends
fill these from the same values: the core from q2p_bringup.mimicry_loop (bit-identical to the
lock-step graph, tests/test_mimicry_loop.py), the ros backend from the graph's topics.

Per-episode parameters (EpisodeParams) are the nodes' own: the X8's spawn (target_model
initial_position_enu_m, initial_heading_deg, initial_airspeed_mps) and the wind on the quad
(quad_sim wind_enu_mps). The platform engages from the target as in the sim profile.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from q2p_msgs_py.params import ParameterError, check_value
from q2p_msgs_py.status import SolveStatus
from q2p_target_model.config import TargetConfig

from q2p_msgs_py import frames, wire

from . import actions

BASE_SCENARIO = "pitch_disturbance"  # only its duration and player parameters: the env is the policy


@dataclass(frozen=True)
class EpisodeParams:
    position_enu_m: tuple[float, float, float]
    heading_deg: float
    airspeed_mps: float
    wind_enu_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        # The target model's declared ranges, checked before anything flies (whether the X8 trims at
        # that airspeed is the aircraft's to say, at reset).
        for name, param in (("airspeed_mps", "initial_airspeed_mps"), ("heading_deg", "initial_heading_deg")):
            try:
                check_value(TargetConfig.param(param), getattr(self, name))
            except ParameterError as exc:
                raise ValueError(f"{name}: {exc}") from None
        for name in ("position_enu_m", "wind_enu_mps"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{name} = {getattr(self, name)!r}: 3 finite values")

    def overrides(self) -> dict[str, dict]:
        """The nodes' parameters of this episode (the player's airspeed as the target's: config.RULES)."""
        return {
            "target_model": {"initial_position_enu_m": [float(c) for c in self.position_enu_m],
                             "initial_heading_deg": float(self.heading_deg),
                             "initial_airspeed_mps": float(self.airspeed_mps)},
            "scenario_player": {"initial_airspeed_mps": float(self.airspeed_mps)},
            "quad_sim": {"wind_enu_mps": [float(c) for c in self.wind_enu_mps]},
        }


@dataclass(frozen=True)
class TickRecord:
    """One tick t_k as the loop's receivers read it."""

    t_ns: int
    platform_ned: np.ndarray  # the platform's odometry at t_k
    target_ned: np.ndarray  # the X8's odometry at t_k (its last step at or before t_k)
    # The MPC's solve at t_k (its status); None where none was read (real time: before the first).
    solve: SolveStatus | None
    # The command the X8 flies from t_k, (m, 4) values at the policy command's offsets: the target
    # model's /q2p/target/applied_command (the shield's change of the policy's); None without a shield.
    applied_values: np.ndarray | None = None

    # Without a solve: nothing saturated, no success, no margin.
    @property
    def saturated_fraction(self) -> float:
        return self.solve.saturated_fraction if self.solve is not None else math.nan

    @property
    def success(self) -> bool:
        return self.solve is not None and self.solve.success

    @property
    def solver_status(self) -> str:
        return self.solve.solver_status if self.solve is not None else ""

    @property
    def fallback(self) -> str:
        return self.solve.fallback if self.solve is not None else ""

    @property
    def mimicry_margin(self) -> float:
        return self.solve.mimicry_margin if self.solve is not None else math.nan

    @property
    def tracking_error_m(self) -> float:
        return float(np.linalg.norm(self.platform_ned[frames.POS] - self.target_ned[frames.POS]))


@dataclass(frozen=True)
class StepResult:
    ticks: tuple[TickRecord, ...]
    t_ns: int  # the next tick: where the step ended
    target_ned: np.ndarray  # the X8's odometry at t_ns


def merge(base: Mapping[str, Mapping] | None, extra: Mapping[str, Mapping]) -> dict[str, dict]:
    out = {n: dict(v) for n, v in (base or {}).items()}
    for node, values in extra.items():
        out.setdefault(node, {}).update(values)
    return out


class _NoPolicy:
    """The loop's scenario slot: the env passes every command itself."""

    needs_state = False

    def window(self, t_s, horizon_s, x_ned=None):
        raise RuntimeError("q2p_gym: the env passes the policy command of every tick")


class CoreBackend:
    """The mimicry loop in this process: the nodes' cores in the lock-step order, no ROS."""

    name = "core"

    def __init__(self, profile: str = "sim", overrides: Mapping[str, Mapping] | None = None):
        from q2p_bringup import mimicry_loop as ml

        self._ml = ml
        self.profile = profile
        self.overrides = merge(overrides, {})
        self.loop = None

    def __deepcopy__(self, memo):
        """A copy is the same configuration, unbuilt (gymnasium.make deep-copies an env spec's
        kwargs: an env given a built backend then gets one of its own, built at its first reset)."""
        return CoreBackend(self.profile, self.overrides)

    def _params(self, episode: EpisodeParams) -> dict[str, dict]:
        return self._ml.node_params(self.profile, BASE_SCENARIO, merge(self.overrides, episode.overrides()))

    @property
    def tick_s(self) -> float:
        return self.loop.tick_ns / wire.NS_PER_S

    @property
    def horizon_s(self) -> float:
        return float(self.loop.params["target_model"]["horizon_s"])

    def reset(self, episode: EpisodeParams) -> StepResult:
        if self.loop is None:
            # The launcher's merge and rule checks, once (the MPC is built once too).
            self.loop = self._ml.MimicryLoop(self._params(episode), policy=_NoPolicy())
        else:
            # Only the episode's own parameters change, and no rule derives anything from them
            # but the player's airspeed, which they carry: the loop's reset rebuilds every core
            # from them (the MPC keeps its compiled functions) without planning a run again.
            for node, values in episode.overrides().items():
                self.loop.params[node].update(values)
            self.loop.reset()
        return StepResult((), self.loop.t_ns, self.loop.target_state)

    def _advance_target(self) -> np.ndarray:
        """The X8's odometry at the next tick (the target steps to it as the tick's first act would:
        that tick then has no step left to take, and flies the same)."""
        loop = self.loop
        steps = loop.target.advance(loop.t_ns)
        if steps:
            loop.target_state = wire.states_on_wire(steps[-1][1])
        return loop.target_state

    def step(self, controls: np.ndarray, offsets_s: np.ndarray, n_ticks: int) -> StepResult:
        loop, records = self.loop, []
        for j in range(n_ticks):
            command = actions.window_at(controls, offsets_s, j * self.tick_s, self.horizon_s)
            tick = loop.tick(command)
            records.append(TickRecord(
                t_ns=tick.t_ns, platform_ned=tick.platform_ned, target_ned=loop.target_state, solve=tick.solve,
                applied_values=tick.applied_values,
            ))
        return StepResult(tuple(records), loop.t_ns, self._advance_target())

    def close(self) -> None:
        self.loop = None
