"""q2p_gym.vector: the one-process vector env (make_vec's vector_entry_point). The same episodes as
N single envs in Gymnasium's SyncVectorEnv, bit for bit, through an episode's end and its autoreset
(NEXT_STEP and SAME_STEP); the batched spaces; seeding s + i; reset_mask; bad inputs."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space
from q2p_gym.vector import Q2pVectorEnv

from q2p_gym import actions

HEADING = "q2p/X8HeadingAltitude-v0"
N = 2
EPISODE_S = 0.3  # 3 steps of 0.1 s: an episode ends (time) and autoresets within a few steps
N_STEPS = 8
TRIM = actions.from_controls([0.0, 0.07, 0.12, 0.0])


# Built once for the module: each sub-env's first reset builds its MPC (seconds).
@pytest.fixture(scope="module")
def vec():
    env = gymnasium.make_vec(HEADING, num_envs=N, vectorization_mode="vector_entry_point", episode_s=EPISODE_S)
    yield env
    env.close()


@pytest.fixture(scope="module")
def sync():
    env = SyncVectorEnv([lambda: gymnasium.make(HEADING, episode_s=EPISODE_S) for _ in range(N)])
    yield env
    env.close()


def _actions(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(TRIM + rng.uniform(-0.3, 0.3, (N_STEPS, N, 4)), -1, 1).astype(np.float32)


def _run(env, seed: int, seq) -> list:
    out = [env.reset(seed=seed)]
    out += [env.step(a) for a in seq]
    return out


def _assert_same(ours, theirs) -> None:
    assert len(ours) == len(theirs)
    for k, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        assert len(a) == len(b)
        for j, (x, y) in enumerate(zip(a, b, strict=True)):
            assert data_equivalence(x, y, exact=True), f"step {k}, item {j}: {x!r} != {y!r}"


def test_make_vec_gives_the_one_process_vector_env_with_the_batched_single_spaces(vec):
    assert isinstance(vec.unwrapped, Q2pVectorEnv) and vec.num_envs == N
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    lone = gymnasium.make(HEADING, episode_s=EPISODE_S)  # its loop is built at a reset: never here
    try:
        assert vec.single_observation_space == lone.observation_space
        assert vec.single_action_space == lone.action_space
        assert vec.observation_space == batch_space(lone.observation_space, N)
        assert vec.action_space == batch_space(lone.action_space, N)
    finally:
        lone.close()
    assert [e.episode_s for e in vec.unwrapped.envs] == [EPISODE_S] * N  # make_vec's kwargs reach each env


def test_make_vec_defaults_to_it_and_sync_and_async_stay_available():
    # Constructing builds no loop (each env's first reset does): cheap.
    default = gymnasium.make_vec(HEADING, num_envs=2)
    sync_env = gymnasium.make_vec(HEADING, num_envs=2, vectorization_mode="sync")
    try:
        assert isinstance(default.unwrapped, Q2pVectorEnv)
        assert isinstance(sync_env, SyncVectorEnv)
    finally:
        default.close()
        sync_env.close()


def test_each_copy_is_the_single_env_of_seed_s_plus_i_through_an_episode_end_and_its_autoreset(vec, sync):
    seq = _actions(1)
    ours, theirs = _run(vec, 5, seq), _run(sync, 5, seq)
    assert vec.unwrapped.np_random_seed == (5, 6)
    _assert_same(ours, theirs)
    # The run holds an episode's end and NEXT_STEP's reset step: reward 0, not done, the clock at 0.
    truncations = np.array([s[3] for s in ours[1:]])
    ends = np.flatnonzero(truncations.all(axis=1))
    assert ends.size and ends[0] + 1 < N_STEPS
    after = ours[1 + ends[0] + 1]
    assert np.all(after[1] == 0.0) and not after[2].any() and not after[3].any()
    assert np.all(after[4]["t_s"] == 0.0) and after[4]["_t_s"].all()
    assert not np.array_equal(after[0], ours[1 + ends[0]][0])
    # Every step's observations lie in the batched space; rewards and flags are arrays of N.
    for obs, reward, term, trunc, _info in ours[1:]:
        assert vec.observation_space.contains(obs)
        assert reward.shape == term.shape == trunc.shape == (N,) and term.dtype == trunc.dtype == np.bool_


def test_same_step_autoreset_matches_gymnasium_too(vec, sync):
    vec.unwrapped.autoreset_mode = sync.autoreset_mode = AutoresetMode.SAME_STEP
    try:
        seq = _actions(2)
        ours, theirs = _run(vec, 11, seq), _run(sync, 11, seq)
    finally:
        vec.unwrapped.autoreset_mode = sync.autoreset_mode = AutoresetMode.NEXT_STEP
    _assert_same(ours, theirs)
    ended = [s for s in ours[1:] if s[3].any()]
    assert ended and "final_obs" in ended[0][4] and ended[0][4]["_final_obs"].any()


def test_a_different_seed_gives_other_episodes_and_the_copies_differ(vec):
    a, _ = vec.reset(seed=0)
    b, _ = vec.reset(seed=1)
    assert not np.array_equal(a[0], a[1])  # copies seeded 0 and 1
    assert np.array_equal(a[1], b[0])  # env 1 of seed 0 is env 0 of seed 1


def test_reset_mask_resets_only_the_masked_envs(vec):
    obs, _ = vec.reset(seed=3)
    vec.step(np.tile(TRIM, (N, 1)).astype(np.float32))
    t_before = [e.unwrapped.t_s for e in vec.unwrapped.envs]
    obs2, infos = vec.reset(seed=3, options={"reset_mask": np.array([False, True])})
    assert infos["_t_s"].tolist() == [False, True]
    assert np.array_equal(obs2[1], obs[1])  # env 1 again from seed 3 + 1
    assert vec.unwrapped.envs[0].t_s == t_before[0] > 0


def test_the_sub_envs_pass_gymnasiums_checker(vec):
    # Gymnasium has no checker of vector envs: each sub-env (the single env's code) is checked.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(vec.unwrapped.envs[0], skip_render_check=True)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="core"):
        Q2pVectorEnv(num_envs=2, backend="ros")
    with pytest.raises(ValueError, match="num_envs"):
        Q2pVectorEnv(num_envs=0)


def test_actions_of_the_wrong_shape_are_refused(vec):
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((N + 1, 4), dtype=np.float32))
