"""make bench-env: the speed of the q2p_gym envs -> runs/bench/env.json.

For the core backend (one env), the core backend in an AsyncVectorEnv of 2 copies, and the ros
backend (the lock-step graph): env steps per second, simulated seconds per wall second (the
real-time factor) and reset times, with this process's CPU seconds beside the wall ones and the
machine's load average (a shared machine's wall figures hold the other work too). The actions are
seeded perturbations about the X8's trim, so every backend flies the same kind of episode (the envs'
defaults: the shield on).

This machine's speed drifts by up to 2x within minutes (q2p_bringup.speed_probe), so the core
backend and its AsyncVectorEnv run in alternating rounds (--rounds) of --steps each, after
--warmup rounds each that are recorded but not counted (a process's first steps carry one-off
costs: the MPC's first rescue builds its IPOPT solver), the speed probe before each round: the
figures are each case's best round and the median, and the vector env's scaling is the median
over rounds of its rate against the lone env's rate of the same round.

Exploration (--explore-s, 0 skips it): the actions reinforcement-learning libraries send when
training starts, on the env as it is made (30 s episodes, reset when one ends), with the target
model's shield on (the envs' default) and off: "gentle" (the trim + N(0, 0.2), a residual policy's),
"normal" (N(0, 1) clipped: stable-baselines3's and RLlib's initial Gaussian policy) and "uniform"
(action_space.sample()). Each case flies --explore-s of wall time after --explore-warmup-s, in
--explore-rounds rounds that alternate the cases' order; it reports env steps/s, the real-time
factor, the mean length of the episodes that ended, how they ended, the shield's interventions
(steps it changed the action), the step-max tracking error's p99 and the share of steps whose every
tick is within tracking_tolerance_m, and each shielded case's speed against the shielded gentle one
(median of the rounds' ratios).

    python -m q2p_bench.env [--steps 100] [--rounds 3] [--warmup 1] [--skip-ros]
        [--explore-s 60] [--explore-rounds 3] [--explore-warmup-s 10] [--out runs/bench/env.json]
    python -m q2p_bench.env --count-episodes 100 [--count-actions normal uniform] [--out runs/bench/env-episodes.json]

--count-episodes flies whole episodes instead (the shield on): how episodes end over many of them.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
from pathlib import Path

import gymnasium
import numpy as np
from q2p_bringup.speed_probe import probe_ms

from q2p_gym import actions

ENV_ID = "q2p/X8HeadingAltitude-v0"
TRIM = actions.from_controls([0.0, 0.07, 0.12, 0.0])


def _actions(n: int, copies: int = 1, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(TRIM + rng.uniform(-0.2, 0.2, (n, copies, 4)), -1, 1).astype(np.float32)


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


class _Case:
    """One env (or vector env) built and reset once; `round()` steps it `steps` more times."""

    def __init__(self, backend: str, copies: int, resets: int = 3):
        self.backend, self.copies = backend, copies
        if copies == 1:
            self.env = gymnasium.make(ENV_ID, backend=backend, episode_s=1e6)
        else:
            self.env = gymnasium.vector.AsyncVectorEnv(
                [lambda: gymnasium.make(ENV_ID, backend=backend, episode_s=1e6) for _ in range(copies)])
        t0 = time.perf_counter()
        self.env.reset(seed=0)
        self.first_reset_s = time.perf_counter() - t0
        self.reset_s = []
        for i in range(resets):
            t = time.perf_counter()
            self.env.reset(seed=10 * (i + 1))
            self.reset_s.append(time.perf_counter() - t)
        self.period_s = 0.1 if copies > 1 else self.env.unwrapped.action_period_s
        self.rounds: list[dict] = []
        self.warmup_rounds: list[dict] = []
        self._seed = 0

    def warm_up(self, steps: int) -> None:
        """Steps not counted: each process's one-off costs of its first steps (the MPC's first rescue
        builds its IPOPT solver, ~0.7 s; in the vector env both workers at once)."""
        self.round(steps)
        self.warmup_rounds.append(self.rounds.pop())

    def round(self, steps: int) -> dict:
        self._seed += 1
        seq = _actions(steps, self.copies, seed=self._seed)
        probe = probe_ms()
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for a in seq:
            self.env.step(a[0] if self.copies == 1 else a)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        r = {"steps": steps, "wall_s": wall, "env_steps_per_s": steps * self.copies / wall,
             "realtime_factor": steps * self.copies * self.period_s / wall, "process_cpu_s": cpu,
             "speed_probe_ms": probe, "load_average": _load()}
        if self.copies == 1:  # this process's CPU per lock-step tick (a vector env's is in its workers)
            ticks = steps * round(self.period_s / self.env.unwrapped.backend.tick_s)
            r["process_cpu_ms_per_tick"] = 1e3 * cpu / ticks
        self.rounds.append(r)
        return r

    def summary(self) -> dict:
        rates = [r["env_steps_per_s"] for r in self.rounds]
        best = max(self.rounds, key=lambda r: r["env_steps_per_s"])
        out = {
            "backend": self.backend, "copies": self.copies, "action_period_s": self.period_s,
            "first_reset_s": self.first_reset_s, "reset_s_median": float(np.median(self.reset_s)),
            "env_steps_per_s": best["env_steps_per_s"], "env_steps_per_s_median": float(np.median(rates)),
            "realtime_factor": best["realtime_factor"],
            "realtime_factor_median": float(np.median([r["realtime_factor"] for r in self.rounds])),
            "speed_probe_ms_of_best": best["speed_probe_ms"], "load_average": best["load_average"],
            "rounds": self.rounds, "warmup_rounds": self.warmup_rounds,
        }
        if self.copies == 1:
            out["process_cpu_ms_per_tick_median"] = float(np.median([r["process_cpu_ms_per_tick"] for r in self.rounds]))
        if self.copies > 1:
            out["vector"] = f"AsyncVectorEnv x{self.copies}"
        return out

    def close(self) -> None:
        self.env.close()


EXPLORE_ACTIONS = ("gentle", "normal", "uniform")


class _Exploration:
    """One env flown with one kind of action, the shield on or off; episodes reset as they end."""

    def __init__(self, actions_kind: str, shield: bool, seed: int = 0):
        self.kind, self.shield = actions_kind, shield
        self.env = gymnasium.make(ENV_ID, overrides={"target_model": {"shield": shield}})
        self.env.action_space.seed(seed)
        self.rng = np.random.default_rng(seed)
        self.tolerance_m = self.env.unwrapped.tracking_tolerance_m
        self.period_s = self.env.unwrapped.action_period_s
        self._episode = 0
        self.env.reset(seed=seed)
        self.ticks_per_step = round(self.period_s / self.env.unwrapped.backend.tick_s)
        self._fresh()

    def _fresh(self) -> None:
        self.steps = 0
        self.wall_s = 0.0
        self.endings: Counter = Counter()
        self.episode_s: list[float] = []
        self.interventions = 0
        self.errors_m: list[float] = []
        self.rounds: list[dict] = []
        self.cpu_s: Counter = Counter()  # the loop's thread CPU per phase (mimicry_loop.PHASES)
        self._seen = dict(self._loop_timing())

    def _loop_timing(self) -> dict:
        return self.env.unwrapped.backend.loop.timing_s

    def _harvest(self) -> None:
        """The loop's CPU per phase since the last harvest (its counters restart at each reset)."""
        timing = self._loop_timing()
        for phase, total in timing.items():
            self.cpu_s[phase] += total - self._seen.get(phase, 0.0)
        self._seen = dict(timing)

    def _action(self) -> np.ndarray:
        if self.kind == "uniform":
            return self.env.action_space.sample()
        if self.kind == "normal":
            return np.clip(self.rng.normal(0.0, 1.0, 4), -1, 1).astype(np.float32)
        return np.clip(TRIM + self.rng.normal(0.0, 0.2, 4), -1, 1).astype(np.float32)

    def fly(self, wall_s: float, episodes: int | None = None) -> dict:
        """Steps for wall_s of wall time, or (episodes given) until that many more episodes ended."""
        steps, probe = 0, probe_ms()
        t0 = time.perf_counter()
        ended0 = len(self.episode_s)
        while (len(self.episode_s) - ended0 < episodes) if episodes is not None else (time.perf_counter() - t0 < wall_s):
            _obs, _r, terminated, truncated, info = self.env.step(self._action())
            steps += 1
            self.interventions += bool(info["shield_active"])
            self.errors_m.append(info["tracking_error_m"])
            if terminated or truncated:
                self.endings[info["truncated_by"] or "terminated"] += 1
                self.episode_s.append(info["t_s"])
                self._episode += 1
                self._harvest()
                self.env.reset(seed=1000 + self._episode)
                self._seen = dict(self._loop_timing())
        wall = time.perf_counter() - t0
        self._harvest()
        self.steps += steps
        self.wall_s += wall
        r = {"steps": steps, "wall_s": wall, "env_steps_per_s": steps / wall,
             "realtime_factor": steps * self.period_s / wall, "speed_probe_ms": probe, "load_average": _load()}
        self.rounds.append(r)
        return r

    def summary(self) -> dict:
        errors = np.array(self.errors_m)
        return {
            "actions": self.kind, "shield": self.shield, "steps": self.steps, "wall_s": self.wall_s,
            "env_steps_per_s": self.steps / self.wall_s, "realtime_factor": self.steps * self.period_s / self.wall_s,
            "episodes_ended": int(sum(self.endings.values())), "endings": dict(self.endings),
            "mean_episode_s": float(np.mean(self.episode_s)) if self.episode_s else None,
            "shield_interventions": self.interventions,
            "shield_intervention_fraction": self.interventions / self.steps if self.steps else 0.0,
            "tracking_error_p99_m": float(np.percentile(errors, 99)) if errors.size else None,
            "steps_within_tolerance_fraction": float(np.mean(errors <= self.tolerance_m)) if errors.size else None,
            "tracking_tolerance_m": self.tolerance_m,
            # Thread CPU per lock-step tick of the loop's phases: "predictor" is the target's
            # reference, the shield's judgement and its extra predictions included.
            "cpu_ms_per_tick": {k: 1e3 * v / (self.steps * self.ticks_per_step) for k, v in self.cpu_s.items()},
            "rounds": self.rounds,
        }

    def close(self) -> None:
        self.env.close()


