import dataclasses

import numpy as np
import pytest

from momba.envs import make_batched_env, make_env
from momba.evaluation import FrontEvaluation, equally_spaced_preferences, evaluate_front


def preference_policy(obs, prefs):
    """a = (ω₁, ω₁): Swimmer's energy reward is then 0.3 − 0.15·2ω₁² every step."""
    return np.repeat(prefs[:, :1], 2, axis=1)


def test_evaluator_matches_hand_computed_returns():
    prefs = equally_spaced_preferences(2, 5)
    gamma = 0.99
    front = evaluate_front(
        "momba/Swimmer-v4", preference_policy, prefs, episodes=2, seed=7, gamma=gamma
    )
    per_step = 0.3 - 0.3 * prefs[:, 0] ** 2
    np.testing.assert_allclose(front.returns[:, 1], 500 * per_step, rtol=1e-5)
    discounted = per_step * (1 - gamma**500) / (1 - gamma)
    np.testing.assert_allclose(front.discounted_returns[:, 1], discounted, rtol=1e-5)
    assert front.episode_lengths.tolist() == [[500, 500]] * 5
    assert front.episode_returns.shape == (5, 2, 2)
    np.testing.assert_allclose(front.returns, front.episode_returns.mean(axis=1))


def test_each_episode_is_the_single_env_episode_with_its_seed():
    prefs = equally_spaced_preferences(2, 3)
    k, seed = 2, 11

    def policy(obs, prefs):  # depends on the observation, so starts matter
        return np.tanh(obs[:, :3] * prefs[:, :1] - 0.5)

    front = evaluate_front("momba/Hopper-v4", policy, prefs, episodes=k, seed=seed)
    env = make_env("momba/Hopper-v4")
    for i in range(3):
        for j in range(k):
            obs, _ = env.reset(seed=seed + i * k + j)
            total, done, steps = np.zeros(2), False, 0
            while not done:
                action = policy(obs[None], prefs[i : i + 1].astype(np.float32))[0]
                obs, r, term, trunc, _ = env.step(action)
                total += r
                steps += 1
                done = term or trunc
            np.testing.assert_allclose(front.episode_returns[i, j], total, rtol=1e-6)
            assert front.episode_lengths[i, j] == steps
    assert front.episode_lengths.min() < 500  # some episodes terminate early


def test_evaluator_is_deterministic_and_thread_independent():
    def policy(obs, prefs):
        return np.sin(obs[:, :6] + prefs[:, :1])

    a = evaluate_front(
        "momba/HalfCheetah-v4", policy, num_preferences=4, episodes=1, seed=0, num_threads=1
    )
    b = evaluate_front(
        "momba/HalfCheetah-v4", policy, num_preferences=4, episodes=1, seed=0, num_threads=2
    )
    np.testing.assert_array_equal(a.episode_returns, b.episode_returns)
    c = evaluate_front("momba/HalfCheetah-v4", policy, num_preferences=4, episodes=1, seed=1)
    assert not np.array_equal(a.episode_returns, c.episode_returns)


def test_evaluator_accepts_mo_gymnasium_ids_and_three_objectives():
    front = evaluate_front(
        "mo-swimmer-v5", lambda o, w: np.zeros((len(o), 2)), num_preferences=3, episodes=1
    )
    assert front.returns.shape == (3, 2) and np.all(np.isfinite(front.returns))
    front3 = evaluate_front(
        "momba/Hopper-v3", lambda o, w: np.zeros((len(o), 3)), num_preferences=6, episodes=1
    )
    assert front3.preferences.shape == (6, 3) and front3.returns.shape == (6, 3)
    metrics = front3.metrics()
    assert metrics["hv"] > 0 and metrics["cardinality"] >= 1


def test_evaluator_reuses_a_batched_env_and_checks_its_size():
    prefs = equally_spaced_preferences(2, 3)
    with make_batched_env("momba/Swimmer-v4", 6) as env:
        first = evaluate_front(env, preference_policy, prefs, episodes=2)
        again = evaluate_front(env, preference_policy, prefs, episodes=2)
        np.testing.assert_array_equal(first.returns, again.returns)
        with pytest.raises(ValueError, match="exactly 3 preferences x 1 episodes = 3"):
            evaluate_front(env, preference_policy, prefs, episodes=1)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"episodes": 0}, "episodes=0"),
        ({"preferences": np.array([[0.2, 0.3, 0.5]])}, "length 2"),
        ({"preferences": np.array([[0.7, 0.7]])}, "summing to 1"),
        ({"gamma": 1.5}, "gamma=1.5"),
    ],
)
def test_evaluator_bad_input(kwargs, fragment):
    with pytest.raises(ValueError) as info:
        evaluate_front("momba/Swimmer-v4", preference_policy, **kwargs)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def _fields(front: FrontEvaluation) -> dict:
    return {f.name: getattr(front, f.name) for f in dataclasses.fields(front)}


@pytest.mark.parametrize("gamma", [None, 0.99])
def test_from_arrays_is_the_exact_inverse_of_to_arrays(tmp_path, gamma):
    prefs = equally_spaced_preferences(2, 3)
    front = evaluate_front(
        "momba/Swimmer-v4", preference_policy, prefs, episodes=2, seed=5, gamma=gamma
    )
    np.savez(tmp_path / "front.npz", **front.to_arrays())
    with np.load(tmp_path / "front.npz") as data:
        stored = {k: data[k] for k in data.files}
    for arrays in (front.to_arrays(), stored):  # in memory and through a file
        again = FrontEvaluation.from_arrays(arrays)
        for name, value in _fields(front).items():
            got = getattr(again, name)
            if isinstance(value, np.ndarray):
                assert got.dtype == value.dtype and got.shape == value.shape, name
                np.testing.assert_array_equal(got, value)
            else:
                assert got == value and type(got) is type(value), name
        assert again.to_arrays().keys() == arrays.keys()
        assert again.metrics() == front.metrics()
    # gamma without discounted returns round-trips too; keys stored beside it are ignored
    odd = FrontEvaluation(prefs, front.returns, front.episode_returns, front.episode_lengths)
    odd = dataclasses.replace(odd, gamma=0.5, seed=3)
    again = FrontEvaluation.from_arrays({**odd.to_arrays(), "eum_preferences": prefs})
    assert (again.gamma, again.seed, again.discounted_returns) == (0.5, 3, None)


def test_from_arrays_names_a_missing_array():
    arrays = {"preferences": np.eye(2), "returns": np.eye(2)}
    with pytest.raises(ValueError, match="front arrays lack 'episode_returns'; allowed: "):
        FrontEvaluation.from_arrays(arrays)
