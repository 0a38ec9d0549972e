"""q2p_gym: Gymnasium environments over the mimicry loop (q2p_gym.env). Importing it registers
    q2p/X8HeadingAltitude-v0   heading and altitude hold to random targets
    q2p/X8Waypoints-v0         waypoints in a geofenced box at low altitude
each taking backend="core" (default, no ROS) or "ros" (the lock-step graph) and the other
Q2pEnv options as gymnasium.make keyword arguments, and gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point") for N core envs in this process (q2p_gym.vector). The core
modules import no ROS."""

from gymnasium.envs.registration import register, registry

ENV_IDS = {
    "q2p/X8HeadingAltitude-v0": {"task": "heading_altitude", "episode_s": 30.0},
    "q2p/X8Waypoints-v0": {"task": "waypoints", "episode_s": 60.0},
}

# The env id of each task (scripts/train_policy.py, scripts/eval_policy.py).
TASK_ENV_IDS = {kwargs["task"]: env_id for env_id, kwargs in ENV_IDS.items()}

for _env_id, _kwargs in ENV_IDS.items():
    if _env_id not in registry:
        # No TimeLimit wrapper: the env truncates at episode_s itself (sim time, not a step count).
        # vector_entry_point: gymnasium.make_vec(..., vectorization_mode="vector_entry_point") gives N
        # envs stepped in this process (q2p_gym.vector).
        register(id=_env_id, entry_point="q2p_gym.env:Q2pEnv", vector_entry_point="q2p_gym.vector:Q2pVectorEnv",
                 kwargs=dict(_kwargs), disable_env_checker=False)