def explore(total_s: float, rounds: int, warmup_s: float) -> dict:
    cases = [_Exploration(kind, shield) for shield in (True, False) for kind in EXPLORE_ACTIONS]
    try:
        for case in cases:
            case.fly(warmup_s)
            case._fresh()  # the warm-up not counted
        ratios: dict[str, list[float]] = {}
        for i in range(rounds):
            order = cases if i % 2 == 0 else cases[::-1]
            rates = {(c.kind, c.shield): c.fly(total_s / rounds)["env_steps_per_s"] for c in order}
            for kind in EXPLORE_ACTIONS:
                ratios.setdefault(kind, []).append(rates[("gentle", True)] / rates[(kind, True)])
        out = [c.summary() for c in cases]
        for r in out:
            if r["shield"]:
                r["slowdown_vs_gentle"] = float(np.median(ratios[r["actions"]]))
                r["slowdown_vs_gentle_rounds"] = ratios[r["actions"]]
        return {"wall_s_per_case": total_s, "rounds": rounds, "warmup_s": warmup_s, "cases": out}
    finally:
        for c in cases:
            c.close()


def count_episodes(kinds, episodes: int) -> dict:
    """Whole episodes of each kind of action with the shield on: how they end, over many."""
    out = {"episodes_per_case": episodes, "cases": []}
    for kind in kinds:
        case = _Exploration(kind, True, seed=7)
        try:
            case.fly(0.0, episodes=episodes)
            out["cases"].append(case.summary())
        finally:
            case.close()
    return out


