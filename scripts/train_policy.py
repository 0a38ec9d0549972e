"""make train: PPO (or SAC) on q2p/X8HeadingAltitude-v0 over the core backend (both cores), seeded;
the model, its ONNX export, the learning curve and the comparison with baselines under runs/train/.

    .venv/bin/python scripts/train_policy.py [--algo ppo|sac] [--timesteps N] [--envs 2] [--seed 0]
        [--max-wall-s S] [--out runs/train/NAME]

Writes in --out: model.zip and vecnormalize.pkl (stable-baselines3), policy.onnx (q2p_gym.onnx_export:
the observation normaliser, the actor's MLP and its tanh in one graph, with the env's metadata),
monitor-*.csv (each episode's return), train.json (settings, the ONNX-vs-torch check, times) and
learning_curve.png. Then scripts/eval_policy.py scores the ONNX policy beside the baselines.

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

ENV_ID = "q2p/X8HeadingAltitude-v0"


def trim_action(airspeed_mps: float = 18.0, altitude_m: float = 200.0) -> np.ndarray:
    """The X8's level trim as an env action (q2p_gym.actions.from_controls)."""
    from q2p_target_model.x8 import X8

    from q2p_gym import actions

    return actions.from_controls(X8.load().trim(airspeed_mps, altitude_m).controls)


def make_env(rank: int, seed: int, out: Path, env_kwargs: dict, offset: np.ndarray, scale: float):
    def thunk():
        import gymnasium
        from stable_baselines3.common.monitor import Monitor

        import q2p_gym  # noqa: F401  (registers the ids)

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

        env = TrimResidual(gymnasium.make(ENV_ID, **env_kwargs))
        env = Monitor(env, str(out / f"monitor-{rank}"))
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


