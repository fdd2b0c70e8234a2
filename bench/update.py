"""Milliseconds per Momba update at the paper's full size, against the fp32 matmul floor.

For Hopper-v4 and HalfCheetah-v4 dimensions (batch 256, critic 2 blocks x 256,
actor 2 blocks x 128, 2 critics, 101 atoms) it times the jitted train step at
UTD 1 and UTD 8 (8 updates in one lax.scan), counts the matmul FLOPs of one
update analytically, measures the fp32 matmul peak in the same process, and
prints achieved GFLOP/s and the ratio to the matmul floor (FLOPs / peak).

    python bench/update.py [--repeats 30]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from momba.agent import Agent, Batch, compiled, compiled_seeds, stack_states
from momba.config import AgentConfig

DIMS = {"momba/Hopper-v4": (11, 3, 2), "momba/HalfCheetah-v4": (17, 6, 2)}


def forward_macs(agent: Agent) -> tuple[int, int]:
    """Multiply-accumulates per sample of one actor and one critic forward pass."""
    c = agent.config
    d, a, o = agent.reward_dim, agent.action_dim, agent.obs_dim
    ha, hc = c.actor.width, c.critic.width
    actor = (o + d + 1) * ha + c.actor.blocks * 2 * (ha * 4 * ha) + 2 * (ha * ha + ha * a)
    critic = (o + a + d + 1) * hc + c.critic.blocks * 2 * (hc * 4 * hc) + hc * hc + hc * c.num_atoms
    return actor, critic


def update_flops(agent: Agent) -> float:
    """Matmul FLOPs of one update (forward = 1x, backward = 2x a forward).

    target: actor(s') + 2 target critics; critic step: 2 critics fwd+bwd (3x);
    actor step: actor fwd+bwd (3x) + 2 critics fwd + bwd to the input (2x).
    """
    fa, fc = forward_macs(agent)
    n = agent.config.num_critics
    macs = (fa + n * fc) + 3 * n * fc + (3 * fa + 2 * n * fc)
    return 2.0 * agent.config.batch_size * macs


def matmul_peak(repeats: int = 20) -> float:
    """Measured fp32 GFLOP/s of a (256x1024)@(1024x1024) matmul chain, in this process."""
    x = jnp.ones((256, 1024), jnp.float32)
    w = jnp.asarray(np.random.default_rng(0).normal(size=(1024, 1024)) / 32, jnp.float32)

    @jax.jit
    def chain(x):
        for _ in range(16):
            x = x @ w
        return x

    chain(x).block_until_ready()
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        chain(x).block_until_ready()
        best = min(best, time.perf_counter() - t)
    return 16 * 2 * 256 * 1024 * 1024 / best / 1e9


def random_batch(agent: Agent, shape: tuple[int, ...], seed: int = 0) -> Batch:
    """A replay batch of random transitions, every field of leading shape ``shape``.

    ``shape`` is ``(utd, batch_size)`` for one seed, ``(N, utd, batch_size)`` for ``N``.
    """
    rng = np.random.default_rng(seed)
    return Batch(
        rng.normal(size=(*shape, agent.obs_dim)).astype(np.float32),
        rng.uniform(-1, 1, size=(*shape, agent.action_dim)).astype(np.float32),
        rng.normal(size=(*shape, agent.reward_dim)).astype(np.float32),
        rng.normal(size=(*shape, agent.obs_dim)).astype(np.float32),
        (rng.uniform(size=shape) < 0.05).astype(np.float32),
        rng.dirichlet(np.ones(agent.reward_dim), size=shape).astype(np.float32),
    )


def time_update(agent: Agent, repeats: int, seeds: int | None = None) -> float:
    """Median ms per update of the jitted train step.

    Args:
        agent: the agent (its ``utd`` updates run in one call; the result is per update).
        repeats: timed calls, after 3 warm-up calls (the compile among them).
        seeds: ``None`` times the single-seed step (:func:`momba.agent.compiled`); ``N`` the
            training loop's step of ``N`` seeds ``vmap``-ed together
            (:func:`momba.agent.compiled_seeds`), the ms then being those of all ``N`` seeds'
            update together.
    """
    c = agent.config

    def start(k: int):
        state = agent.init(k)
        return agent.observe_reward(state, jnp.ones(agent.reward_dim), jnp.asarray(False))

    if seeds is None:
        batch = random_batch(agent, (c.utd, c.batch_size))
        step = compiled(agent)["train_step"]
        state = start(0)
    else:
        batch = random_batch(agent, (seeds, c.utd, c.batch_size))
        train_step = compiled_seeds(agent)["train_step"]

        def step(state, batch):
            return train_step(state, batch, None)

        state = stack_states([start(k) for k in range(seeds)])
    for _ in range(3):
        state, m = step(state, batch)
    jax.block_until_ready(state)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        state, m = step(state, batch)
        jax.block_until_ready(state)
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times)) / c.utd


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    print(f"devices: {jax.devices()}")
    peak = matmul_peak()
    print(f"fp32 matmul peak (this process): {peak:.1f} GFLOP/s")
    for env_id, (obs_dim, act_dim, d) in DIMS.items():
        for utd in (1, 8):
            agent = Agent(AgentConfig(utd=utd), obs_dim, (-1.0,) * act_dim, (1.0,) * act_dim, d)
            flops = update_flops(agent)
            ms = time_update(agent, max(3, args.repeats // utd))
            floor_ms = 1e3 * flops / (peak * 1e9)
            print(
                f"{env_id:22s} UTD {utd}: {ms:7.2f} ms/update  {flops / 1e9:.2f} GFLOP/update  "
                f"achieved {flops / ms / 1e6:6.1f} GFLOP/s  floor {floor_ms:.2f} ms  "
                f"ratio to floor {ms / floor_ms:.2f}x"
            )


if __name__ == "__main__":
    main()
