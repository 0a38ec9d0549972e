"""The trained policy's task return beside baselines on the core env, over the same seeded episodes.

    .venv/bin/python scripts/eval_policy.py runs/train/NAME [--episodes 5] [--seed 1000] [--workers 2]
        [--task heading_altitude|waypoints] [--policies trained,autopilot,zero,trim,random]

Policies: "trained" (the exported policy.onnx through q2p_gym.policy.OnnxPolicy: what the
policy_node flies; skipped when the run has none, or was trained on another task), "autopilot"
(q2p_gym.baselines.AutopilotPolicy: the classical heading/altitude and waypoint autopilot), "zero"
(the zero action: surfaces centred, half throttle), "trim" (the X8's level trim at 18 m/s, held),
"random" (uniform actions, seeded). Each flies episodes seed, seed + 1, ... of the task's env with
the env settings of the training (train.json; the env's defaults when the directory holds no
training). --task defaults to the training's task (heading_altitude without one).

Writes, beside the model, eval.json (heading task) or eval-waypoints.json (per policy: returns,
mean, std, a 95 % interval of the mean return, final heading and altitude errors, waypoints
reached and success rate where the task has them, max tracking error, episodes lost by the quad)
and eval.png / eval-waypoints.png; the episodes flown are kept in eval-episodes[-waypoints].jsonl.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

POLICIES = ("trained", "autopilot", "zero", "trim", "random")
ENV_IDS = {"heading_altitude": "q2p/X8HeadingAltitude-v0", "waypoints": "q2p/X8Waypoints-v0"}
SUFFIX = {"heading_altitude": "", "waypoints": "-waypoints"}  # the heading task keeps the training's file names


def trim_action(airspeed_mps: float = 18.0, altitude_m: float = 200.0) -> np.ndarray:
    """The X8's level trim as an env action (as scripts/train_policy.py's)."""
    from q2p_target_model.x8 import X8

    from q2p_gym import actions

    return actions.from_controls(X8.load().trim(airspeed_mps, altitude_m).controls)


def fingerprint(name: str, run_dir: Path, env_kwargs: dict, trim) -> str:
    """What an episode of `name` depends on besides its seed: the env's settings, the trim, and the
    policy itself (the trained model's bytes, the autopilot's gains), so a kept episode of another
    policy under the same name is flown again, not reused."""
    import hashlib

    parts = [name, json.dumps(env_kwargs, sort_keys=True), json.dumps([float(v) for v in trim])]
    if name == "trained":
        parts.append(hashlib.sha256((run_dir / "policy.onnx").read_bytes()).hexdigest())
    elif name == "autopilot":
        from q2p_target_model.autopilot import AutopilotConfig

        parts.append(repr(AutopilotConfig()))
    return hashlib.sha256("|".join(parts).encode()).hexdigest()[:16]


def _episode(job):
    name, run_dir, task, env_kwargs, seed, trim = job
    import gymnasium
    from q2p_gym.baselines import AutopilotPolicy
    from q2p_gym.policy import OnnxPolicy

    import q2p_gym  # noqa: F401

    env = gymnasium.make(ENV_IDS[task], **env_kwargs)
    pol = OnnxPolicy(Path(run_dir) / "policy.onnx") if name == "trained" else None
    pilot = AutopilotPolicy(env) if name == "autopilot" else None
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    ret, steps, term, errs, costs = 0.0, 0, False, [], []
    while True:
        if name == "trained":
            a = pol.act(obs)
        elif name == "autopilot":
            a = pilot(obs)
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
    row = {"policy": name, "task": task, "seed": seed, "return": ret, "steps": steps, "terminated": bool(term),
           "truncated_by": info["truncated_by"], "max_tracking_error_m": float(max(errs)),
           "mean_cost": float(np.mean(costs))}
    if task == "heading_altitude":
        row["final_heading_error_deg"] = float(np.degrees(abs(info["heading_error_rad"])))
        row["final_altitude_error_m"] = float(abs(info["altitude_error_m"]))
    else:
        row["waypoints_reached"] = int(info["waypoints_reached"])
        row["success"] = bool(info["success"])
    return row


def interval95(x: np.ndarray) -> tuple[float, float]:
    """The 95 % interval of the mean (Student's t; the mean itself for a single episode)."""
    from scipy import stats

    if len(x) < 2:
        return float(x.mean()), float(x.mean())
    half = float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)))
    return float(x.mean() - half), float(x.mean() + half)


