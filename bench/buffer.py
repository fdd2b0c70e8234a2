"""Replay-buffer memory and sampling speed: each observation stored once vs twice.

It fills momba's :class:`~momba.agent.ReplayBuffer` and, as the baseline in the
same process, the previous layout (``obs`` and ``next_obs`` as two full float32
arrays) with the same synthetic episodes, then prints bytes per transition and
the time of one ``sample(utd=1, batch=256)`` for each, and their ratios.

    python bench/buffer.py [--obs-dim 376] [--capacity 200000] [--episode 1000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from momba.agent import ReplayBuffer


def two_copy_arrays(capacity: int, obs_dim: int, act: int, d: int) -> dict[str, np.ndarray]:
    """The previous layout: one float32 row per transition, next_obs written out."""
    shapes = {"obs": obs_dim, "action": act, "reward": d, "next_obs": obs_dim, "preference": d}
    arrays = {k: np.zeros((capacity, n), np.float32) for k, n in shapes.items()}
    arrays["terminated"] = np.zeros(capacity, np.float32)
    return arrays


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--obs-dim", type=int, default=376, help="376: Humanoid")
    parser.add_argument("--act-dim", type=int, default=17)
    parser.add_argument("--capacity", type=int, default=200_000)
    parser.add_argument("--episode", type=int, default=1000, help="steps per synthetic episode")
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    n, o, a, d = args.capacity, args.obs_dim, args.act_dim, 2
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(n, o, a, d, seed=0)
    base = two_copy_arrays(n, o, a, d)
    obs = rng.normal(size=o).astype(np.float32)
    t0 = time.perf_counter()
    for step in range(n):
        next_obs = rng.normal(size=o).astype(np.float32)
        action, reward, pref = np.zeros(a), np.zeros(d), np.full(d, 0.5)
        buffer.add(obs, action, reward, next_obs, False, pref)
        for k, v in zip(base, (obs, action, reward, next_obs, pref, 0.0), strict=True):
            base[k][step] = v
        ended = (step + 1) % args.episode == 0
        obs = rng.normal(size=o).astype(np.float32) if ended else next_obs
    fill_s = time.perf_counter() - t0
    base_bytes = sum(x.nbytes for x in base.values())

    def time_ms(fn) -> float:
        times = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return 1e3 * float(np.median(times))

    sample_rng = np.random.default_rng(1)

    def baseline_sample():
        idx = sample_rng.integers(0, n, size=(1, 256))
        return [x[idx] for x in base.values()]

    ours_ms = time_ms(lambda: buffer.sample(1, 256))
    base_ms = time_ms(baseline_sample)
    print(f"{n:,} transitions, obs_dim {o}, episodes of {args.episode} (fill {fill_s:.1f} s)")
    print(f"bytes per transition: once {buffer.nbytes / n:8.1f}   twice {base_bytes / n:8.1f}")
    print(f"                      ratio once/twice {buffer.nbytes / base_bytes:.3f}")
    print(f"sample(1, 256) ms:    once {ours_ms:8.3f}   twice {base_ms:8.3f}")
    print(f"                      ratio once/twice {ours_ms / base_ms:.3f}")


if __name__ == "__main__":
    main()
