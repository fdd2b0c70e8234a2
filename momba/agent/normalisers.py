"""Running statistics updated once per environment step (SPEC §2.2, §2.3).

Both are small pytrees kept inside :class:`momba.agent.AgentState`, updated by
pure functions so they can be jitted and vmapped with the rest of the agent.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

#: ε of x̂ = (x − μ)/sqrt(σ² + ε).
OBS_EPS = 1e-8
#: Floor of the running max-return magnitude in the reward scale.
RETURN_FLOOR = 1e-2


@struct.dataclass
class ObsNormState:
    """Running mean/variance of observations (RSNorm). ``mean``/``var``: ``(obs_dim,)``."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array  # scalar float32, number of observations seen

    @classmethod
    def create(cls, obs_dim: int) -> ObsNormState:
        """Start at μ = 0, σ² = 1, t = 0."""
        return cls(
            mean=jnp.zeros(obs_dim, jnp.float32),
            var=jnp.ones(obs_dim, jnp.float32),
            count=jnp.zeros((), jnp.float32),
        )


def update_obs_norm(stats: ObsNormState, obs: jax.Array) -> ObsNormState:
    """One step of the exact online (Welford) update with observation ``obs`` ``(obs_dim,)``.

    ``δ = o − μ_{t−1};  μ_t = μ_{t−1} + δ/t;  σ²_t = σ²_{t−1} + (δ·(o − μ_t) − σ²_{t−1})/t``,
    so ``σ²_t`` is exactly the population variance of the ``t`` observations seen (the
    starting ``σ² = 1`` has weight ``t − 1 = 0`` at the first step). Since
    ``o − μ_t = δ·(t−1)/t``, the exact increment is ``(δ²·(t−1)/t − σ²_{t−1})/t``; the paper's
    ``δ²`` form, ``σ²_t = σ²_{t−1} + (δ² − σ²_{t−1})/t``, exceeds it by ``δ²/t²`` at every
    step. The excesses add up to ``(1/t)·Σ_{s≤t} δ_s²/s`` after ``t`` steps; the first step
    alone (``δ_1 = o_1``, as ``μ_0 = 0``) leaves ``o_1²/t``, so on a dimension with a large
    mean (Hopper's height ≈ 1.25, Ant's quaternion w ≈ 1) the overstatement lasts thousands
    of steps.
    """
    t = stats.count + 1.0
    obs = obs.astype(jnp.float32)
    delta = obs - stats.mean
    mean = stats.mean + delta / t
    return ObsNormState(
        mean=mean,
        var=stats.var + (delta * (obs - mean) - stats.var) / t,
        count=t,
    )


def normalize_obs(stats: ObsNormState, obs: jax.Array) -> jax.Array:
    """``(obs − μ) / sqrt(σ² + 1e-8)`` for ``obs`` of shape ``(..., obs_dim)``."""
    return (obs - stats.mean) / jnp.sqrt(stats.var + OBS_EPS)


@struct.dataclass
class RewardScaleState:
    """Per-objective running discounted return ``G`` and its largest magnitude ``M``, ``(d,)``."""

    ret: jax.Array
    max_abs: jax.Array

    @classmethod
    def create(cls, reward_dim: int) -> RewardScaleState:
        """``G = 0``, ``M = 0``."""
        zeros = jnp.zeros(reward_dim, jnp.float32)
        return cls(ret=zeros, max_abs=zeros)


def update_reward_scale(
    stats: RewardScaleState, reward: jax.Array, done: jax.Array, gamma: float
) -> RewardScaleState:
    """``G ← γG + r``; ``M ← max(M, |G|)``; then ``G ← 0`` if the episode ended (SPEC §2.3).

    The order is accumulate, take the maximum, reset: the last reward of an episode counts
    toward that episode's return, and the next episode starts from ``G = 0``. This is a
    deliberate departure from SimbaV2's reward normaliser (``RewardNormalizer`` in
    ``scale_rl/agents/wrappers/normalization.py``: ``G ← γ(1 − terminated)G + r``, then the
    maximum, with the flag of the step whose reward is added) and from SPEC §2.3's formula
    read the same way: there the episode's return is dropped before its terminal reward is
    added, which then starts the next episode's return. SimbaV2 also resets on termination
    only; here ``done`` is terminated or truncated, as SPEC §2.3 says.

    Args:
        stats: current statistics.
        reward: raw reward vector of this step, ``(d,)``.
        done: terminated or truncated at this step (bool scalar).
        gamma: discount.
    """
    ret = gamma * stats.ret + reward.astype(jnp.float32)
    max_abs = jnp.maximum(stats.max_abs, jnp.abs(ret))
    return RewardScaleState(ret=ret * (1.0 - done.astype(jnp.float32)), max_abs=max_abs)


def scale_rewards(stats: RewardScaleState, reward: jax.Array, best_return: float) -> jax.Array:
    """``r̃_i = v_max^r · r_i / max(M_i, 1e-2)`` for rewards of shape ``(..., d)``."""
    return best_return * reward / jnp.maximum(stats.max_abs, RETURN_FLOOR)
