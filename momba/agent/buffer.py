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
        self.added = 0  # transitions added so far (a checkpoint writes those since the last)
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
        self.added += 1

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
    #: Per-row fields of a stored chunk (:meth:`rows`), besides the kept final observations.
    ROW_FIELDS = ("obs", "action", "reward", "terminated", "preference")

    def row_shapes(self) -> dict[str, tuple[int, ...]]:
        """Shape of one row of each of :data:`ROW_FIELDS` (all float32)."""
        return {"obs": (self.obs_dim,)} | {k: v.shape[1:] for k, v in self.data.items()}

    def positions(self, count: int) -> np.ndarray:
        """Ring rows of the latest ``count`` transitions (``count <= size``), oldest first."""
        if not 0 <= count <= self.size:
            raise ValueError(f"count={count} is invalid; allowed: 0 to size={self.size}")
        return (self.cursor - count + np.arange(count)) % self.capacity

    def rows(self, positions: np.ndarray) -> dict[str, np.ndarray]:
        """Consecutive transitions at ring rows ``positions`` (:meth:`positions`), as arrays.

        For a checkpoint segment. Besides :data:`ROW_FIELDS`: ``ended`` (int32, indices
        into ``positions`` but the last, of the rows whose next observation is a kept final
        one, see the module docstring), ``final_obs`` (those final observations, in that
        order) and ``last_next_obs``, the next observation of the last row (:attr:`pending`
        for the newest). Whether the last row continues into the row after it is decided by
        :meth:`join` when the buffer is read back, by the same rule as :meth:`add`.
        """
        positions = np.asarray(positions, np.int64)
        slots = self.final_slot[positions[:-1]]
        ended = np.flatnonzero(slots >= 0)
        return {
            "obs": self.obs[positions],
            **{k: v[positions] for k, v in self.data.items()},
            "ended": ended.astype(np.int32),
            "final_obs": self.finals[slots[ended]],
            "last_next_obs": self.next_obs(positions[-1:])[0],
        }

    def clear(self) -> None:
        """Forget every row (the generator keeps its state); :meth:`put_rows` refills."""
        self._reset_links()
        self.size = self.cursor = self.added = 0

    def put_rows(self, positions: np.ndarray, arrays: dict[str, np.ndarray]) -> None:
        """Inverse of :meth:`rows` but ``last_next_obs`` (see :meth:`join`), after :meth:`clear`.

        Shapes are the caller's to check (:meth:`row_shapes`).
        """
        positions = np.asarray(positions, np.int64)
        self.obs[positions] = arrays["obs"]
        for k, v in self.data.items():
            v[positions] = arrays[k]
        for j, final in zip(arrays["ended"], arrays["final_obs"], strict=True):
            row = int(positions[int(j)])
            self._release(row)
            self._store_final(row, final)

    def join(self, row: int, next_obs: np.ndarray) -> None:
        """Link ring row ``row`` to the row after it, or keep ``next_obs`` as its final one.

        The rule of :meth:`add`: they continue iff ``next_obs`` is the following row's
        observation bit for bit.
        """
        following = self.obs[(row + 1) % self.capacity]
        self._release(row)
        if not _same_bits(np.asarray(next_obs, np.float32), following):
            self._store_final(row, np.asarray(next_obs, np.float32))

    def set_counters(
        self, size: int, cursor: int, added: int, pending: np.ndarray, rng: dict[str, Any]
    ) -> None:
        """Finish a restore (after :meth:`put_rows` and :meth:`join`).

        Args:
            size: rows filled.
            cursor: row of the next add.
            added: transitions added so far.
            pending: the newest row's next observation.
            rng: the sampling generator's ``bit_generator.state``.
        """
        self.size, self.cursor, self.added = int(size), int(cursor), int(added)
        self.pending[:] = pending
        self.rng.bit_generator.state = rng

    def counters(self) -> dict[str, Any]:
        """The JSON-able part of :meth:`set_counters` (everything but ``pending``)."""
        return {
            "size": self.size,
            "cursor": self.cursor,
            "added": self.added,
            "rng": self.rng.bit_generator.state,
        }

    def load_format1(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Restore from a format-1 checkpoint.

        Format 1 held ``buffer/<field>`` arrays of the filled rows, ``next_obs`` written out
        in full, and ``meta`` ``{"size", "cursor", "rng"}``. The links are rebuilt by
        comparing each ``next_obs`` with the following row's observation bit for bit, as
        :meth:`add` does.

        Raises:
            ValueError: one line, for a field of the wrong shape.
        """
        size, cursor = int(meta["size"]), int(meta["cursor"])
        shapes = {"next_obs": (self.obs_dim,), **self.row_shapes()}
        for k, shape in shapes.items():
            src = arrays.get(f"buffer/{k}")
            got = None if src is None else src.shape
            if got != (size, *shape):
                raise ValueError(
                    f"checkpoint buffer field {k} has shape {got}; allowed: ({size}, *{shape})"
                )
        self.clear()
        for k in self.data:
            self.data[k][:size] = arrays[f"buffer/{k}"]
        self.obs[:size] = arrays["buffer/obs"]
        self.size, self.cursor, self.added = size, cursor, size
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
