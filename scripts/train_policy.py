"""make train: PPO (or SAC) on a q2p task over the core backend (both cores), seeded; the model,
its ONNX export, the learning curve and the comparison with baselines under runs/train/.

    .venv/bin/python scripts/train_policy.py [--task heading_altitude|waypoints] [--algo ppo|sac]
        [--timesteps N] [--envs 2] [--seed 0] [--seeds 1] [--max-wall-s S] [--out runs/train/NAME]

Writes in --out: model.zip and vecnormalize.pkl (stable-baselines3), policy.onnx (q2p_gym.onnx_export:
the observation normaliser, the actor's MLP and its tanh in one graph, with the env's metadata),
monitor-*.csv (each episode's return), train.json (settings, the ONNX-vs-torch check, times) and
learning_curve.png. With --seeds K > 1, one such run per seed in --out/seed-S, one after another,
and learning_curves.png: the seeds' curves in one plot, with the autopilot's and the trim's mean
return on the same episodes as lines. Then scripts/eval_policy.py scores the ONNX policy beside the
baselines.

PPO is the default (on-policy, no gradient step per env step, so nearly all
of the budget goes to the envs). SAC (--algo sac) learns from fewer steps, at a gradient step each.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def make_env(env_id: str, rank: int, seed: int, out: Path, env_kwargs: dict, offset: np.ndarray, scale: float,
             held_weight: float = 0.0):
    def thunk():
        import gymnasium
        from stable_baselines3.common.monitor import Monitor

        import q2p_gym  # noqa: F401  (registers the ids)
        from q2p_gym import tasks

        class TrimResidual(gymnasium.ActionWrapper):
            """The learner's action as a residual on the trim: env action = clip(trim + scale a).
            Exploration then stays within what the X8 (and the quad under it) can fly; the
            export folds the same map into the ONNX graph, so the exported policy takes the env's
            observation and gives the env's action."""

            def __init__(self, env):
                super().__init__(env)
                self.action_space = gymnasium.spaces.Box(-1.0, 1.0, env.action_space.shape, np.float32)

            def action(self, a):
                return np.clip(offset + scale * np.asarray(a, dtype=float), -1.0, 1.0).astype(np.float32)

        class HeldBonus(gymnasium.Wrapper):
            """Training reward = the task's + held_weight * tasks.held_closeness (outside the Monitor,
            which records the task's return: the curves and the evaluation stay on the task's reward)."""

            def step(self, action):
                obs, reward, terminated, truncated, info = self.env.step(action)
                bonus = tasks.held_closeness(info["heading_error_rad"], info["altitude_error_m"])
                return obs, reward + held_weight * bonus, terminated, truncated, info

        env = TrimResidual(gymnasium.make(env_id, **env_kwargs))
        env = Monitor(env, str(out / f"monitor-{rank}"))
        if held_weight:
            env = HeldBonus(env)
        env.reset(seed=seed + rank)
        env.action_space.seed(seed + rank)
        return env

    return thunk


def _linear_layers(modules) -> list:
    import torch.nn as nn

    layers, modules = [], list(modules)
    for i, m in enumerate(modules):
        if isinstance(m, nn.Linear):
            nxt = modules[i + 1] if i + 1 < len(modules) else None
            act = "relu" if isinstance(nxt, nn.ReLU) else ("tanh" if isinstance(nxt, nn.Tanh) else "identity")
            layers.append((m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy(), act))
    return layers


def actor_layers(model, algo: str) -> list:
    """The deterministic actor as (W, b, activation) layers: SAC's latent_pi then mu (squashed by
    tanh), PPO's policy_net then action_net (its mean, clipped to the action space)."""
    if algo == "sac":
        return _linear_layers(model.actor.latent_pi) + _linear_layers([model.actor.mu])
    return _linear_layers(model.policy.mlp_extractor.policy_net) + _linear_layers([model.policy.action_net])


def read_curve(monitors: list[Path]) -> dict:
    """The episodes of the monitors' files in time order: cumulative steps, returns, wall times."""
    rows = []
    for path in monitors:
        lines = [ln for ln in path.read_text().splitlines()[2:] if ln.strip()]
        for ln in lines:
            r, length, t = (float(v) for v in ln.split(","))
            rows.append((t, r, length))
    rows.sort()
    return {"episodes": len(rows), "steps": np.cumsum([r[2] for r in rows]).tolist(),
            "returns": [r[1] for r in rows], "wall_s": [r[0] for r in rows]}


def smoothed(returns, k: int = 10) -> np.ndarray:
    return np.convolve(returns, np.ones(k) / k, mode="valid") if len(returns) >= k else np.asarray(returns)


