"""Where the milliseconds of one Momba update go, part by part, against the matmul floor.

Times each part of :meth:`momba.agent.Agent.update` jitted on its own (Hopper-v4
dimensions, the paper's agent, batch 256): the critic target (actor on s' and the target
critics), the critics' loss and gradient, the actor's loss and gradient (through the
critics), each optimiser step with its ℓ2 re-projection, and the Polyak average; then the
whole update as one jitted function. Each part's matmul FLOPs are counted analytically
(bench/update.py's count), and the fp32 matmul peak is measured in the same process, so
every line prints its own ratio to the floor. Parts are timed interleaved, round after
round, so a load change on the machine hits all of them alike.

    python bench/update_profile.py [--rounds 15] [--width 256] [--batch 256]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
from update import forward_macs, matmul_peak, random_batch

from momba.agent import Agent
from momba.config import AgentConfig, NetworkConfig
from momba.networks.layers import project_weights


def parts(agent: Agent):
    """``{name: (jitted fn of (state, batch), matmul MACs per sample)}`` of one update."""
    c = agent.config
    fa, fc = forward_macs(agent)
    n = c.num_critics
    key = jax.random.PRNGKey(1)

    def target(state, batch):
        return agent.critic_target(state, batch, key)

    def critic_grad(state, batch):
        tgt, _ = agent.critic_target(state, batch, key)
        tgt = jax.lax.stop_gradient(tgt)
        return jax.value_and_grad(agent.critic_loss, has_aux=True)(state.critic, state, batch, tgt)

    def actor_grad(state, batch):
        return jax.value_and_grad(agent.actor_loss, has_aux=True)(state.actor, state, batch, key)

    def critic_opt(state, batch):
        grads = jax.tree_util.tree_map(lambda p: 1e-3 * p, state.critic)
        updates, opt = agent._optimizer(c.critic_lr).update(grads, state.critic_opt)
        return project_weights(optax.apply_updates(state.critic, updates)), opt

    def actor_opt(state, batch):
        grads = jax.tree_util.tree_map(lambda p: 1e-3 * p, state.actor)
        updates, opt = agent._optimizer(c.actor_lr).update(grads, state.actor_opt)
        return project_weights(optax.apply_updates(state.actor, updates)), opt

    def polyak(state, batch):
        return optax.incremental_update(state.critic, state.target_critic, c.tau)

    def update(state, batch):
        return agent.update(state, batch)

    return {
        "critic target (actor s', target critics)": (target, fa + n * fc),
        "critic loss + grad (target included)": (critic_grad, fa + n * fc + 3 * n * fc),
        "actor loss + grad (through critics)": (actor_grad, 3 * fa + 2 * n * fc),
        "critic Adam + re-projection": (critic_opt, 0),
        "actor Adam + re-projection": (actor_opt, 0),
        "Polyak average": (polyak, 0),
        "whole update": (update, (fa + n * fc) + 3 * n * fc + (3 * fa + 2 * n * fc)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--width", type=int, default=256, help="critic width")
    parser.add_argument("--batch", type=int, default=256)
    args = parser.parse_args()
    config = AgentConfig(batch_size=args.batch, critic=NetworkConfig(width=args.width, blocks=2))
    agent = Agent(config, 11, (-1.0,) * 3, (1.0,) * 3, 2)  # Hopper-v4's dimensions
    state = agent.init(0)
    state = agent.observe_reward(state, jnp.ones(2), jnp.asarray(False))
    batch = jax.tree_util.tree_map(jnp.asarray, random_batch(agent, (args.batch,)))
    print(f"devices: {jax.devices()}; critic width {args.width}, batch {args.batch}")
    peak = matmul_peak()
    print(f"fp32 matmul peak (this process): {peak:.1f} GFLOP/s")
    todo = {}
    for name, (fn, macs) in parts(agent).items():
        jitted = jax.jit(fn)
        jax.block_until_ready(jitted(state, batch))
        todo[name] = (jitted, macs)
    times: dict[str, list[float]] = {name: [] for name in todo}
    for _ in range(args.rounds):
        for name, (jitted, _) in todo.items():
            t = time.perf_counter()
            jax.block_until_ready(jitted(state, batch))
            times[name].append(time.perf_counter() - t)
    whole = 1e3 * float(np.median(times["whole update"]))
    print(f"{'part':42s} {'ms':>8s} {'share':>6s} {'floor ms':>9s} {'x floor':>8s}")
    for name, (_, macs) in todo.items():
        ms = 1e3 * float(np.median(times[name]))
        floor = 1e3 * 2.0 * args.batch * macs / (peak * 1e9)
        ratio = f"{ms / floor:7.2f}x" if floor else "      -"
        print(f"{name:42s} {ms:8.2f} {ms / whole:6.1%} {floor:9.2f} {ratio}")


if __name__ == "__main__":
    main()
