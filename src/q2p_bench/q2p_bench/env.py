"""make bench-env: the speed of the q2p_gym envs -> runs/bench/env.json.

For the core backend (one env), the core backend in an AsyncVectorEnv of 2 copies, the one-process
vector env (q2p_gym.vector, --vector-n copies in this process: one core) and the ros backend (the
lock-step graph): env steps per second, simulated seconds per wall second (the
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

The anchor, measured in the same rounds: PyFlyt's fixed-wing env (pyflyt_anchor.py, uniform random
actions) in a venv of its own (requirements-pyflyt.txt at the repository's root; --pyflyt-venv,
created here when missing; the anchor skipped, saying so, when the registry cannot be reached). Its
real-time factor is simulated seconds (its agent step period x steps) per wall second; every env
figure gets its ratio to the anchor's (`ratio_to_anchor`: best over best; for the rounds' cases also
`ratio_to_anchor_median`, the median of the same round's ratios), a machine-independent speed.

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

    python -m q2p_bench.env [--steps 100] [--rounds 3] [--warmup 1] [--skip-ros] [--vector-n 8]
        [--anchor-steps 3000] [--skip-anchor] [--pyflyt-venv DIR]
        [--explore-s 60] [--explore-rounds 3] [--explore-warmup-s 10] [--out runs/bench/env.json]
    python -m q2p_bench.env --count-episodes 100 [--count-actions normal uniform] [--out runs/bench/env-episodes.json]

--count-episodes flies whole episodes instead (the shield on): how episodes end over many of them.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import gymnasium
import numpy as np
from q2p_bringup.speed_probe import probe_ms

from q2p_gym import actions

ENV_ID = "q2p/X8HeadingAltitude-v0"
REPO = Path(__file__).resolve().parents[3]
PYFLYT_REQUIREMENTS = REPO / "requirements-pyflyt.txt"
# Beside the work tree, not in it: one anchor venv for every checkout of the repository.
PYFLYT_VENV = REPO / ".venv-pyflyt"  # ignored, beside the project's .venv
ANCHOR_SCRIPT = Path(__file__).resolve().with_name("pyflyt_anchor.py")
TRIM = actions.from_controls([0.0, 0.07, 0.12, 0.0])


def _actions(n: int, copies: int = 1, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(TRIM + rng.uniform(-0.2, 0.2, (n, copies, 4)), -1, 1).astype(np.float32)


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


class _Case:
    """One env (or vector env) built and reset once; `round()` steps it `steps` more times."""

    def __init__(self, backend: str, copies: int, resets: int = 3, one_process: bool = False):
        self.backend, self.copies, self.one_process = backend, copies, one_process
        if one_process:  # q2p_gym.vector: the copies stepped in this process
            self.env = gymnasium.make_vec(ENV_ID, num_envs=copies, vectorization_mode="vector_entry_point",
                                          backend=backend, episode_s=1e6)
        elif copies == 1:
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
        self._lone = self.env.unwrapped.envs[0] if one_process else (self.env.unwrapped if copies == 1 else None)
        self.period_s = 0.1 if self._lone is None else self._lone.action_period_s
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
            self.env.step(a[0] if self.copies == 1 and not self.one_process else a)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        r = {"steps": steps, "wall_s": wall, "env_steps_per_s": steps * self.copies / wall,
             "realtime_factor": steps * self.copies * self.period_s / wall, "process_cpu_s": cpu,
             "speed_probe_ms": probe, "load_average": _load()}
        if self._lone is not None:  # this process's CPU per lock-step tick (an AsyncVectorEnv's is in its workers)
            ticks = steps * self.copies * round(self.period_s / self._lone.backend.tick_s)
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
        if self._lone is not None:
            out["process_cpu_ms_per_tick_median"] = float(np.median([r["process_cpu_ms_per_tick"] for r in self.rounds]))
        if self.one_process:
            out["vector"] = f"one process x{self.copies}"
        elif self.copies > 1:
            out["vector"] = f"AsyncVectorEnv x{self.copies}"
        return out

    def close(self) -> None:
        self.env.close()


def pinned_pyflyt() -> str:
    for line in PYFLYT_REQUIREMENTS.read_text().splitlines():
        if line.lower().startswith("pyflyt=="):
            return line.split("==", 1)[1].strip()
    raise ValueError(f"{PYFLYT_REQUIREMENTS}: no PyFlyt==<version> line")


def ensure_pyflyt_venv(venv: Path) -> Path | None:
    """The anchor's interpreter: venv's python with the pinned PyFlyt, created or brought to the
    pins when it is not; None (saying why) when it cannot be installed (no registry)."""
    python = venv / "bin" / "python"
    pinned = pinned_pyflyt()
    probe = [str(python), "-c", "from importlib.metadata import version; print(version('PyFlyt'))"]
    if python.exists():
        found = subprocess.run(probe, capture_output=True, text=True)
        if found.returncode == 0 and found.stdout.strip() == pinned:
            return python
    print(f"anchor: installing PyFlyt {pinned} into {venv} ({PYFLYT_REQUIREMENTS.name}; minutes the first time)")
    try:
        if not python.exists():
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", "-r", str(PYFLYT_REQUIREMENTS)], check=True,
                       timeout=1800)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired, OSError) as exc:
        print(f"anchor: SKIPPED, PyFlyt could not be installed into {venv} (is the package registry reachable?): {exc}")
        return None
    return python


def anchor_round(python: Path, steps: int, seed: int) -> dict:
    """One round of the anchor in its own process, one core's worth (no BLAS threads)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "NUMBA_NUM_THREADS": "1"}
    probe = probe_ms()
    done = subprocess.run([str(python), str(ANCHOR_SCRIPT), "--steps", str(steps), "--seed", str(seed)],
                          capture_output=True, text=True, env=env, check=True)
    # pybullet's C code writes to the same stdout: the JSON is the line's {...}.
    rows = [json.loads(line[line.index("{"):]) for line in done.stdout.splitlines() if '{"env_id"' in line]
    if len(rows) != 1:
        raise RuntimeError(f"{ANCHOR_SCRIPT.name} printed {len(rows)} results: {done.stdout[-500:]} {done.stderr[-500:]}")
    return {**rows[0], "speed_probe_ms": probe, "load_average": _load()}