def plot_curve(out: Path, monitors: list[Path], algo: str, env_id: str) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve = read_curve(monitors)
    steps, ret = np.array(curve["steps"]), np.array(curve["returns"])
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(steps, ret, ".", alpha=0.5, label="episode return")
    if len(ret) >= 5:
        k = 5
        ax.plot(steps[k - 1:], np.convolve(ret, np.ones(k) / k, mode="valid"), "-", label=f"mean of {k}")
    ax.set_xlabel("env steps (0.1 s each, both envs)")
    ax.set_ylabel("episode return (reward per step in [0, 1])")
    ax.set_title(f"{algo.upper()} on {env_id}, core backend")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png", dpi=120)
    plt.close(fig)
    return curve


def plot_seeds(out: Path, runs: list[dict], baselines: dict[str, float], algo: str, env_id: str) -> None:
    """learning_curves.png: each seed's return (mean of 10 episodes) against env steps, the
    baselines' mean returns on the same episode settings as horizontal lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for run in runs:
        curve = run["curve"]
        ret = smoothed(curve["returns"])
        ax.plot(np.array(curve["steps"])[len(curve["steps"]) - len(ret):], ret, "-", label=f"seed {run['seed']}")
    for (name, mean), style in zip(baselines.items(), ("k--", "k:"), strict=False):
        ax.axhline(mean, linestyle=style[1:], color="k", label=f"{name} (mean)")
    ax.set_xlabel("env steps (0.1 s each, all envs)")
    ax.set_ylabel("episode return, mean of 10")
    ax.set_title(f"{algo.upper()} on {env_id}: {len(runs)} seeds")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "learning_curves.png", dpi=120)
    plt.close(fig)


def parse_args(argv=None):
    from q2p_gym import TASK_ENV_IDS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", choices=sorted(TASK_ENV_IDS), default="heading_altitude")
    ap.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    ap.add_argument("--timesteps", type=int, default=57_344,
                    help="env steps in total, all envs (56 PPO updates of 1024: a fixed count, so a run reproduces)")
    ap.add_argument("--envs", type=int, default=2, help="AsyncVectorEnv-like subprocess envs (one per core)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, default=1, help="runs with seeds seed, seed + 1, ..., one after another")
    ap.add_argument("--episode-s", type=float, default=None, help="the training episodes' length (default: the task's)")
    ap.add_argument("--max-wall-s", type=float, default=1500.0,
                    help="stop learning after this much wall time, if the steps are not done by then (the 30-minute "
                         "budget less the export and the evaluation)")
    ap.add_argument("--residual-scale", type=float, default=0.4, help="the learner's action range around the trim")
    ap.add_argument("--held-weight", type=float, default=0.0,
                    help="heading task: add this times tasks.held_closeness to the training reward")
    ap.add_argument("--library-defaults", action="store_true",
                    help="PPO('MlpPolicy', env) as stable-baselines3 makes it: its default hyperparameters, the "
                         "env's own action space (no residual on the trim); the shield keeps the quad with it")
    ap.add_argument("--baseline-episodes", type=int, default=10,
                    help="--seeds > 1: episodes of the autopilot and the trim for the plot's lines")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.library_defaults and args.algo != "ppo":
        ap.error("--library-defaults is PPO's")
    if args.held_weight and args.task != "heading_altitude":
        ap.error("--held-weight is the heading task's (its held tolerances)")
    return args


def train_one(args, seed: int, out: Path) -> dict:
    """One seeded run into out (the module's files); its train.json summary."""
    import gymnasium
    import onnx
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

    import q2p_gym
    from q2p_gym import baselines, onnx_export, policy

    env_id = q2p_gym.TASK_ENV_IDS[args.task]
    torch.set_num_threads(1)  # the envs take the cores; the small nets do not need a pool
    out.mkdir(parents=True, exist_ok=True)
    # The MPC's IPOPT rescue capped for training: the policy sees only the X8 (its observation and
    # reward do not depend on the quad), while an uncapped rescue of a wild exploratory step costs
    # seconds; the quad's figures (info) are still computed, and the graph flies the defaults.
    env_kwargs = {"overrides": {"mpc": {"ipopt_max_iter": 30}}}
    if args.episode_s is not None:
        env_kwargs["episode_s"] = args.episode_s
    probe = gymnasium.make(env_id, **env_kwargs)
    trim = offset = baselines.trim_action(probe)
    meta = policy.env_metadata(probe.unwrapped)
    probe.close()
    scale = args.residual_scale
    if args.library_defaults:  # the env's action as the learner's: no residual
        offset, scale = np.zeros(4), 1.0
    t0 = time.monotonic()
    venv = SubprocVecEnv([make_env(env_id, i, seed, out, env_kwargs, offset, scale, args.held_weight)
                          for i in range(args.envs)],
                         start_method="forkserver")
    venv.seed(seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=10.0, gamma=0.98)
    if args.algo == "sac":
        model = SAC("MlpPolicy", venv, seed=seed, learning_rate=1e-3, buffer_size=50_000, learning_starts=200,
                    batch_size=128, tau=0.01, gamma=0.98, train_freq=1, gradient_steps=1, ent_coef="auto",
                    policy_kwargs={"net_arch": [64, 64]}, verbose=0)
    elif args.library_defaults:
        model = PPO("MlpPolicy", venv, seed=seed, verbose=0)
    else:
        # 512 steps per env per update (1024 in all: ~5 episodes of 20 s), 10 epochs of 128-step
        # batches; gamma 0.98 (a horizon of ~5 s, the heading task's turn); an initial action std
        # of 0.37 in the residual's units (std 1 would clip most actions at the residual's bounds).
        model = PPO("MlpPolicy", venv, seed=seed, learning_rate=3e-4, n_steps=512, batch_size=128, n_epochs=10,
                    gamma=0.98, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0,
                    policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0}, verbose=0)
    print(f"train: {args.algo.upper()} on {env_id}, up to {args.timesteps} steps or {args.max_wall_s:.0f} s over "
          f"{args.envs} core envs, seed {seed} -> {out}", flush=True)

    class WallBudget(BaseCallback):
        """Ends learning at the wall budget (a shared machine's speed varies several-fold)."""

        def _on_step(self) -> bool:
            return time.monotonic() - t0 < args.max_wall_s

    model.learn(total_timesteps=args.timesteps, progress_bar=False, callback=WallBudget())
    train_s = time.monotonic() - t0
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))

    # The ONNX export, checked against the model's own deterministic action on normalised observations.
    rms = venv.obs_rms
    onnx_model = onnx_export.mlp_policy_onnx(actor_layers(model, args.algo), rms.mean, rms.var,
                                             squash="tanh" if args.algo == "sac" else "clip",
                                             eps=venv.epsilon, clip_obs=venv.clip_obs, action_offset=offset,
                                             action_scale=np.full(4, scale),
                                             metadata={policy.METADATA_KEY: json.dumps(meta)})
    onnx.save(onnx_model, str(out / "policy.onnx"))
    rng = np.random.default_rng(seed)
    obs = rms.mean + np.sqrt(rms.var) * rng.standard_normal((256, len(rms.mean)))
    torch_action, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    torch_action = np.clip(offset + scale * torch_action, -1.0, 1.0)
    pol = policy.OnnxPolicy(out / "policy.onnx")
    onnx_action = np.vstack([pol.act(o) for o in obs])
    diff = float(np.max(np.abs(onnx_action - torch_action)))
    curve = plot_curve(out, sorted(out.glob("monitor-*.csv")), args.algo, env_id)
    venv.close()
    summary = {
        "env_id": env_id, "task": args.task, "env_kwargs": env_kwargs, "algo": args.algo.upper(),
        "trim_action": trim.tolist(), "action_offset": offset.tolist(), "residual_scale": scale,
        "library_defaults": args.library_defaults, "held_weight": args.held_weight, "timesteps": args.timesteps,
        "envs": args.envs,
        "steps_done": int(model.num_timesteps), "max_wall_s": args.max_wall_s, "seed": seed, "torch": torch.__version__,
        "train_wall_s": train_s, "onnx_vs_torch_max_abs": diff, "curve": curve, "env_metadata": meta,
    }
    (out / "train.json").write_text(json.dumps(summary, indent=1))
    print(f"train: {model.num_timesteps} steps, {curve['episodes']} episodes, ONNX vs torch max |diff| {diff:.2e}, "
          f"{train_s:.0f} s wall; {out / 'policy.onnx'}", flush=True)
    return summary


