"""Wall time of N seeds trained together (one vmap-ed update) against N separate runs.

For N = 1, 2, 4 (``--seeds``) it trains the paper's agent on one env for the same
number of steps per seed and prints the training time (evaluation excluded,
compiled functions already warm) and the ratio ``T(N) / (N x T(1))``: 1.00 means
N seeds together cost exactly N single runs, below 1 means vmap saves time. All
runs are in this process, one after the other, so they share the machine's state.

    python bench/seeds.py [--env momba/Hopper-v4] [--steps 200] [--seeds 1 2 4]
"""

from __future__ import annotations

import argparse
import dataclasses

import jax

from momba.config import Config
from momba.provenance import describe_machine
from momba.training.loop import Trainer


def train_seconds(config: Config, n: int) -> float:
    """Training seconds (no evaluation) of ``n`` seeds of ``config`` together, warm."""
    configs = [dataclasses.replace(config, seed=k) for k in range(n)]
    warm = [dataclasses.replace(c, steps=config.learning_starts + 4) for c in configs]
    Trainer(warm, [None] * n, progress=False).run()  # compiles the N-seed functions
    results = Trainer(configs, [None] * n, progress=False).run()
    row = results[0].rows[-1]
    return row["step"] / row["sps"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="momba/Hopper-v4")
    parser.add_argument("--steps", type=int, default=200, help="learning steps per seed")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 4])
    args = parser.parse_args()
    print(describe_machine())
    warmup = 64
    config = Config(
        env_id=args.env,
        steps=warmup + args.steps,
        learning_starts=warmup,
        eval_every=10**9,
        eval_prefs=2,
        eval_episodes=1,
        checkpoint_every=10**9,
        eval_at_start=False,
    )
    print(f"devices: {jax.devices()}  env: {args.env}  steps per seed: {config.steps}")
    single = None
    print(f"{'N':>3} {'train s':>9} {'ms/step (all seeds)':>20} {'T(N)/(N*T(1))':>14}")
    for n in args.seeds:
        seconds = train_seconds(config, n)
        single = seconds / n if single is None and n == 1 else single
        ratio = f"{seconds / (n * single):14.3f}" if single else f"{'-':>14}"
        print(f"{n:>3} {seconds:9.2f} {1e3 * seconds / config.steps:20.2f} {ratio}")


if __name__ == "__main__":
    main()
