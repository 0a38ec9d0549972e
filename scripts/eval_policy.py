"""The trained policy's task return beside baselines on the core env, over the same seeded episodes.

    .venv/bin/python scripts/eval_policy.py runs/train/NAME [--episodes 5] [--seed 1000] [--workers 2]

Policies: "trained" (the exported policy.onnx through q2p_gym.policy.OnnxPolicy: what the
policy_node flies), "zero" (the zero action: surfaces centred, half throttle), "trim" (the X8's
level trim at 18 m/s, held), "random" (uniform actions, seeded). Each flies episodes seed,
seed + 1, ... of q2p/X8HeadingAltitude-v0 with the env settings of the training (train.json).
Writes eval.json (per policy: returns, mean, std, steps, terminated, max tracking error, mean cost)
and eval.png beside the model.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

POLICIES = ("trained", "zero", "trim", "random")


def _episode(job):
    name, run_dir, env_kwargs, seed, trim = job
    import gymnasium
    from q2p_gym.policy import OnnxPolicy

    import q2p_gym  # noqa: F401

    env = gymnasium.make("q2p/X8HeadingAltitude-v0", **env_kwargs)
    pol = OnnxPolicy(Path(run_dir) / "policy.onnx") if name == "trained" else None
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    ret, steps, term, errs, costs = 0.0, 0, False, [], []
    while True:
        if name == "trained":
            a = pol.act(obs)
        elif name == "zero":
            a = np.zeros(4)
        elif name == "trim":
            a = np.asarray(trim)
        else:
            a = rng.uniform(-1.0, 1.0, 4)
        obs, r, term, trunc, info = env.step(np.asarray(a, dtype=np.float32))
        ret += r
        steps += 1
        errs.append(info["tracking_error_m"])
        costs.append(info["cost"])
        if term or trunc:
            break
    env.close()
    return {"policy": name, "seed": seed, "return": ret, "steps": steps, "terminated": bool(term),
            "truncated_by": info["truncated_by"], "max_tracking_error_m": float(max(errs)),
            "mean_cost": float(np.mean(costs))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--policies", default=",".join(POLICIES))
    args = ap.parse_args(argv)
    train = json.loads((args.run_dir / "train.json").read_text())
    env_kwargs, trim = train["env_kwargs"], train["trim_action"]
    names = [n for n in args.policies.split(",") if n]
    # Episodes already flown (eval-episodes.jsonl: policy, seed) are kept: the baselines can be
    # scored while the policy still trains.
    cache_path = args.run_dir / "eval-episodes.jsonl"
    cached = {}
    if cache_path.exists():
        for line in cache_path.read_text().splitlines():
            row = json.loads(line)
            cached[(row["policy"], row["seed"])] = row
    jobs = [(n, str(args.run_dir), env_kwargs, args.seed + i, trim) for i in range(args.episodes) for n in names
            if (n, args.seed + i) not in cached]
    with ProcessPoolExecutor(max(1, args.workers)) as pool, cache_path.open("a") as cache:
        for row in pool.map(_episode, jobs):
            cache.write(json.dumps(row) + "\n")
            cache.flush()
            cached[(row["policy"], row["seed"])] = row
    rows = [cached[(n, args.seed + i)] for i in range(args.episodes) for n in names]
    out = {"env_kwargs": env_kwargs, "seeds": [args.seed + i for i in range(args.episodes)], "policies": {}}
    for n in names:
        rs = [r for r in rows if r["policy"] == n]
        returns = np.array([r["return"] for r in rs])
        out["policies"][n] = {"returns": returns.tolist(), "mean": float(returns.mean()), "std": float(returns.std()),
                              "episodes": rs}
        print(f"{n:8s} return {returns.mean():7.2f} +- {returns.std():5.2f}  ({', '.join(f'{x:.1f}' for x in returns)})"
              f"  steps {[r['steps'] for r in rs]}  max tracking error {max(r['max_tracking_error_m'] for r in rs):.2f} m")
    (args.run_dir / "eval.json").write_text(json.dumps(out, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for i, n in enumerate(names):
        r = out["policies"][n]["returns"]
        ax.bar(i, np.mean(r), yerr=np.std(r), capsize=4, alpha=0.6)
        ax.plot(np.full(len(r), i), r, "k.")
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel(f"episode return ({env_kwargs.get('episode_s', 30)} s, reward per 0.1 s step in [0, 1])")
    ax.set_title(f"q2p/X8HeadingAltitude-v0, core backend, seeds {args.seed}..{args.seed + args.episodes - 1}")
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.run_dir / "eval.png", dpi=120)
    plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main())