def plot_curve(out: Path, monitors: list[Path], algo: str) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    for path in monitors:
        lines = [ln for ln in path.read_text().splitlines()[2:] if ln.strip()]
        for ln in lines:
            r, length, t = (float(v) for v in ln.split(","))
            rows.append((t, r, length))
    rows.sort()
    t = np.array([r[0] for r in rows])
    ret = np.array([r[1] for r in rows])
    steps = np.cumsum([r[2] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(steps, ret, ".", alpha=0.5, label="episode return")
    if len(ret) >= 5:
        k = 5
        ax.plot(steps[k - 1:], np.convolve(ret, np.ones(k) / k, mode="valid"), "-", label=f"mean of {k}")
    ax.set_xlabel("env steps (0.1 s each, both envs)")
    ax.set_ylabel("episode return (reward per step in [0, 1])")
    ax.set_title(f"{algo.upper()} on {ENV_ID}, core backend")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png", dpi=120)
    plt.close(fig)
    return {"episodes": len(rows), "steps": steps.tolist(), "returns": ret.tolist(), "wall_s": t.tolist()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    ap.add_argument("--timesteps", type=int, default=57_344,
                    help="env steps in total, all envs (56 PPO updates of 1024: a fixed count, so a run reproduces)")
    ap.add_argument("--envs", type=int, default=2, help="AsyncVectorEnv-like subprocess envs (one per core)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episode-s", type=float, default=20.0)
    ap.add_argument("--max-wall-s", type=float, default=1500.0,
                    help="stop learning after this much wall time, if the steps are not done by then (the 30-minute "
                         "budget less the export and the evaluation)")
    ap.add_argument("--residual-scale", type=float, default=0.4, help="the learner's action range around the trim")
    ap.add_argument("--library-defaults", action="store_true",
                    help="PPO('MlpPolicy', env) as stable-baselines3 makes it: its default hyperparameters, the "
                         "env's own action space (no residual on the trim); the shield keeps the quad with it")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

    from q2p_gym import onnx_export, policy

    torch.set_num_threads(1)  # the envs take the cores; the small nets do not need a pool
    out = (args.out or Path("runs/train") / time.strftime(f"%Y%m%d-%H%M%S_{args.algo}")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    # The MPC's IPOPT rescue capped for training: the policy sees only the X8 (its observation and
    # reward do not depend on the quad), while an uncapped rescue of a wild exploratory step costs
    # seconds; the quad's figures (info) are still computed, and the graph flies the defaults.
    env_kwargs = {"episode_s": args.episode_s, "overrides": {"mpc": {"ipopt_max_iter": 30}}}
    trim = offset = trim_action()
    if args.library_defaults:  # the env's action as the learner's: no residual
        if args.algo != "ppo":
            ap.error("--library-defaults is PPO's")
        offset, args.residual_scale = np.zeros(4), 1.0
    t0 = time.monotonic()
    venv = SubprocVecEnv([make_env(i, args.seed, out, env_kwargs, offset, args.residual_scale) for i in range(args.envs)],
                         start_method="forkserver")
    venv.seed(args.seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=10.0, gamma=0.98)
    if args.algo == "sac":
        model = SAC("MlpPolicy", venv, seed=args.seed, learning_rate=1e-3, buffer_size=50_000, learning_starts=200,
                    batch_size=128, tau=0.01, gamma=0.98, train_freq=1, gradient_steps=1, ent_coef="auto",
                    policy_kwargs={"net_arch": [64, 64]}, verbose=0)
    elif args.library_defaults:
        model = PPO("MlpPolicy", venv, seed=args.seed, verbose=0)
    else:
        # 512 steps per env per update (1024 in all: ~5 episodes of 20 s), 10 epochs of 128-step
        # batches; gamma 0.98 (a horizon of ~5 s, the heading task's turn); an initial action std
        # of 0.37 in the residual's units (std 1 would clip most actions at the residual's bounds).
        model = PPO("MlpPolicy", venv, seed=args.seed, learning_rate=3e-4, n_steps=512, batch_size=128, n_epochs=10,
                    gamma=0.98, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0,
                    policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0}, verbose=0)
    print(f"train: {args.algo.upper()}, up to {args.timesteps} steps or {args.max_wall_s:.0f} s over {args.envs} core envs, "
          f"seed {args.seed} -> {out}", flush=True)
    from stable_baselines3.common.callbacks import BaseCallback

    class WallBudget(BaseCallback):
        """Ends learning at the wall budget (a shared machine's speed varies several-fold)."""

        def _on_step(self) -> bool:
            return time.monotonic() - t0 < args.max_wall_s

    model.learn(total_timesteps=args.timesteps, progress_bar=False, callback=WallBudget())
    train_s = time.monotonic() - t0
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))

    # The ONNX export, checked against the model's own deterministic action on normalised observations.
    import gymnasium

    import q2p_gym  # noqa: F401

    probe = gymnasium.make(ENV_ID, **env_kwargs).unwrapped
    meta = policy.env_metadata(probe)
    probe.close()
    rms = venv.obs_rms
    onnx_model = onnx_export.mlp_policy_onnx(actor_layers(model, args.algo), rms.mean, rms.var,
                                             squash="tanh" if args.algo == "sac" else "clip",
                                             eps=venv.epsilon, clip_obs=venv.clip_obs, action_offset=offset,
                                             action_scale=np.full(4, args.residual_scale),
                                             metadata={policy.METADATA_KEY: json.dumps(meta)})
    import onnx

    onnx.save(onnx_model, str(out / "policy.onnx"))
    rng = np.random.default_rng(args.seed)
    obs = rms.mean + np.sqrt(rms.var) * rng.standard_normal((256, len(rms.mean)))
    torch_action, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    torch_action = np.clip(offset + args.residual_scale * torch_action, -1.0, 1.0)
    pol = policy.OnnxPolicy(out / "policy.onnx")
    onnx_action = np.vstack([pol.act(o) for o in obs])
    diff = float(np.max(np.abs(onnx_action - torch_action)))
    curve = plot_curve(out, sorted(out.glob("monitor-*.csv")), args.algo)
    venv.close()
    summary = {
        "env_id": ENV_ID, "env_kwargs": env_kwargs, "algo": args.algo.upper(), "trim_action": trim.tolist(),
        "action_offset": offset.tolist(),
        "residual_scale": args.residual_scale, "library_defaults": args.library_defaults, "timesteps": args.timesteps, "envs": args.envs,
        "steps_done": int(model.num_timesteps), "max_wall_s": args.max_wall_s, "seed": args.seed, "torch": torch.__version__, "train_wall_s_loaded_machine": train_s,
        "onnx_vs_torch_max_abs": diff, "curve": curve, "env_metadata": meta,
    }
    (out / "train.json").write_text(json.dumps(summary, indent=1))
    print(f"train: {model.num_timesteps} steps, {curve['episodes']} episodes, ONNX vs torch max |diff| {diff:.2e}, {train_s:.0f} s wall "
          f"(loaded machine); {out / 'policy.onnx'}", flush=True)
    return 0 if diff < 1e-4 else 1


if __name__ == "__main__":
    sys.exit(main())