def main(argv=None) -> int:
    args = parse_args(argv)
    out = (args.out or Path("runs/train") / time.strftime(f"%Y%m%d-%H%M%S_{args.algo}_{args.task}")).resolve()
    if args.seeds == 1:
        return 0 if train_one(args, args.seed, out)["onnx_vs_torch_max_abs"] < 1e-4 else 1
    runs = [train_one(args, seed, out / f"seed-{seed}") for seed in range(args.seed, args.seed + args.seeds)]
    # The baselines' lines: their mean return on the training's episode settings (eval_policy's episodes).
    import eval_policy

    base = {}
    for name in ("autopilot", "trim"):
        rows = eval_policy.fly(name, out, args.task, runs[0]["env_kwargs"], runs[0]["trim_action"],
                               range(1000, 1000 + args.baseline_episodes), workers=args.envs)
        base[name] = float(np.mean([r["return"] for r in rows]))
    plot_seeds(out, runs, base, args.algo, runs[0]["env_id"])
    (out / "seeds.json").write_text(json.dumps({"seeds": [r["seed"] for r in runs], "baselines_mean_return": base,
                                                "final_mean_return_of_10": [float(np.mean(r["curve"]["returns"][-10:]))
                                                                            for r in runs]}, indent=1))
    return 0 if all(r["onnx_vs_torch_max_abs"] < 1e-4 for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