def print_exploration(ex: dict) -> None:
    print(f"exploration ({ex['wall_s_per_case']:g} s of wall time per case, {ex['rounds']} rounds):")
    for r in ex["cases"]:
        mean = "-" if r["mean_episode_s"] is None else f"{r['mean_episode_s']:.1f} s"
        slow = f", {r['slowdown_vs_gentle']:.2f}x slower than gentle" if "slowdown_vs_gentle" in r else ""
        print(f"  {r['actions']:8s} shield {'on ' if r['shield'] else 'off'} {r['env_steps_per_s']:6.1f} env steps/s, "
              f"{r['realtime_factor']:5.2f}x real time{slow}; mean episode {mean}, endings {r['endings']}, "
              f"interventions {r['shield_interventions']} of {r['steps']} steps, tracking p99 "
              f"{r['tracking_error_p99_m']:.3f} m, {100 * r['steps_within_tolerance_fraction']:.1f} % of steps within "
              f"{r['tracking_tolerance_m']:g} m; CPU per tick: predictor (with the shield) "
              f"{r['cpu_ms_per_tick'].get('predictor', 0.0):.2f} ms, mpc {r['cpu_ms_per_tick'].get('mpc', 0.0):.2f} ms")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=1, help="rounds per case before the counted ones")
    parser.add_argument("--skip-ros", action="store_true")
    parser.add_argument("--explore-s", type=float, default=60.0, help="wall time per exploration case (0: none)")
    parser.add_argument("--explore-rounds", type=int, default=3)
    parser.add_argument("--explore-warmup-s", type=float, default=10.0)
    parser.add_argument("--count-episodes", type=int, default=0, metavar="N",
                        help="instead of the speed cases: N whole episodes of each --count-actions with the shield on")
    parser.add_argument("--count-actions", nargs="+", choices=EXPLORE_ACTIONS, default=["normal", "uniform"])
    parser.add_argument("--out", type=Path, default=None, help="default runs/bench/env.json (--count-episodes: "
                        "runs/bench/env-episodes.json)")
    args = parser.parse_args(argv)
    if args.count_episodes > 0:
        out_path = args.out or Path("runs/bench/env-episodes.json")
        counted = {"env_id": ENV_ID, "speed_probe_ms_start": probe_ms(),
                   **count_episodes(args.count_actions, args.count_episodes), "speed_probe_ms_end": probe_ms()}
        out_path.parent.mkdir(parents=True, exist_ok=True)
        out_path.write_text(json.dumps(counted, indent=2) + "\n")
        for r in counted["cases"]:
            print(f"{r['actions']:8s} shield on: {r['episodes_ended']} episodes, mean {r['mean_episode_s']:.1f} s, endings "
                  f"{r['endings']}, tracking p99 {r['tracking_error_p99_m']:.3f} m, "
                  f"{100 * r['steps_within_tolerance_fraction']:.2f} % of steps within {r['tracking_tolerance_m']:g} m")
        print(f"written {out_path}")
        return 0
    args.out = args.out or Path("runs/bench/env.json")
    out = {"env_id": ENV_ID, "cpus": os.cpu_count(), "load_average_start": _load(),
           "speed_probe_ms_start": probe_ms(), "results": []}
    single, vector = _Case("core", 1), _Case("core", 2)
    try:
        for _ in range(args.warmup):
            single.warm_up(args.steps)
            vector.warm_up(args.steps)
        scaling = []
        for i in range(args.rounds):
            # Alternating which goes first: a machine that speeds up or slows down during a round
            # then favours neither.
            if i % 2 == 0:
                lone = single.round(args.steps)["env_steps_per_s"]
                both = vector.round(args.steps)["env_steps_per_s"]
            else:
                both = vector.round(args.steps)["env_steps_per_s"]
                lone = single.round(args.steps)["env_steps_per_s"]
            scaling.append(both / lone)
        vec = vector.summary()
        vec["scaling_vs_one"] = float(np.median(scaling))
        vec["scaling_vs_one_rounds"] = scaling
        out["results"] += [single.summary(), vec]
    finally:
        single.close()
        vector.close()
    if not args.skip_ros:
        ros = _Case("ros", 1)  # resets in place: the graph kept
        try:
            for _ in range(args.warmup):
                ros.warm_up(args.steps)
            ros.round(args.steps)
            out["results"].append(ros.summary())
        finally:
            ros.close()
    if args.explore_s > 0:
        out["exploration"] = explore(args.explore_s, args.explore_rounds, args.explore_warmup_s)
    out["load_average_end"] = _load()
    out["speed_probe_ms_end"] = probe_ms()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    for r in out["results"]:
        name = r["backend"] + (f" ({r['vector']})" if "vector" in r else "")
        print(f"{name:28s} {r['env_steps_per_s']:7.1f} env steps/s, {r['realtime_factor']:6.2f}x real time "
              f"(best of {len(r['rounds'])}; median {r['realtime_factor_median']:.2f}x), reset "
              f"{1e3 * r['reset_s_median']:6.1f} ms (first {r['first_reset_s']:.1f} s), probe "
              f"{r['speed_probe_ms_of_best']:.0f} ms, load {r['load_average']}")
        if r["copies"] == 1:
            print(f"{'':28s} this process's CPU per tick: {r['process_cpu_ms_per_tick_median']:.2f} ms (median of rounds)")
        if "scaling_vs_one" in r:
            print(f"{'':28s} scaling vs one env: {r['scaling_vs_one']:.2f}x (median of rounds "
                  f"{', '.join(f'{s:.2f}' for s in r['scaling_vs_one_rounds'])})")
    if "exploration" in out:
        print_exploration(out["exploration"])
    print(f"on {out['cpus']} CPUs, speed probe {out['speed_probe_ms_start']:.0f} -> {out['speed_probe_ms_end']:.0f} ms "
          f"(lower is faster); written {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
