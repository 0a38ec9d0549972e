"""make rllib: RLlib (Ray) PPO over the q2p env, the way training leaves one machine -> runs/rllib/.

    .venv/bin/python scripts/rllib_example.py [--runners 1 2] [--iterations 3] [--backend core]
        [--batch 1000] [--out runs/rllib/throughput.json]

For each count of env runners: a fresh local Ray (this machine's cores), PPOConfig with that many
EnvRunner actors, each holding one q2p/X8HeadingAltitude-v0 (gymnasium.make in the actor: the id
is registered by importing q2p_gym there), `--iterations` training iterations of `--batch` env
steps. It prints and writes the sample throughput: env steps sampled per wall second of the
iterations after the first (the first carries the actors' MPC builds), and the learner's share.

The config is the example: on a cluster, `ray.init(address="auto")` instead of the local start,
and num_env_runners up to the cluster's CPUs. The core backend has no ROS: nothing else changes.
The ros backend's runners (--backend ros) each start their own lock-step graph in a ROS_DOMAIN_ID
of their own (q2p_runtime.ros_env.DomainLease, per host), and DDS discovery stays on the host
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST): a runner's graph is never seen by another host's, and
the only traffic between hosts is Ray's (sampled batches, weights).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

ENV_NAME = "q2p_heading_altitude"


def env_creator(env_config: dict):
    import gymnasium

    import q2p_gym  # noqa: F401  (registers the ids in this actor's process)

    return gymnasium.make("q2p/X8HeadingAltitude-v0", **dict(env_config))


def ppo_config(runners: int, batch: int, backend: str, seed: int = 0):
    from ray.rllib.algorithms.ppo import PPOConfig

    return (
        PPOConfig()
        # The env as make train flies it: 20 s episodes, the MPC's IPOPT rescue capped for training.
        .environment(ENV_NAME, env_config={"backend": backend, "episode_s": 20.0,
                                           "overrides": {"mpc": {"ipopt_max_iter": 30}}})
        # The batch split over the runners ("auto"), and a sample timeout
        # that covers a runner's first reset (its MPC built) on a loaded machine.
        .env_runners(num_env_runners=runners, num_envs_per_env_runner=1, rollout_fragment_length="auto",
                     num_cpus_per_env_runner=1, sample_timeout_s=600.0)
        .learners(num_learners=0)  # the learner in the driver (CPU torch)
        .training(train_batch_size_per_learner=batch, minibatch_size=min(128, batch), num_epochs=5, lr=3e-4,
                  gamma=0.98)
        .debugging(seed=seed)
    )


def measure(runners: int, iterations: int, batch: int, backend: str) -> dict:
    import ray
    from ray.tune.registry import register_env

    ray.init(num_cpus=max(runners, 1) + 1, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {k: os.environ[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE",) if k in os.environ}})
    try:
        register_env(ENV_NAME, env_creator)
        algo = ppo_config(runners, batch, backend).build_algo()
        rows = []
        for i in range(iterations):
            started = time.perf_counter()
            result = algo.train()
            wall = time.perf_counter() - started
            runner = result.get("env_runners", {})
            steps = int(runner.get("num_env_steps_sampled", 0))
            rows.append({"iteration": i + 1, "wall_s": wall, "env_steps": steps,
                         "episode_return_mean": runner.get("episode_return_mean")})
            print(f"  runners {runners}, iteration {i + 1}: {steps} env steps in {wall:.1f} s "
                  f"({steps / wall:.1f}/s), return mean {rows[-1]['episode_return_mean']}", flush=True)
        algo.stop()
    finally:
        ray.shutdown()
    timed = rows[1:] or rows
    steps, wall = sum(r["env_steps"] for r in timed), sum(r["wall_s"] for r in timed)
    return {"runners": runners, "backend": backend, "batch": batch, "iterations": rows,
            "env_steps_per_s": steps / wall, "realtime_factor": steps * 0.1 / wall,
            "load_average": [round(x, 2) for x in os.getloadavg()]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runners", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--batch", type=int, default=1000, help="env steps per training iteration")
    parser.add_argument("--backend", default="core", choices=("core", "ros"))
    parser.add_argument("--out", type=Path, default=Path("runs/rllib/throughput.json"))
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out = {"env_id": "q2p/X8HeadingAltitude-v0", "cpus": os.cpu_count(), "results": []}
    for runners in args.runners:
        out["results"].append(measure(runners, args.iterations, args.batch, args.backend))
    one = out["results"][0]["env_steps_per_s"]
    for r in out["results"]:
        r["scaling_vs_first"] = r["env_steps_per_s"] / one
        print(f"{r['runners']} env runner(s): {r['env_steps_per_s']:.1f} env steps/s "
              f"({r['realtime_factor']:.2f}x real time, {r['scaling_vs_first']:.2f}x the first), load {r['load_average']}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
