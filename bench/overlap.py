"""Does stepping the env while the update runs speed the training loop up? (issue 23, item 3)

The training loop (:meth:`momba.training.loop.Trainer.run`) does, per env step: ``explore``
(the action; it waits for the previous update), ``env.step``, ``buffer.add``,
``buffer.sample`` and the update (``train_step``), whose dispatch returns at once (JAX's
asynchronous dispatch), so the host work after it already overlaps it. What does not
overlap is the env step: it needs the action, which needs the previous update's actor.

The one overlap that keeps the actor fresh moves the update *before* the env step: act,
sample the batch, dispatch the update, then step the env (MuJoCo, on the host) while the
update runs. The batch is then drawn from a buffer without the newest transition, so the
numbers change; the loop would adopt it only for a real gain. This bench times both orders
of the same steps, in one process, interleaved in blocks of ``--block`` steps (so the
machine's load hits both alike), for each candidate config (``bench/presets.py``'s
``NAME[:key=value,...]``), and prints ms per step and the sequential/overlapped ratio
(> 1 means the overlap is faster), beside ``env.step``'s own time: the most it can save.

    python bench/overlap.py [--env momba/Hopper-v4] [--rounds 15] [--block 20] [CANDIDATE ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import numpy as np
from presets import candidate  # `python bench/overlap.py`: bench/ itself is on sys.path

from momba.provenance import describe_machine
from momba.training.loop import Trainer

#: momba-fast and the cheapest per-second candidate of bench/presets.py.
CANDIDATES = ("momba-fast", "momba-fast:agent.critic.width=64,agent.batch_size=128")


class Stepper:
    """One seed's env, buffer, agent state and compiled functions, stepped in either order."""

    def __init__(self, spec: str, env_id: str):
        config = dataclasses.replace(
            candidate(spec),
            env_id=env_id,
            steps=10**9,
            learning_starts=0,
            eval_every=10**9,
            eval_prefs=2,
            eval_episodes=1,
            checkpoint_every=10**9,
            eval_at_start=False,
        )
        trainer = Trainer(config, progress=False)
        self.fns, self.env, self.state = trainer.fns, trainer.env, trainer.state
        self.buffer = trainer.seeds[0].buffer
        self.utd, self.batch_size = config.agent.utd, config.agent.batch_size
        d = trainer.agent.reward_dim
        self.pref = np.full((1, d), 1.0 / d)
        self.yes, self.no = np.array([True]), np.array([False])
        self.episodes = 0
        self.obs = self.env.reset([0])
        self.env_s: list[float] = []
        for _ in range(self.batch_size):  # a buffer to sample from (random actions)
            self._env_step(self._explore(random=True))
        for _ in range(3):  # compile and warm up both orders
            self.step(overlap=False)
            self.step(overlap=True)
        jax.block_until_ready(self.state)
        self.env_s.clear()

    def _explore(self, random: bool = False) -> np.ndarray:
        """The action (``explore`` waits for any pending update: it needs the actor)."""
        flag = self.yes if random else self.no
        self.state, action = self.fns["explore"](self.state, self.obs, self.pref, flag, self.yes)
        return np.asarray(action)

    def _env_step(self, action: np.ndarray) -> None:
        """``env.step`` (timed alone) and ``buffer.add``; a new episode where one ended."""
        t = time.perf_counter()
        next_obs, rewards, terminated, truncated = self.env.step(action, self.yes)
        self.env_s.append(time.perf_counter() - t)
        obs, pref = self.obs[0], self.pref[0]
        self.buffer.add(obs, action[0], rewards[0], next_obs[0], terminated[0], pref)
        self.obs = next_obs
        if terminated[0] or truncated[0]:
            self.episodes += 1
            self.obs = self.env.reset([self.episodes])

    def _update(self) -> None:
        """Sample a batch and dispatch ``train_step`` (it returns before the update ends)."""
        batch = self.buffer.sample(self.utd, self.batch_size)
        batch = jax.tree_util.tree_map(lambda x: x[None], batch)  # one seed
        self.state, _ = self.fns["train_step"](self.state, batch, None)

    def step(self, overlap: bool) -> None:
        """One env step and one update: the loop's order, or the update dispatched first."""
        action = self._explore()
        if overlap:  # the env steps on the host while the update runs
            self._update()
            self._env_step(action)
        else:  # the loop's order
            self._env_step(action)
            self._update()

    def block(self, overlap: bool, steps: int) -> float:
        """Seconds per step over ``steps`` steps in one order (pending work included)."""
        t = time.perf_counter()
        for _ in range(steps):
            self.step(overlap)
        jax.block_until_ready(self.state)
        return (time.perf_counter() - t) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("candidates", nargs="*", default=list(CANDIDATES))
    parser.add_argument("--env", default="momba/Hopper-v4")
    parser.add_argument("--rounds", type=int, default=15, help="timed blocks of each order")
    parser.add_argument("--block", type=int, default=20, help="steps per timed block")
    args = parser.parse_args()
    print(describe_machine())
    print(f"devices: {jax.devices()}  env: {args.env}")
    print(f"{'candidate':<58} {'env.step':>9} {'in order':>9} {'overlap':>9} {'ratio':>6}")
    for spec in args.candidates:
        stepper = Stepper(spec, args.env)
        times: dict[bool, list[float]] = {False: [], True: []}
        for _ in range(args.rounds):
            for overlap in (False, True):
                times[overlap].append(stepper.block(overlap, args.block))
        seq, over = (1e3 * float(np.median(times[o])) for o in (False, True))
        env_ms = 1e3 * float(np.median(stepper.env_s))
        ratio = float(np.median(np.asarray(times[False]) / np.asarray(times[True])))
        print(f"{spec:<58} {env_ms:8.3f}ms {seq:8.2f}ms {over:8.2f}ms {ratio:6.3f}")


if __name__ == "__main__":
    main()
