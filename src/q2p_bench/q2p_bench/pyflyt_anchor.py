"""The speed anchor of `make bench-env`: PyFlyt's fixed-wing env under uniform random actions.

Run by the PyFlyt venv's interpreter (requirements-pyflyt.txt; never the project's venv, whose
numpy PyFlyt does not take), so it imports nothing of q2p. Prints one JSON object per round:

    PYFLYT_VENV/bin/python pyflyt_anchor.py [--steps 3000] [--rounds 1] [--warmup-steps 300] [--seed 0]

Real-time factor = simulated seconds (the agent's step period x steps) per wall second; episodes
reset as they end (random actions crash early: the resets are counted in the wall time, as in the
q2p envs' exploration figures).
"""

from __future__ import annotations

import argparse
import json
import time
from importlib.metadata import version

ENV_ID = "PyFlyt/Fixedwing-Waypoints-v3"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000, help="env steps per round")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--warmup-steps", type=int, default=300, help="steps before the first round, not counted")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    import gymnasium
    import PyFlyt.gym_envs  # noqa: F401  (registers the PyFlyt/ ids)

    env = gymnasium.make(ENV_ID)
    base = env.unwrapped
    # The agent's step: env_step_ratio steps of the aviary, each its step_period (PyFlyt's own names).
    env.reset(seed=args.seed)
    period_s = float(base.env_step_ratio * base.env.step_period)
    env.action_space.seed(args.seed)
    episode = 0

    def fly(steps: int) -> tuple[float, float, int]:
        nonlocal episode
        ended = 0
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            _obs, _reward, terminated, truncated, _info = env.step(env.action_space.sample())
            if terminated or truncated:
                ended += 1
                episode += 1
                env.reset(seed=args.seed + episode)
        return time.perf_counter() - wall0, time.process_time() - cpu0, ended

    fly(args.warmup_steps)
    for _ in range(args.rounds):
        wall_s, cpu_s, ended = fly(args.steps)
        print(json.dumps({
            "env_id": ENV_ID, "pyflyt_version": version("PyFlyt"), "actions": "uniform (action_space.sample())",
            "agent_step_period_s": period_s, "steps": args.steps, "episodes_ended": ended, "wall_s": wall_s,
            "process_cpu_s": cpu_s, "env_steps_per_s": args.steps / wall_s,
            "realtime_factor": args.steps * period_s / wall_s,
        }), flush=True)
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
