"""Checkpoint cost against the buffer's size: format 2 (new transitions only) vs format 1.

For each size (default 10k, 100k and 1M synthetic Humanoid-sized transitions: obs 376,
action 17, 2 objectives, episodes of 1000 steps) it fills a
:class:`~momba.agent.ReplayBuffer` of that capacity, writes a first checkpoint (the whole
buffer), then ``--repeats`` times adds ``--new`` transitions (default 10,000: the default
``checkpoint_every``) and times :func:`momba.training.checkpoint.write_checkpoint` with
a real Humanoid agent state (the paper's networks and optimiser states), fsyncs included.
It prints the median seconds and the bytes written per checkpoint, the run folder's size
on disk over one copy of the buffer, and as the baseline in the same process the format-1
checkpoint (the whole buffer with ``next_obs`` written out in one ``.npz``, what momba
wrote before; once per size). Then the ratios 1M/10k (target: seconds <= 1.2).

    nice python bench/checkpoint.py [--sizes 10000,100000,1000000] [--new 10000]
                                    [--repeats 5] [--dir /tmp/momba-bench-checkpoint]

At 1M it needs about 5 GB of disk (the buffer's segments and the format-1 file) and
4 GB of RAM; the folder is removed at the end.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

import numpy as np

from momba.agent import ReplayBuffer
from momba.config import Config
from momba.envs import make_env
from momba.training.checkpoint import CHECKPOINT_NAME, flatten_state, write_checkpoint
from momba.training.files import atomic_open
from momba.training.loop import build_agent

ENV = "momba/Humanoid-v4"


def fill(buffer: ReplayBuffer, n: int, rng: np.random.Generator, episode: int) -> None:
    """Add ``n`` synthetic transitions, episodes of ``episode`` steps."""
    o, a, d = buffer.obs_dim, buffer.data["action"].shape[1], buffer.data["reward"].shape[1]
    action, reward, pref = np.zeros(a), np.zeros(d), np.full(d, 1.0 / d)
    obs = rng.normal(size=o).astype(np.float32)
    block = rng.normal(size=(episode, o)).astype(np.float32)
    for _ in range(n):
        k = (buffer.added + 1) % episode
        next_obs = block[k]
        buffer.add(obs, action, reward, next_obs, False, pref)
        obs = next_obs if k else rng.normal(size=o).astype(np.float32)  # a new episode
        if not k:
            block = rng.normal(size=(episode, o)).astype(np.float32)


def format1(path: Path, agent: dict[str, np.ndarray], buffer: ReplayBuffer) -> int:
    """The format-1 checkpoint: the filled rows with ``next_obs`` written out, one file."""
    n = buffer.size
    arrays = dict(agent)
    arrays["buffer/obs"] = buffer.obs[:n]
    arrays["buffer/next_obs"] = buffer.next_obs(np.arange(n))
    arrays |= {f"buffer/{k}": v[:n] for k, v in buffer.data.items()}
    arrays["meta"] = np.zeros(100, np.uint8)
    with atomic_open(path) as f:
        np.savez(f, **arrays)
        return f.tell()


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,100000,1000000")
    parser.add_argument("--new", type=int, default=10_000, help="transitions per checkpoint")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--episode", type=int, default=1000)
    parser.add_argument("--dir", default="/tmp/momba-bench-checkpoint")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    env = make_env(ENV)
    agent = build_agent(Config(env_id=ENV), env)
    env.close()
    state = flatten_state(agent.init(0))
    state_mb = sum(a.nbytes for a in state.values()) / 1e6
    o, a, d = agent.obs_dim, agent.action_dim, agent.reward_dim
    row_bytes = 4 * (o + a + d + 1 + d)  # obs stored once, action, reward, terminated, pref
    print(f"{ENV}: obs {o}, action {a}, {d} objectives; agent state {state_mb:.1f} MB")
    print(f"{args.new:,} new transitions per checkpoint, median of {args.repeats}")
    root = Path(args.dir)
    results = {}
    for n in sizes:
        shutil.rmtree(root, ignore_errors=True)
        folder = root / f"run_{n}"
        folder.mkdir(parents=True)
        rng = np.random.default_rng(0)
        buffer = ReplayBuffer(n, o, a, d, seed=0)
        t = time.perf_counter()
        fill(buffer, n, rng, args.episode)
        fill_s = time.perf_counter() - t
        meta = {"step": buffer.added, "rows": []}
        t = time.perf_counter()
        first_bytes = write_checkpoint(folder, state, meta, buffer)
        first_s = time.perf_counter() - t
        seconds, written = [], []
        for _ in range(args.repeats):
            fill(buffer, args.new, rng, args.episode)
            t = time.perf_counter()
            written.append(write_checkpoint(folder, state, {**meta, "step": buffer.added}, buffer))
            seconds.append(time.perf_counter() - t)
        disk = folder_bytes(folder) - (folder / CHECKPOINT_NAME).stat().st_size
        t = time.perf_counter()
        base_bytes = format1(root / "format1.npz", state, buffer)
        base_s = time.perf_counter() - t
        r = {
            "s": float(np.median(seconds)),
            "bytes": float(np.median(written)),
            "first_s": first_s,
            "first_bytes": first_bytes,
            "base_s": base_s,
            "base_bytes": base_bytes,
            "disk": disk / (buffer.size * row_bytes),
        }
        results[n] = r
        print(
            f"{n:>9,} transitions (fill {fill_s:.0f} s): format 2 {r['s']:.3f} s "
            f"{r['bytes'] / 1e6:.1f} MB per checkpoint (first, whole buffer: {first_s:.2f} s "
            f"{first_bytes / 1e6:.0f} MB)   format 1 {base_s:.2f} s {base_bytes / 1e6:.0f} MB   "
            f"ratio 2/1 {r['s'] / base_s:.3f} s, {r['bytes'] / base_bytes:.4f} bytes   "
            f"buffer on disk / one copy {r['disk']:.3f}"
        )
        del buffer
    shutil.rmtree(root, ignore_errors=True)
    lo, hi = min(sizes), max(sizes)
    a_, b_ = results[lo], results[hi]
    print(
        f"ratio {hi:,}/{lo:,}: format 2 seconds {b_['s'] / a_['s']:.3f} (target <= 1.2), "
        f"bytes {b_['bytes'] / a_['bytes']:.3f}; format 1 seconds "
        f"{b_['base_s'] / a_['base_s']:.1f}, bytes {b_['base_bytes'] / a_['base_bytes']:.1f}"
    )


if __name__ == "__main__":
    main()
