"""Jitted entry points of an agent: for one seed, and for ``N`` seeds ``vmap``-ed in one call.

:func:`compiled` jits the pure functions of :class:`~momba.agent.agent.Agent` once per
agent; :func:`compiled_seeds` does the same over a leading seed axis, for states stacked by
:func:`stack_states` (and read back per seed with :func:`seed_slice`).
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp

from momba.agent.agent import Agent, AgentState, Batch
from momba.agent.normalisers import update_reward_scale


@functools.lru_cache(maxsize=16)
def compiled(agent: Agent) -> dict[str, Any]:
    """Jitted versions of the agent's pure functions, compiled once per agent.

    ``explore`` and ``observe_reward`` jit only the leaves they touch and put them
    back into the state on the host, so a per-step call moves kilobytes, not the
    whole state; ``train_step`` donates the state it replaces.
    """
    explore_parts = jax.jit(agent.explore_parts, static_argnames="random")
    reward_update = jax.jit(update_reward_scale, static_argnums=3)

    def explore(state: AgentState, obs, pref, random: bool):
        obs_stats, key, action = explore_parts(
            state.actor, state.obs_stats, state.key, obs, pref, random=random
        )
        return state.replace(obs_stats=obs_stats, key=key), action

    def observe_reward(state: AgentState, reward, done) -> AgentState:
        stats = reward_update(state.reward_stats, reward, done, agent.config.gamma)
        return state.replace(reward_stats=stats)

    return {
        "explore": explore,
        "observe_reward": observe_reward,
        "train_step": jax.jit(agent.train_step, donate_argnums=0),
        "act": jax.jit(agent.act),
    }


def stack_states(states: list[Any]) -> Any:
    """Stack pytrees of one structure along a new leading seed axis ``(N, ...)``."""
    return jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *states)


def seed_slice(states: Any, i: int) -> Any:
    """Seed ``i`` of a pytree stacked by :func:`stack_states`."""
    return jax.tree_util.tree_map(lambda leaf: leaf[i], states)


def _select(mask: jax.Array, new: Any, old: Any) -> Any:
    """Per seed, ``new`` where ``mask`` (shape ``(N,)``) is true, else ``old``."""

    def pick(n: jax.Array, o: jax.Array) -> jax.Array:
        return jnp.where(mask.reshape(mask.shape + (1,) * (n.ndim - 1)), n, o)

    return jax.tree_util.tree_map(pick, new, old)


def _over_seeds(fn: Any) -> Any:
    """``jax.vmap(fn)`` over a leading seed axis, or ``fn`` itself when there is one seed.

    With one seed the arguments are squeezed instead: the numbers are those of a
    single-seed call, and XLA uses its plain matmuls (on CPU faster than a batched
    matmul with a batch of one).
    """

    def batched(*args):
        if jax.tree_util.tree_leaves(args)[0].shape[0] != 1:
            return jax.vmap(fn)(*args)
        out = fn(*jax.tree_util.tree_map(lambda x: x[0], args))
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None], out)

    return batched


@functools.lru_cache(maxsize=16)
def compiled_seeds(agent: Agent) -> dict[str, Any]:
    """Jitted functions of ``N`` independent seeds of one agent, ``vmap``-ed over seeds.

    Every state leaf and every input has a leading seed axis ``N`` (states stacked
    by :func:`stack_states`). Each function takes boolean ``(N,)`` masks: a seed
    whose mask is false keeps its state exactly, so seeds at different steps (a
    resumed run catching up) share one call. With one seed the functions are the
    single-seed ones (bit-identical to :func:`compiled`); with more, seed ``i``'s
    numbers are those of :func:`compiled` up to float reassociation in batched kernels.

    * ``explore(state, obs (N, obs_dim), pref (N, d), random (N,), active (N,))``
      -> ``(state, actions (N, |A|))``: ``random`` picks the uniform action (both
      actions use the same key split, as :meth:`Agent.explore` does).
    * ``observe_reward(state, reward (N, d), done (N,), active (N,)) -> state``.
    * ``train_step(state, batches, learn (N,) or None) -> (state, metrics (N,))``:
      ``batches`` fields ``(N, utd, B, ...)``; ``learn=None`` updates every seed.
    """

    def explore_one(actor, obs_stats, key, obs, pref, random):
        new_stats, new_key, uniform = agent.explore_parts(actor, obs_stats, key, obs, pref, True)
        _, _, policy = agent.explore_parts(actor, obs_stats, key, obs, pref, False)
        return new_stats, new_key, jnp.where(random, uniform, policy)

    @jax.jit
    def explore_parts(actor, obs_stats, key, obs, pref, random, active):
        new_stats, new_key, action = _over_seeds(explore_one)(
            actor, obs_stats, key, obs, pref, random
        )
        obs_stats, key = _select(active, (new_stats, new_key), (obs_stats, key))
        return obs_stats, key, action

    def explore(state: AgentState, obs, pref, random, active):
        obs_stats, key, action = explore_parts(
            state.actor, state.obs_stats, state.key, obs, pref, random, active
        )
        return state.replace(obs_stats=obs_stats, key=key), action

    gamma = agent.config.gamma

    @jax.jit
    def reward_update(stats, reward, done, active):
        new = _over_seeds(lambda s, r, d: update_reward_scale(s, r, d, gamma))(stats, reward, done)
        return _select(active, new, stats)

    def observe_reward(state: AgentState, reward, done, active) -> AgentState:
        return state.replace(reward_stats=reward_update(state.reward_stats, reward, done, active))

    def train_step(state: AgentState, batches: Batch, learn):
        new, metrics = _over_seeds(agent.train_step)(state, batches)
        return (new if learn is None else _select(learn, new, state)), metrics

    return {
        "explore": explore,
        "observe_reward": observe_reward,
        "train_step": jax.jit(train_step, donate_argnums=0),
    }