def anchor_summary(rounds: list[dict]) -> dict:
    best = max(rounds, key=lambda r: r["realtime_factor"])
    return {
        "env_id": best["env_id"], "pyflyt_version": best["pyflyt_version"], "actions": best["actions"],
        "agent_step_period_s": best["agent_step_period_s"], "env_steps_per_s": best["env_steps_per_s"],
        "realtime_factor": best["realtime_factor"],
        "realtime_factor_median": float(np.median([r["realtime_factor"] for r in rounds])),
        "speed_probe_ms_of_best": best["speed_probe_ms"], "rounds": rounds,
    }


def add_ratios(record: dict, anchor: dict | None, round_anchor_rf: list[float] | None = None) -> None:
    """ratio_to_anchor beside the absolute real-time factor (None without an anchor)."""
    record["ratio_to_anchor"] = None if anchor is None else record["realtime_factor"] / anchor["realtime_factor"]
    if round_anchor_rf is not None and anchor is not None:
        ratios = [r["realtime_factor"] / a for r, a in zip(record["rounds"], round_anchor_rf, strict=True)]
        record["ratio_to_anchor_median"] = float(np.median(ratios))
        record["ratio_to_anchor_rounds"] = ratios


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
        if r.get("ratio_to_anchor") is not None:
            slow += f", {r['ratio_to_anchor']:.3f}x the anchor"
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
    parser.add_argument("--vector-n", type=int, default=8, help="copies of the one-process vector env")
    parser.add_argument("--anchor-steps", type=int, default=3000, help="PyFlyt env steps per round of the anchor")
    parser.add_argument("--skip-anchor", action="store_true")
    parser.add_argument("--pyflyt-venv", type=Path, default=PYFLYT_VENV, help="the anchor's venv (created when missing)")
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
    anchor_python = None if args.skip_anchor else ensure_pyflyt_venv(args.pyflyt_venv)
    if args.skip_anchor:
        print("anchor: skipped (--skip-anchor): no ratio_to_anchor")
    anchor_rounds: list[dict] = []
    single, vector, one_process = _Case("core", 1), _Case("core", 2), _Case("core", args.vector_n, one_process=True)
    cases = [single, vector, one_process]
    try:
        for _ in range(args.warmup):
            for case in cases:
                case.warm_up(args.steps)
        scaling = []
        for i in range(args.rounds):
            # Alternating the order: a machine that speeds up or slows down during a round then
            # favours no case; the anchor in the same rounds so its ratios share the machine's pace.
            rates = {}
            for case in (cases if i % 2 == 0 else cases[::-1]):
                rates[id(case)] = case.round(args.steps)["env_steps_per_s"]
            if anchor_python is not None:
                anchor_rounds.append(anchor_round(anchor_python, args.anchor_steps, seed=i))
            scaling.append(rates[id(vector)] / rates[id(single)])
        vec = vector.summary()
        vec["scaling_vs_one"] = float(np.median(scaling))
        vec["scaling_vs_one_rounds"] = scaling
        out["results"] += [single.summary(), vec, one_process.summary()]
    finally:
        for case in cases:
            case.close()
    out["anchor"] = anchor_summary(anchor_rounds) if anchor_rounds else None
    for r in out["results"]:
        add_ratios(r, out["anchor"], [a["realtime_factor"] for a in anchor_rounds] if anchor_rounds else None)
    if not args.skip_ros:
        ros = _Case("ros", 1)  # resets in place: the graph kept
        try:
            for _ in range(args.warmup):
                ros.warm_up(args.steps)
            ros.round(args.steps)
            out["results"].append(ros.summary())
            add_ratios(out["results"][-1], out["anchor"])
        finally:
            ros.close()
    if args.explore_s > 0:
        out["exploration"] = explore(args.explore_s, args.explore_rounds, args.explore_warmup_s)
        for r in out["exploration"]["cases"]:
            add_ratios(r, out["anchor"])
    out["load_average_end"] = _load()
    out["speed_probe_ms_end"] = probe_ms()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    anchor = out["anchor"]
    if anchor is not None:
        print(f"{'anchor ' + anchor['env_id']:28s} {anchor['env_steps_per_s']:7.1f} env steps/s, "
              f"{anchor['realtime_factor']:6.2f}x real time (best of {len(anchor['rounds'])}; median "
              f"{anchor['realtime_factor_median']:.2f}x; PyFlyt {anchor['pyflyt_version']}, {anchor['actions']}, "
              f"step {anchor['agent_step_period_s']:.4f} s)")
    for r in out["results"]:
        name = r["backend"] + (f" ({r['vector']})" if "vector" in r else "")
        ratio = "" if r["ratio_to_anchor"] is None else (
            f" = {r['ratio_to_anchor']:.3f}x the anchor" + (f" (median of rounds {r['ratio_to_anchor_median']:.3f}x)"
                                                           if "ratio_to_anchor_median" in r else ""))
        print(f"{name:28s} {r['env_steps_per_s']:7.1f} env steps/s, {r['realtime_factor']:6.2f}x real time{ratio} "
              f"(best of {len(r['rounds'])}; median {r['realtime_factor_median']:.2f}x), reset "
              f"{1e3 * r['reset_s_median']:6.1f} ms (first {r['first_reset_s']:.1f} s), probe "
              f"{r['speed_probe_ms_of_best']:.0f} ms, load {r['load_average']}")
        if "process_cpu_ms_per_tick_median" in r:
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