def summary(rs: list[dict], heading_tol_deg: float, altitude_tol_m: float) -> dict:
    returns = np.array([r["return"] for r in rs])
    lo, hi = interval95(returns)
    out = {"returns": returns.tolist(), "mean": float(returns.mean()), "std": float(returns.std()),
           "ci95": [lo, hi], "max_tracking_error_m": float(max(r["max_tracking_error_m"] for r in rs)),
           "mimicry_lost": int(sum(r["truncated_by"] == "mimicry_lost" for r in rs))}
    if "final_heading_error_deg" in rs[0]:
        h = np.array([r["final_heading_error_deg"] for r in rs])
        z = np.array([r["final_altitude_error_m"] for r in rs])
        out.update({"final_heading_error_deg": h.tolist(), "final_altitude_error_m": z.tolist(),
                    "within_tolerance": float(np.mean((h <= heading_tol_deg) & (z <= altitude_tol_m))),
                    "tolerance": {"heading_deg": heading_tol_deg, "altitude_m": altitude_tol_m}})
    else:
        out.update({"waypoints_reached": [r["waypoints_reached"] for r in rs],
                    "success_rate": float(np.mean([r["success"] for r in rs]))})
    return {**out, "episodes": rs}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--policies", default=",".join(POLICIES))
    ap.add_argument("--task", choices=sorted(ENV_IDS), default=None)
    ap.add_argument("--heading-tol-deg", type=float, default=10.0, help="heading task: final heading error counted as held")
    ap.add_argument("--altitude-tol-m", type=float, default=5.0, help="heading task: final altitude error counted as held")
    args = ap.parse_args(argv)
    train_path = args.run_dir / "train.json"
    train = json.loads(train_path.read_text()) if train_path.exists() else {}
    trained_task = next((t for t, i in ENV_IDS.items() if i == train.get("env_id", ENV_IDS["heading_altitude"])), None)
    task = args.task or trained_task or "heading_altitude"
    env_kwargs = train.get("env_kwargs", {})
    trim = train["trim_action"] if "trim_action" in train else trim_action().tolist()
    names = [n for n in args.policies.split(",") if n]
    unknown = set(names) - set(POLICIES)
    if unknown:
        ap.error(f"unknown policies {sorted(unknown)}: expected some of {POLICIES}")
    if "trained" in names and (not (args.run_dir / "policy.onnx").exists() or task != trained_task):
        names.remove("trained")  # no model, or one of another task: the baselines alone
    args.run_dir.mkdir(parents=True, exist_ok=True)
    # Episodes already flown (policy, seed, fingerprint) are kept: the baselines can be scored while the
    # policy still trains.
    cache_path = args.run_dir / f"eval-episodes{SUFFIX[task]}.jsonl"
    prints = {n: fingerprint(n, args.run_dir, env_kwargs, trim) for n in names}
    cached = {}
    if cache_path.exists():
        for line in cache_path.read_text().splitlines():
            row = json.loads(line)
            if row.get("fingerprint") == prints.get(row["policy"]):
                cached[(row["policy"], row["seed"])] = row
    jobs = [(n, str(args.run_dir), task, env_kwargs, args.seed + i, trim) for i in range(args.episodes) for n in names
            if (n, args.seed + i) not in cached]
    with ProcessPoolExecutor(max(1, args.workers)) as pool, cache_path.open("a") as cache:
        for row in pool.map(_episode, jobs):
            row["fingerprint"] = prints[row["policy"]]
            cache.write(json.dumps(row) + "\n")
            cache.flush()
            cached[(row["policy"], row["seed"])] = row
    rows = [cached[(n, args.seed + i)] for i in range(args.episodes) for n in names]
    out = {"task": task, "env_kwargs": env_kwargs, "seeds": [args.seed + i for i in range(args.episodes)], "policies": {}}
    for n in names:
        s = summary([r for r in rows if r["policy"] == n], args.heading_tol_deg, args.altitude_tol_m)
        out["policies"][n] = s
        line = (f"{n:9s} return {s['mean']:7.2f} +- {s['std']:5.2f} (95 % of the mean: {s['ci95'][0]:.2f}..{s['ci95'][1]:.2f})"
                f"  max tracking error {s['max_tracking_error_m']:.2f} m  lost by the quad {s['mimicry_lost']}")
        if task == "heading_altitude":
            line += (f"  final |heading error| median {np.median(s['final_heading_error_deg']):.1f} deg, |altitude error|"
                     f" median {np.median(s['final_altitude_error_m']):.1f} m, within {args.heading_tol_deg:g} deg and"
                     f" {args.altitude_tol_m:g} m: {s['within_tolerance']:.0%}")
        else:
            line += f"  waypoints reached {s['waypoints_reached']}  success {s['success_rate']:.0%}"
        print(line)
    (args.run_dir / f"eval{SUFFIX[task]}.json").write_text(json.dumps(out, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for i, n in enumerate(names):
        r = out["policies"][n]["returns"]
        ax.bar(i, np.mean(r), yerr=np.std(r), capsize=4, alpha=0.6)
        ax.plot(np.full(len(r), i), r, "k.")
    ax.set_xticks(range(len(names)), names)
    per_step = "reward per 0.1 s step in [0, 1]" if task == "heading_altitude" else "progress / 10 m + 10 per waypoint"
    ax.set_ylabel(f"episode return ({env_kwargs.get('episode_s', 'default')} s, {per_step})")
    ax.set_title(f"{ENV_IDS[task]}, core backend, seeds {args.seed}..{args.seed + args.episodes - 1}")
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.run_dir / f"eval{SUFFIX[task]}.png", dpi=120)
    plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main())
