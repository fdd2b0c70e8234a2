"""Steps/s of the training loop against 1 / (update time + env step time), in one process.

It times, for the paper's agent on one env (default ``momba/Hopper-v4``):
(a) one jitted ``train_step`` on a replay batch, (b) one ``env.step`` with the
agent's ``explore`` call, then (c) the real training loop (:class:`Trainer`)
for ``--steps`` learning steps (compiled functions already warm, evaluation
excluded). It prints the loop's time per step and its ratio to (a) + (b):
1.00 means the loop adds nothing; the target is within 10 %.

    python bench/train_loop.py [--env momba/Hopper-v4] [--steps 300]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import numpy as np

from momba.config import Config
from momba.training.loop import Trainer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="momba/Hopper-v4")
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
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
    print(f"devices: {jax.devices()}  env: {args.env}")
    # warm-up run: compiles every function (cached per agent for the timed run)
    Trainer(dataclasses.replace(config, steps=warmup + 8), progress=False).run()

    trainer = Trainer(config, progress=False)
    fns, agent = trainer.fns, trainer.agent
    env, state = trainer.env, trainer.state  # one seed: a batch of 1 env, stacked state
    yes, no = np.array([True]), np.array([False])
    # (b) env step + explore, over whole episodes with policy actions
    obs = env.reset([0])
    pref = np.full((1, agent.reward_dim), 1.0 / agent.reward_dim)
    times = []
    for k in range(300):
        t = time.perf_counter()
        state, action = fns["explore"](state, obs, pref, no, yes)
        action = np.asarray(action)
        obs, _, term, trunc = env.step(action, yes)
        times.append(time.perf_counter() - t)
        if term[0] or trunc[0]:
            obs = env.reset([k + 1])
    env_ms = 1e3 * float(np.median(times))
    # (a) one update on a replay batch (fill the buffer with the steps above)
    buffer = trainer.seeds[0].buffer
    for _ in range(config.agent.batch_size):
        buffer.add(obs[0], action[0], np.zeros(agent.reward_dim), obs[0], False, pref[0])
    times = []
    for _ in range(20):
        batch = buffer.sample(config.agent.utd, config.agent.batch_size)
        batch = jax.tree_util.tree_map(lambda x: x[None], batch)
        t = time.perf_counter()
        state, _ = fns["train_step"](state, batch, None)
        jax.block_until_ready(state)
        times.append(time.perf_counter() - t)
    update_ms = 1e3 * float(np.median(times))
    # (c) the loop itself; its evaluation (at the last step) is excluded via sps
    trainer = Trainer(config, progress=False)
    result = trainer.run()[0]
    loop_ms = 1e3 / result.rows[-1]["sps"]
    # the first `warmup` steps are random (no update): remove their update-free share
    expected_ms = (warmup * env_ms + args.steps * (env_ms + update_ms)) / (warmup + args.steps)
    print(f"update (train_step, UTD {config.agent.utd}): {update_ms:7.2f} ms")
    print(f"env step + explore:                {env_ms:7.2f} ms")
    print(f"training loop per step:            {loop_ms:7.2f} ms  (expected {expected_ms:.2f})")
    print(f"ratio loop / (update + env):       {loop_ms / expected_ms:7.3f}")


if __name__ == "__main__":
    main()
