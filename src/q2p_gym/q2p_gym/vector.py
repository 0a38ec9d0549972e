"""Q2pVectorEnv: N q2p envs stepped together in one process, Gymnasium's VectorEnv API.

    envs = gymnasium.make_vec("q2p/X8HeadingAltitude-v0", num_envs=8, vectorization_mode="vector_entry_point")
    obs, infos = envs.reset(seed=0)                     # env i seeded with 0 + i, as SyncVectorEnv
    obs, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())

Each of the N is a Q2pEnv over the core backend (its own mimicry loop, q2p_bringup.mimicry_loop):
the task, the reward, the termination and the infos are the single env's own code, so copy i is
bit for bit the lone env of seed s + i. What is batched is the vector API's side: one call steps
the N, the actions are checked as one array, observations, rewards, terminations and truncations
come back as arrays, infos as Gymnasium's vector info dicts (`key` and its `_key` mask).

Autoreset: NEXT_STEP (Gymnasium 1.x's default) unless autoreset_mode says SAME_STEP or DISABLED,
each exactly as gymnasium.vector.SyncVectorEnv does it. The single envs' options are the keyword
arguments (q2p_gym.env.Q2pEnv); backend only "core" (the ros backend's graphs: AsyncVectorEnv).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array

from .backend import CoreBackend
from .env import Q2pEnv


class Q2pVectorEnv(VectorEnv):
    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 backend: str | CoreBackend = "core", **env_kwargs: Any):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs = {num_envs}: at least 1")
        if isinstance(backend, str) and backend != "core":
            raise ValueError(f"backend {backend!r}: the one-process vector env runs the core backend only "
                             "(gymnasium.vector.AsyncVectorEnv runs ros copies, each graph in a domain of its own)")
        if not isinstance(backend, (str, CoreBackend)):
            raise ValueError(f"backend {backend!r}: 'core' or a CoreBackend")
        self.num_envs = int(num_envs)
        self.autoreset_mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else AutoresetMode(autoreset_mode)
        # A backend object is a configuration here: each env gets an unbuilt copy (its own loop),
        # as a backend flies one env at a time.
        self.envs = [Q2pEnv(backend=backend if isinstance(backend, str) else copy.deepcopy(backend), **env_kwargs)
                     for _ in range(self.num_envs)]
        first = self.envs[0]
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = None
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.obs_names = first.obs_names
        self._observations = create_empty_array(self.single_observation_space, n=self.num_envs, fn=np.zeros)
        self._env_obs: list = [None] * self.num_envs
        self._rewards = np.zeros(self.num_envs, dtype=np.float64)
        self._terminations = np.zeros(self.num_envs, dtype=np.bool_)
        self._truncations = np.zeros(self.num_envs, dtype=np.bool_)
        self._autoreset_envs = np.zeros(self.num_envs, dtype=np.bool_)

    # --- seeding as SyncVectorEnv ---------------------------------------------------------------
    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        return tuple(env.np_random for env in self.envs)

    @property
    def np_random_seed(self) -> tuple[int, ...]:
        return tuple(env.np_random_seed for env in self.envs)

    def _seeds(self, seed) -> list:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
        return seeds

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        seeds = self._seeds(seed)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=np.bool_)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] = {mask!r}: a bool array of shape ({self.num_envs},), "
                                 "some True")
        self._terminations[mask] = False
        self._truncations[mask] = False
        self._autoreset_envs[mask] = False
        infos: dict = {}
        for i in np.flatnonzero(mask):
            self._env_obs[i], info = self.envs[i].reset(seed=seeds[i], options=options)
            infos = self._add_info(infos, info, i)
        self._observations = concatenate(self.single_observation_space, self._env_obs, self._observations)
        return self._observations.copy(), infos

    def step(self, actions):
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions of shape {actions.shape}: expected {self.action_space.shape}")
        infos: dict = {}
        for i, env in enumerate(self.envs):
            if self.autoreset_mode == AutoresetMode.NEXT_STEP and self._autoreset_envs[i]:
                # The step after an episode's end only resets it (its action unused).
                self._env_obs[i], info = env.reset()
                self._rewards[i], self._terminations[i], self._truncations[i] = 0.0, False, False
            else:
                if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset_envs[i]:
                    raise RuntimeError(f"env {i} stepped after its episode ended (autoreset DISABLED: "
                                       "reset it with options={'reset_mask': ...})")
                (self._env_obs[i], self._rewards[i], self._terminations[i], self._truncations[i],
                 info) = env.step(actions[i])
                if self.autoreset_mode == AutoresetMode.SAME_STEP and (self._terminations[i] or self._truncations[i]):
                    infos = self._add_info(infos, {"final_obs": self._env_obs[i], "final_info": info}, i)
                    self._env_obs[i], info = env.reset()
            infos = self._add_info(infos, info, i)
        self._observations = concatenate(self.single_observation_space, self._env_obs, self._observations)
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        return (self._observations.copy(), self._rewards.copy(), self._terminations.copy(),
                self._truncations.copy(), infos)

    def close_extras(self, **kwargs: Any) -> None:
        for env in getattr(self, "envs", ()):  # () when __init__ refused its arguments
            env.close()
