"""The Momba agent: state pytree, pure update, replay buffer, running statistics."""

from momba.agent.agent import (
    Agent,
    AgentState,
    Batch,
    compiled,
    compiled_seeds,
    seed_slice,
    stack_states,
)
from momba.agent.buffer import ReplayBuffer

__all__ = [
    "Agent",
    "AgentState",
    "Batch",
    "ReplayBuffer",
    "compiled",
    "compiled_seeds",
    "seed_slice",
    "stack_states",
]
