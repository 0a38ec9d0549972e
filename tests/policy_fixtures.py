"""A tiny exported policy for the tests (q2p_gym.onnx_export; no torch): seeded random MLP layers
with the env's metadata, as scripts/train_policy.py writes a trained one."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from q2p_gym import onnx_export, policy, tasks


def tiny_layers(n_obs: int, seed: int = 0, hidden: int = 8, n_act: int = 4, scale: float = 0.3):
    rng = np.random.default_rng(seed)
    return [(scale * rng.standard_normal((n_obs, hidden)), 0.1 * rng.standard_normal(hidden), "relu"),
            (scale * rng.standard_normal((hidden, n_act)), 0.1 * rng.standard_normal(n_act), "identity")]


def tiny_metadata(task: str = "heading_altitude", **overrides) -> dict:
    t = tasks.TASKS[task]()
    meta = {"task": task, "task_kwargs": {}, "episode_s": 30.0, "action_period_s": 0.1, "action_horizon": 1,
            "obs_names": list(tasks.OBS_COMMON + t.obs_names)}
    meta.update(overrides)
    return meta


def tiny_normaliser(n_obs: int):
    """A plausible observation normaliser: the flight's scales (m, m/s, rad), not unit ones."""
    mean = np.zeros(n_obs)
    mean[2], mean[12] = 200.0, 18.0  # up, airspeed
    var = np.ones(n_obs)
    var[:3], var[3:6], var[12] = 100.0 ** 2, 10.0 ** 2, 2.0 ** 2
    return mean, var


def write_tiny_policy(path: Path, task: str = "heading_altitude", seed: int = 0, **meta_overrides) -> Path:
    import onnx

    meta = tiny_metadata(task, **meta_overrides)
    n_obs = len(meta["obs_names"])
    mean, var = tiny_normaliser(n_obs)
    model = onnx_export.mlp_policy_onnx(tiny_layers(n_obs, seed), mean, var, squash="tanh",
                                        metadata={policy.METADATA_KEY: json.dumps(meta)})
    onnx.save(model, str(path))
    return Path(path)
