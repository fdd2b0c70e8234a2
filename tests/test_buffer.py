"""The replay buffer stores each observation once and samples what a two-copy buffer does."""

import numpy as np
import pytest

from momba.agent import ReplayBuffer
from momba.envs import make_env

FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "preference")


class TwoCopyBuffer:
    """The previous layout, as a reference: obs and next_obs as two full float32 arrays."""

    def __init__(self, capacity, obs_dim, action_dim, reward_dim, seed):
        dims = dict(obs=obs_dim, action=action_dim, reward=reward_dim, next_obs=obs_dim)
        dims |= dict(terminated=None, preference=reward_dim)
        self.data = {
            k: np.zeros((capacity,) + ((n,) if n else ()), np.float32) for k, n in dims.items()
        }
        self.capacity, self.size, self.cursor = capacity, 0, 0
        self.rng = np.random.Generator(np.random.PCG64(seed))

    def add(self, *values):
        for k, v in zip(FIELDS, values, strict=True):
            self.data[k][self.cursor] = v
        self.cursor = (self.cursor + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, utd, batch_size):
        idx = self.rng.integers(0, self.size, size=(utd, batch_size))
        return [self.data[k][idx] for k in FIELDS]


def recorded_transitions(n: int, seed: int = 0):
    """Real Hopper transitions with random actions: many short episodes (terminations) and,
    with max_episode_steps=25, truncations whose final observation must be kept."""
    env = make_env("momba/Hopper-v4", max_episode_steps=25)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out, ends = [], {"terminated": 0, "truncated": 0}
    for _ in range(n):
        scale = 1.0 if rng.uniform() < 0.5 else 0.05  # small actions: episodes that last
        action = scale * rng.uniform(env.action_space.low, env.action_space.high)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        pref = rng.dirichlet(np.ones(2))
        out.append((obs, action, reward, next_obs, terminated, pref))
        obs = next_obs
        if terminated or truncated:
            ends["terminated" if terminated else "truncated"] += 1
            obs, _ = env.reset(seed=int(rng.integers(2**31)))
    env.close()
    assert ends["terminated"] > 5 and ends["truncated"] > 5, ends
    return out


@pytest.mark.parametrize("capacity", [1000, 137])  # 137 < 600 transitions: the ring wraps
def test_samples_equal_the_two_copy_buffer(capacity):
    transitions = recorded_transitions(600)
    ours, reference = ReplayBuffer(capacity, 11, 3, 2, seed=5), TwoCopyBuffer(capacity, 11, 3, 2, 5)
    for k, t in enumerate(transitions, start=1):
        ours.add(*t)
        reference.add(*t)
        if k % 50 == 0 or k in (1, 2, 3, capacity, capacity + 1):
            mine, theirs = ours.sample(2, 64), reference.sample(2, 64)
            for name, a, b in zip(FIELDS, mine, theirs, strict=True):
                np.testing.assert_array_equal(a, b, err_msg=f"{name} after {k} adds")
    # every row's next observation, not only sampled ones (the newest is still pending)
    rows = np.arange(ours.size)
    np.testing.assert_array_equal(ours.next_obs(rows), reference.data["next_obs"][: ours.size])


def test_rows_round_trip_restores_links_exactly():
    """What a checkpoint stores (segments of rows, counters) restores every link."""
    transitions = recorded_transitions(300, seed=1)
    full = ReplayBuffer(128, 11, 3, 2, seed=2)
    for t in transitions:
        full.add(*t)
    positions = full.positions(128)  # oldest first: the ring has wrapped
    assert positions[0] == full.cursor and positions[-1] == full.newest
    restored = ReplayBuffer(128, 11, 3, 2, seed=99)
    restored.clear()
    previous = None
    for start in range(0, 128, 50):  # segments of 50 rows, the last one shorter
        segment = full.rows(positions[start : start + 50])
        assert len(segment["ended"]) == len(segment["final_obs"])
        restored.put_rows(positions[start : start + 50], segment)
        if previous is not None:
            restored.join(*previous)
        previous = (int(positions[min(start + 50, 128) - 1]), segment["last_next_obs"])
    restored.set_counters(**full.counters(), pending=previous[1])
    assert restored.added == 300 and (restored.size, restored.cursor) == (128, 300 % 128)
    rows = np.arange(128)
    np.testing.assert_array_equal(full.next_obs(rows), restored.next_obs(rows))
    for t in transitions[:57]:  # keep adding after the restore: links must continue
        full.add(*t)
        restored.add(*t)
    for a, b in zip(full.sample(3, 50), restored.sample(3, 50), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(full.next_obs(rows), restored.next_obs(rows))


def test_negative_zero_and_nan_are_kept_bit_for_bit():
    buf = ReplayBuffer(8, 2, 1, 2, seed=0)
    a = np.array([0.0, 1.0], np.float32)
    b = np.array([-0.0, np.nan], np.float32)  # == a in value for the first entry, NaN in the second
    buf.add(a, [0.0], [0, 0], b, False, [0.5, 0.5])
    buf.add(a, [0.0], [0, 0], a, False, [0.5, 0.5])  # a new episode: next_obs of row 0 was b
    got = buf.next_obs(np.array([0]))[0]
    np.testing.assert_array_equal(got.view(np.uint32), b.view(np.uint32))


def test_memory_per_transition_is_about_half():
    obs_dim, capacity = 376, 10_000  # Humanoid-sized observations
    ours = ReplayBuffer(capacity, obs_dim, 17, 2, seed=0)
    two_copy = TwoCopyBuffer(capacity, obs_dim, 17, 2, 0)
    reference_bytes = sum(a.nbytes for a in two_copy.data.values())
    ratio = ours.nbytes / reference_bytes
    assert 0.5 < ratio < 0.56, ratio
