"""Batched environments: equality with single envs, running-mask semantics, thread independence."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from momba.envs import (
    GymnasiumBatchedEnv,
    MujocoBatchedEnv,
    make_batched_env,
    make_env,
)


def _compare_with_single_envs(env_id: str, seeds: list[int], steps: int, num_threads: int) -> int:
    """Step a batched env and len(seeds) single envs in lockstep; return #episodes that ended."""
    batched = make_batched_env(env_id, len(seeds), num_threads=num_threads)
    singles = [make_env(env_id) for _ in seeds]
    obs = batched.reset(seeds)
    assert obs.shape == (len(seeds), batched.obs_dim) and obs.dtype == np.float64
    for i, (env, seed) in enumerate(zip(singles, seeds, strict=True)):
        single_obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[i], single_obs)
    assert batched.running.all()

    rng = np.random.default_rng(0)
    alive = np.ones(len(seeds), dtype=bool)
    last_obs = obs.copy()
    for _ in range(steps):
        actions = rng.uniform(-1.5, 1.5, (len(seeds), batched.act_dim)) * batched.action_high
        obs, rewards, terminated, truncated = batched.step(actions)
        assert rewards.dtype == np.float32 and rewards.shape == (len(seeds), batched.reward_dim)
        for i, env in enumerate(singles):
            if not alive[i]:
                # Stopped envs are not stepped: zero reward, no flags, observation unchanged.
                np.testing.assert_array_equal(rewards[i], 0.0)
                assert not terminated[i] and not truncated[i]
                np.testing.assert_array_equal(obs[i], last_obs[i])
                continue
            action = np.clip(actions[i], batched.action_low, batched.action_high)
            s_obs, s_reward, s_term, s_trunc, _ = env.step(action)
            np.testing.assert_array_equal(obs[i], s_obs)  # bit-identical
            np.testing.assert_array_equal(rewards[i], s_reward)
            assert (terminated[i], truncated[i]) == (s_term, s_trunc)
            if s_term or s_trunc:
                alive[i] = False
        np.testing.assert_array_equal(batched.running, alive)
        last_obs = obs.copy()
    batched.close()
    for env in singles:
        env.close()
    return int((~alive).sum())


@pytest.mark.parametrize("env_id", ["momba/Hopper-v4", "momba/Ant-v4"])
def test_mujoco_batched_equals_single_envs(env_id: str) -> None:
    ended = _compare_with_single_envs(env_id, [0, 1, 2, 17, 99], steps=100, num_threads=2)
    if env_id == "momba/Hopper-v4":
        assert ended > 0  # random actions topple the Hopper: the running mask is exercised


def test_gymnasium_batched_equals_single_envs() -> None:
    env = make_batched_env("mo-hopper-v5", 2)
    assert isinstance(env, GymnasiumBatchedEnv)
    assert env.max_episode_steps == 1000 and env.reward_dim == 3
    env.close()
    _compare_with_single_envs("mo-hopper-v5", [3, 4, 5], steps=100, num_threads=1)


@pytest.mark.filterwarnings("ignore:.*precision lowered:UserWarning")
def test_dispatch_and_errors() -> None:
    env = make_batched_env("momba/Hopper-v3", 3, num_threads=2)
    assert isinstance(env, MujocoBatchedEnv)
    assert (env.obs_dim, env.act_dim, env.reward_dim) == (11, 3, 3)
    np.testing.assert_array_equal(env.action_high, [2.0, 2.0, 4.0])
    np.testing.assert_array_equal(env.action_low, [-2.0, -2.0, -4.0])
    assert env.max_episode_steps == 500
    with pytest.raises(ValueError):
        env.reset([1, 2])
    env.reset([1, 2, 3])
    with pytest.raises(ValueError):
        env.step(np.zeros((2, 3)))
    env.close()
    env.close()
    assert make_batched_env("momba/Humanoid-v4", 1).max_episode_steps == 1000
    with pytest.raises(ValueError):
        make_batched_env("momba/NoSuchEnv-v0", 2)
    with pytest.raises(ValueError):
        make_batched_env("deep-sea-treasure-v0", 2)


def test_running_mask_stops_terminated_envs() -> None:
    env = MujocoBatchedEnv("Hopper", 3, num_threads=2)
    env.reset([0, 1, 2])
    env.datas[1].qpos[2] = 0.6  # torso angle beyond 0.2: env 1 terminates at the first step
    obs, rewards, terminated, truncated = env.step(np.zeros((3, 3)))
    np.testing.assert_array_equal(terminated, [False, True, False])
    np.testing.assert_array_equal(env.running, [True, False, True])
    time_1, obs_1 = env.datas[1].time, obs[1].copy()
    for _ in range(5):
        obs, rewards, terminated, truncated = env.step(np.ones((3, 3)))
        assert env.datas[1].time == time_1  # not stepped again
        np.testing.assert_array_equal(rewards[1], 0.0)
        assert not terminated[1] and not truncated[1]
        np.testing.assert_array_equal(obs[1], obs_1)
    assert env.datas[0].time > time_1
    np.testing.assert_array_equal(env.elapsed, [6, 1, 6])
    env.reset([0, 1, 2])
    assert env.running.all() and not env.elapsed.any()
    env.close()


def test_truncation_at_time_limit() -> None:
    env = MujocoBatchedEnv("Swimmer", 2, num_threads=2)
    env.reset([0, 1])
    for t in range(1, 501):
        _, _, terminated, truncated = env.step(np.zeros((2, 2)))
        assert not terminated.any()
        assert truncated.all() == (t == 500) and truncated.any() == (t == 500)
    assert not env.running.any()
    _, rewards, terminated, truncated = env.step(np.zeros((2, 2)))
    assert not rewards.any() and not terminated.any() and not truncated.any()
    env.close()
    single = gym.make("momba/Swimmer-v4")
    assert single.spec.max_episode_steps == env.max_episode_steps == 500
    single.close()


def test_results_independent_of_num_threads() -> None:
    seeds = list(range(7))
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1.2, 1.2, (40, 7, 8))
    results = []
    for num_threads in (1, 2, 3):
        env = MujocoBatchedEnv("Ant", 7, num_threads=num_threads)
        trace = [env.reset(seeds)]
        for a in actions:
            trace.extend(env.step(a))
        env.close()
        results.append(trace)
    for other in results[1:]:
        for x, y in zip(results[0], other, strict=True):
            np.testing.assert_array_equal(x, y)
