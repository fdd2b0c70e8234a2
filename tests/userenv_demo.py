"""A user's own multi-objective env, registered at import (``userenv_demo:momba-test/Point-v0``).

Deliberately unlike momba's tasks: a ``(2, 3)`` observation (flattened to 6 by momba), a
2-D action in ``[-2, 2]``, three objectives, 25-step episodes, a ``scale`` keyword argument
that multiplies the reward (so a test can tell whether ``env_kwargs`` reached the env), and
``rgb_array`` rendering without ``width``/``height`` arguments. Pure NumPy: fast anywhere.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

ENV_ID = "momba-test/Point-v0"


class PointEnv(gym.Env):
    """A point pushed on a plane; objectives: x progress, y progress, minus effort."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scale: float = 1.0, render_mode: str | None = None):
        self.scale = float(scale)
        self.render_mode = render_mode
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2, 3), dtype=np.float64)
        self.action_space = spaces.Box(-2.0, 2.0, shape=(2,), dtype=np.float32)
        self.reward_space = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float32)
        self.reward_dim = 3
        self._pos = np.zeros(2)
        self._vel = np.zeros(2)

    def _obs(self) -> np.ndarray:
        return np.stack([np.r_[self._pos, 1.0], np.r_[self._vel, -1.0]])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._pos = self.np_random.uniform(-0.1, 0.1, size=2)
        self._vel = np.zeros(2)
        return self._obs(), {}

    def step(self, action):
        a = np.clip(np.asarray(action, np.float64), -2.0, 2.0)
        before = self._pos.copy()
        self._vel = 0.8 * self._vel + 0.1 * a
        self._pos = self._pos + self._vel
        progress = self._pos - before
        reward = self.scale * np.r_[progress, -0.01 * float(a @ a)].astype(np.float32)
        return self._obs(), reward, bool(np.abs(self._pos).max() > 5.0), False, {}

    def render(self):
        frame = np.full((32, 32, 3), 40, np.uint8)
        i, j = (np.clip(self._pos, -1.0, 1.0) * 14 + 16).astype(int)
        frame[max(j - 2, 0) : j + 2, max(i - 2, 0) : i + 2] = 255
        return frame


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point=PointEnv, max_episode_steps=25)
