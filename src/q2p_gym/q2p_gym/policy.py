"""A trained policy flying the X8 outside the env (no ROS, no torch): ONNX inference on the env's
observation, the env's action schedule.

    policy = OnnxPolicy("runs/train/<run>/policy.onnx")    # onnxruntime, one CPU thread
    action = policy.act(obs)                                  # the env's observation -> (4,) or (H, 4)
    pilot = PolicyPilot.from_policy(policy, targets, tick_s=0.02, horizon_s=1.0)
    offsets_s, values = pilot.window(t0_s, horizon_s, x_ned)  # a scenario's interface (scenarios.py)

The ONNX file carries the env it was trained in (metadata "q2p_env", JSON: task, task_kwargs,
episode_s, action_period_s, action_horizon, obs_names): the pilot rebuilds that task and checks
that its observation names are the model's, so a model trained on another observation is refused.

PolicyPilot is the env seen from the loop (the policy_node's core, and a policy for
q2p_bringup.mimicry_loop): at the first tick and every action_period_s after it, it builds the
observation from the X8's odometry of that tick (tasks.observation, the env's builder), asks the
model, and holds the action for the period exactly as Q2pEnv.step does (actions.window_at at each
tick of it); it also scores the task as the env would (rewards, terminated), per decision.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import actions, tasks

METADATA_KEY = "q2p_env"


class PolicyError(ValueError):
    """An ONNX policy that cannot fly this env (missing file, wrong shapes, another observation)."""


def env_metadata(env) -> dict:
    """What an exported policy must carry of the env it was trained in (env: a Q2pEnv, unwrapped)."""
    return {
        "task": env.task.name,
        "task_kwargs": dict(getattr(env, "task_kwargs", {}) or {}),
        "episode_s": float(env.episode_s),
        "action_period_s": float(env.action_period_s),
        "action_horizon": int(env.action_horizon),
        "obs_names": list(env.obs_names),
    }


class OnnxPolicy:
    def __init__(self, path):
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise PolicyError(f"policy {str(self.path)!r}: no such file")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1  # a small MLP: one thread, no spinning pool beside the loop
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own types for a file that is no model
            raise PolicyError(f"policy {str(self.path)!r}: not a loadable ONNX model: {exc}") from exc
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1 or len(outputs) < 1:
            raise PolicyError(f"policy {self.path}: expected one input (obs) and an output (action)")
        self.input_name, self.output_name = inputs[0].name, outputs[0].name
        meta = self.session.get_modelmeta().custom_metadata_map
        if METADATA_KEY not in meta:
            raise PolicyError(f"policy {self.path}: no '{METADATA_KEY}' metadata (export it with q2p_gym.onnx_export)")
        self.env = json.loads(meta[METADATA_KEY])
        self.n_obs = len(self.env["obs_names"])
        shape = inputs[0].shape
        if len(shape) != 2 or shape[1] != self.n_obs:
            raise PolicyError(f"policy {self.path}: input shape {shape}, the metadata names {self.n_obs} observations")
        self.action_shape = (4,) if int(self.env["action_horizon"]) == 1 else (int(self.env["action_horizon"]), 4)

    def act(self, obs) -> np.ndarray:
        """The deterministic action for one observation (float64, in [-1, 1])."""
        x = np.asarray(obs, dtype=np.float32).reshape(1, -1)
        if x.shape[1] != self.n_obs or not np.all(np.isfinite(x)):
            raise PolicyError(f"observation of {x.shape[1]} values (finite: {bool(np.all(np.isfinite(x)))}): "
                              f"the policy takes {self.n_obs} finite values")
        out = self.session.run([self.output_name], {self.input_name: x})[0]
        return np.asarray(out, dtype=float).reshape(self.action_shape)


@dataclass
class Decision:
    t_s: float
    obs: np.ndarray
    action: np.ndarray
    reward: float  # of the period that ended here (nan at the first decision)
    terminated: bool


@dataclass
class PolicyPilot:
    """The env's schedule around a policy: act(obs) every n ticks, held between (see the module)."""

    act: object  # obs -> action ((4,) or (H, 4))
    task: object
    episode: tasks.Episode
    episode_s: float
    action_period_s: float
    tick_s: float
    action_horizon: int = 1
    needs_state = True
    decisions: list = field(default_factory=list)

    def __post_init__(self):
        n = int(round(self.action_period_s / self.tick_s))
        if n < 1 or abs(n * self.tick_s - self.action_period_s) > 1e-9:
            raise PolicyError(f"action_period_s = {self.action_period_s} is not a whole number of ticks of {self.tick_s} s")
        self.n_ticks = n
        self._controls = None
        self._k_decided = 0
        self._x_prev = None

    @classmethod
    def from_policy(cls, policy: OnnxPolicy, targets: dict, tick_s: float, spawn: tasks.Spawn | None = None):
        """targets: the task's (HeadingAltitude: heading_rad, altitude_m; Waypoints:
        waypoints_enu_m, index 0)."""
        meta = policy.env
        if meta["task"] not in tasks.TASKS:
            raise PolicyError(f"policy {policy.path}: task {meta['task']!r} is not one of {sorted(tasks.TASKS)}")
        task = tasks.TASKS[meta["task"]](**meta.get("task_kwargs", {}))
        names = list(tasks.OBS_COMMON + task.obs_names)
        if names != list(meta["obs_names"]):
            raise PolicyError(f"policy {policy.path}: trained on the observation {meta['obs_names']}, this env's is {names}")
        episode = tasks.Episode(spawn or tasks.Spawn((0.0, 0.0, 0.0), 0.0, 0.0), dict(targets))
        return cls(policy.act, task, episode, float(meta["episode_s"]), float(meta["action_period_s"]), float(tick_s),
                   int(meta["action_horizon"]))

    def window(self, t0_s: float, horizon_s: float, x_ned=None):
        """(offsets_s, values) at t0_s (seconds since the first tick) from the X8's odometry x_ned
        of that tick."""
        k = int(round(t0_s / self.tick_s))
        if self._controls is None or k - self._k_decided >= self.n_ticks:
            if x_ned is None:
                raise PolicyError("the policy needs the X8's odometry of the tick")
            self._decide(k, np.asarray(x_ned, dtype=float), horizon_s)
        elapsed_s = (k - self._k_decided) * self.tick_s
        return actions.window_at(self._controls, self._offsets, elapsed_s, horizon_s)

    def _decide(self, k: int, x: np.ndarray, horizon_s: float) -> None:
        reward, terminated = float("nan"), False
        if self._x_prev is not None:
            reward, terminated, _info = self.task.step(self._x_prev, x, self.episode)
        time_left = max(0.0, 1.0 - k * self.tick_s / self.episode_s)
        obs = tasks.observation(self.task, x, self.episode, time_left)
        a = np.asarray(self.act(obs), dtype=float).reshape(self.action_horizon, 4)
        self._controls = actions.to_controls(a)
        self._offsets = actions.action_offsets_s(horizon_s, self.action_horizon)
        self._k_decided, self._x_prev = k, x
        self.decisions.append(Decision(k * self.tick_s, obs, a, float(reward), bool(terminated)))

    def task_return(self) -> float:
        """The rewards up to the decision whose step ended the task (terminated), as the env's
        episode counts them; the aircraft flies on after it, its rewards not counted."""
        total = 0.0
        for d in self.decisions:
            total += 0.0 if np.isnan(d.reward) else d.reward
            if d.terminated:
                break
        return float(total)
