"""make bench-env: the speed of the q2p_gym envs -> runs/bench/env.json.

For the core backend (one env), the core backend in an AsyncVectorEnv of 2 copies, and the ros
backend (the lock-step graph): env steps per second, simulated seconds per wall second (the
real-time factor) and reset times, with this process's CPU seconds beside the wall ones and the
machine's load average (a shared machine's wall figures hold the other work too). The actions are
seeded perturbations about the X8's trim, so every backend flies the same kind of episode.

    python scripts/bench_env.py [--steps 100] [--skip-ros] [--out runs/bench/env.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import gymnasium
import numpy as np

from q2p_gym import actions

ENV_ID = "q2p/X8HeadingAltitude-v0"
TRIM = actions.from_controls([0.0, 0.07, 0.12, 0.0])


def _actions(n: int, copies: int = 1, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(TRIM + rng.uniform(-0.2, 0.2, (n, copies, 4)), -1, 1).astype(np.float32)


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def bench_single(backend: str, steps: int, resets: int = 3) -> dict:
    env = gymnasium.make(ENV_ID, backend=backend, episode_s=1e6)
    try:
        t0 = time.perf_counter()
        env.reset(seed=0)
        first_reset_s = time.perf_counter() - t0
        reset_s = []
        for i in range(resets):
            t = time.perf_counter()
            env.reset(seed=i + 1)
            reset_s.append(time.perf_counter() - t)
        seq = _actions(steps)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for a in seq:
            env.step(a[0])
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        period = env.unwrapped.action_period_s
        return {
            "backend": backend, "steps": steps, "action_period_s": period,
            "first_reset_s": first_reset_s, "reset_s_median": float(np.median(reset_s)),
            "wall_s": wall, "steps_per_s": steps / wall, "realtime_factor": steps * period / wall,
            "process_cpu_s": cpu, "cpu_realtime_factor": steps * period / cpu if cpu > 0 else None,
            "load_average": _load(),
        }
    finally:
        env.close()


def bench_vector(steps: int, copies: int = 2) -> dict:
    envs = gymnasium.vector.AsyncVectorEnv(
        [lambda: gymnasium.make(ENV_ID, episode_s=1e6) for _ in range(copies)])
    try:
        t0 = time.perf_counter()
        envs.reset(seed=0)
        first_reset_s = time.perf_counter() - t0
        t = time.perf_counter()
        envs.reset(seed=10)
        reset_s = time.perf_counter() - t
        seq = _actions(steps, copies)
        wall0 = time.perf_counter()
        for a in seq:
            envs.step(a)
        wall = time.perf_counter() - wall0
        return {
            "backend": "core", "vector": f"AsyncVectorEnv x{copies}", "steps": steps, "copies": copies,
            "first_reset_s": first_reset_s, "reset_s": reset_s, "wall_s": wall,
            "env_steps_per_s": steps * copies / wall, "realtime_factor": steps * copies * 0.1 / wall,
            "load_average": _load(),
        }
    finally:
        envs.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--skip-ros", action="store_true")
    parser.add_argument("--out", type=Path, default=Path("runs/bench/env.json"))
    args = parser.parse_args(argv)
    out = {"env_id": ENV_ID, "cpus": os.cpu_count(), "load_average_start": _load(), "results": []}
    core = bench_single("core", args.steps)
    out["results"].append(core)
    vec = bench_vector(args.steps)
    vec["scaling_vs_one"] = vec["env_steps_per_s"] / core["steps_per_s"]
    out["results"].append(vec)
    if not args.skip_ros:
        out["results"].append(bench_single("ros", args.steps, resets=3))  # in place: the graph kept
    out["load_average_end"] = _load()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    for r in out["results"]:
        name = r["backend"] + (f" ({r['vector']})" if "vector" in r else "")
        rate = r.get("steps_per_s", r.get("env_steps_per_s"))
        reset = r.get("reset_s_median", r.get("reset_s"))
        print(f"{name:28s} {rate:7.1f} env steps/s, {r['realtime_factor']:6.2f}x real time, "
              f"reset {1e3 * reset:8.1f} ms (first {r['first_reset_s']:.1f} s), load {r['load_average']}")
    print(f"on {out['cpus']} CPUs; written {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
