"""Uniform replay buffer of raw transitions, in host memory (NumPy).

It stores raw observations and raw reward vectors (SPEC §2 step 3);
normalisation happens inside the jitted update with the current statistics.
Sampling draws ``utd × batch_size`` indices at once from the buffer's own
``numpy.random.Generator``, whose state is part of a checkpoint.

Each observation is stored once. Row ``i`` holds the observation acted on at
that step; its next observation is row ``i + 1``'s observation, except where
the next row does not continue it (the episode ended, truncated or terminated,
and the next row starts a new one): that final observation is kept in a small
side table. Which case applies is decided by comparing the two arrays bit for
bit when the next row arrives, so a sampled ``next_obs`` is always exactly the
array that was added, and bootstrapping from truncated episodes stays exact.
Memory per transition is about half that of storing ``next_obs`` as a second
full array (``bench/buffer.py`` measures it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from momba.agent.agent import Batch


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two float32 arrays are identical bit for bit (``-0.0 != 0.0``, NaN == NaN)."""
    return bool(np.array_equal(a.view(np.uint32), b.view(np.uint32)))


class ReplayBuffer:
    """Ring buffer of ``capacity`` transitions that stores each observation once.

    Args:
        capacity: maximum number of transitions kept.
        obs_dim: observation size.
        action_dim: action size.
        reward_dim: number of objectives.
        seed: seed of the sampling generator.
    """

    def __init__(self, capacity: int, obs_dim: int, action_dim: int, reward_dim: int, seed: int):
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        shapes = {
            "action": (action_dim,),
            "reward": (reward_dim,),
            "terminated": (),
            "preference": (reward_dim,),
        }
        self.obs = np.zeros((self.capacity, self.obs_dim), np.float32)
        self.data = {k: np.zeros((self.capacity, *s), np.float32) for k, s in shapes.items()}
        self._reset_links()
        self.size = 0
        self.cursor = 0
        self.rng = np.random.Generator(np.random.PCG64(seed))

    def _reset_links(self) -> None:
        """Empty the next-observation links (see the module docstring)."""
        # next observation of row i: obs[(i + 1) % capacity] when final_slot[i] < 0, else
        # finals[final_slot[i]]; the newest row's is `pending` until the next row arrives
        self.final_slot = np.full(self.capacity, -1, np.int64)
        self.finals = np.zeros((8, self.obs_dim), np.float32)
        self._free: list[int] = list(range(7, -1, -1))
        self.pending = np.zeros(self.obs_dim, np.float32)

    # ---------------------------------------------------------------- adding
    @property
    def newest(self) -> int:
        """Row of the latest transition (``-1`` when empty)."""
        return (self.cursor - 1) % self.capacity if self.size else -1

    def _store_final(self, row: int, obs: np.ndarray) -> None:
        if not self._free:  # grow the side table (amortised doubling)
            n = len(self.finals)
            self.finals = np.concatenate([self.finals, np.zeros_like(self.finals)])
            self._free = list(range(2 * n - 1, n - 1, -1))
        slot = self._free.pop()
        self.finals[slot] = obs
        self.final_slot[row] = slot

    def _release(self, row: int) -> None:
        slot = int(self.final_slot[row])
        if slot >= 0:
            self._free.append(slot)
            self.final_slot[row] = -1

    def add(self, obs, action, reward, next_obs, terminated, preference) -> None:
        """Store one transition (arrays of the shapes given at construction)."""
        obs = np.asarray(obs, np.float32)
        if self.size:  # link the previous row to this one, or keep its final observation
            prev = self.newest
            if not _same_bits(self.pending, obs):
                self._store_final(prev, self.pending)
        i = self.cursor
        self._release(i)  # the oldest row is overwritten; nothing points at it any more
        self.obs[i] = obs
        d = self.data
        d["action"][i] = action
        d["reward"][i] = reward
        d["terminated"][i] = float(terminated)
        d["preference"][i] = preference
        self.pending[:] = next_obs
        self.cursor = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    # -------------------------------------------------------------- sampling
    def next_obs(self, idx: np.ndarray) -> np.ndarray:
        """The next observations of rows ``idx`` (any shape), ``(*idx.shape, obs_dim)``."""
        out = self.obs[(idx + 1) % self.capacity]
        slots = self.final_slot[idx]
        ended = slots >= 0
        if ended.any():
            out[ended] = self.finals[slots[ended]]
        latest = idx == self.newest
        if latest.any():
            out[latest] = self.pending
        return out

    def sample(self, utd: int, batch_size: int) -> Batch:
        """``utd`` independent uniform batches, stacked: each field ``(utd, batch_size, ...)``."""
        idx = self.rng.integers(0, self.size, size=(utd, batch_size))
        d = self.data
        return Batch(
            obs=self.obs[idx],
            action=d["action"][idx],
            reward=d["reward"][idx],
            next_obs=self.next_obs(idx),
            terminated=d["terminated"][idx],
            preference=d["preference"][idx],
        )

    @property
    def nbytes(self) -> int:
        """Bytes held by the buffer's arrays (the side table at its current size)."""
        arrays = [self.obs, self.final_slot, self.finals, self.pending, *self.data.values()]
        return int(sum(a.nbytes for a in arrays))

    # ------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict[str, Any]:
        """Arrays (filled part only) and scalars needed to restore the buffer exactly.

        The arrays are the checkpoint layout of format 1: one row per transition with
        ``obs`` and ``next_obs`` written out in full.
        """
        rows = np.arange(self.size)
        arrays = {
            "buffer/obs": self.obs[: self.size],
            "buffer/action": self.data["action"][: self.size],
            "buffer/reward": self.data["reward"][: self.size],
            "buffer/next_obs": self.next_obs(rows),
            "buffer/terminated": self.data["terminated"][: self.size],
            "buffer/preference": self.data["preference"][: self.size],
        }
        meta = {"size": self.size, "cursor": self.cursor, "rng": self.rng.bit_generator.state}
        return {"arrays": arrays, "meta": meta}

    def load_state_dict(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict`."""
        size, cursor = int(meta["size"]), int(meta["cursor"])
        shapes = {"obs": (self.obs_dim,), "next_obs": (self.obs_dim,)}
        shapes |= {k: v.shape[1:] for k, v in self.data.items()}
        for k, shape in shapes.items():
            src = arrays[f"buffer/{k}"]
            if src.shape != (size, *shape):
                raise ValueError(
                    f"checkpoint buffer field {k} has shape {src.shape}; allowed: "
                    f"({size}, *{shape})"
                )
        self._reset_links()
        for k in self.data:
            self.data[k][:size] = arrays[f"buffer/{k}"]
        self.obs[:size] = arrays["buffer/obs"]
        self.size, self.cursor = size, cursor
        if size:
            next_obs = np.asarray(arrays["buffer/next_obs"], np.float32)
            rows = np.arange(size)
            follows = self.obs[(rows + 1) % self.capacity]
            ended = np.any(next_obs.view(np.uint32) != follows.view(np.uint32), axis=-1)
            newest = self.newest
            ended[newest] = False
            self.pending[:] = next_obs[newest]
            for row in np.flatnonzero(ended):
                self._store_final(int(row), next_obs[row])
        self.rng.bit_generator.state = meta["rng"]
