"""Networks: SimbaV2 layers, the actor and the critic ensemble."""

from momba.networks.layers import HYPER_KERNEL, MATMUL_DTYPES, l2_normalize, matmul, project_weights
from momba.networks.models import Actor, Critic, CriticEnsemble

__all__ = [
    "HYPER_KERNEL",
    "MATMUL_DTYPES",
    "Actor",
    "Critic",
    "CriticEnsemble",
    "l2_normalize",
    "matmul",
    "project_weights",
]
