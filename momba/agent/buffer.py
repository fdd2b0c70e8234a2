"""Uniform replay buffer of raw transitions, in host memory (NumPy).

It stores raw observations and raw reward vectors (SPEC §2 step 3);
normalisation happens inside the jitted update with the current statistics.
Sampling draws ``utd × batch_size`` indices at once from the buffer's own
``numpy.random.Generator``, whose state is part of a checkpoint.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from momba.agent.agent import Batch

_FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "preference")


class ReplayBuffer:
    """Ring buffer of ``capacity`` transitions.

    Args:
        capacity: maximum number of transitions kept.
        obs_dim: observation size.
        action_dim: action size.
        reward_dim: number of objectives.
        seed: seed of the sampling generator.
    """

    def __init__(self, capacity: int, obs_dim: int, action_dim: int, reward_dim: int, seed: int):
        self.capacity = int(capacity)
        shapes = {
            "obs": (obs_dim,),
            "action": (action_dim,),
            "reward": (reward_dim,),
            "next_obs": (obs_dim,),
            "terminated": (),
            "preference": (reward_dim,),
        }
        self.data = {k: np.zeros((self.capacity, *s), np.float32) for k, s in shapes.items()}
        self.size = 0
        self.cursor = 0
        self.rng = np.random.Generator(np.random.PCG64(seed))

    def add(self, obs, action, reward, next_obs, terminated, preference) -> None:
        """Store one transition (arrays of the shapes given at construction)."""
        i = self.cursor
        d = self.data
        d["obs"][i] = obs
        d["action"][i] = action
        d["reward"][i] = reward
        d["next_obs"][i] = next_obs
        d["terminated"][i] = float(terminated)
        d["preference"][i] = preference
        self.cursor = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, utd: int, batch_size: int) -> Batch:
        """``utd`` independent uniform batches, stacked: each field ``(utd, batch_size, ...)``."""
        idx = self.rng.integers(0, self.size, size=(utd, batch_size))
        return Batch(*(self.data[k][idx] for k in _FIELDS))

    # ------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict[str, Any]:
        """Arrays (filled part only) and scalars needed to restore the buffer exactly."""
        arrays = {f"buffer/{k}": v[: self.size] for k, v in self.data.items()}
        meta = {"size": self.size, "cursor": self.cursor, "rng": self.rng.bit_generator.state}
        return {"arrays": arrays, "meta": meta}

    def load_state_dict(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict`."""
        size = int(meta["size"])
        for k in _FIELDS:
            src = arrays[f"buffer/{k}"]
            if src.shape[0] != size or src.shape[1:] != self.data[k].shape[1:]:
                raise ValueError(
                    f"checkpoint buffer field {k} has shape {src.shape}; allowed: "
                    f"({size}, *{self.data[k].shape[1:]})"
                )
            self.data[k][:size] = src
        self.size, self.cursor = size, int(meta["cursor"])
        self.rng.bit_generator.state = meta["rng"]
