"""The Momba agent: state pytree, pure update, critic variants, replay buffer, statistics."""

from momba.agent.agent import Agent, AgentState, Batch
from momba.agent.buffer import ReplayBuffer
from momba.agent.critics import (
    CriticVariant,
    ScalarCategorical,
    ScalarRegression,
    VectorCategorical,
    VectorRegression,
    critic_variant,
)
from momba.agent.seeds import compiled, compiled_seeds, seed_slice, stack_states

__all__ = [
    "Agent",
    "AgentState",
    "Batch",
    "CriticVariant",
    "ReplayBuffer",
    "ScalarCategorical",
    "ScalarRegression",
    "VectorCategorical",
    "VectorRegression",
    "compiled",
    "compiled_seeds",
    "critic_variant",
    "seed_slice",
    "stack_states",
]
