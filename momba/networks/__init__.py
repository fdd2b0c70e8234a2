"""Networks: SimbaV2 layers, the actor and the critic ensemble."""

from momba.networks.layers import HYPER_KERNEL, l2_normalize, project_weights
from momba.networks.models import Actor, Critic, CriticEnsemble

__all__ = ["HYPER_KERNEL", "Actor", "Critic", "CriticEnsemble", "l2_normalize", "project_weights"]
