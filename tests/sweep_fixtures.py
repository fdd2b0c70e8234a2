"""The tiny sweep file the Ray tests run: tiny networks, a few hundred steps, one env."""

from __future__ import annotations

from typing import Any


def tiny_sweep(
    name: str,
    envs: str | list[str],
    steps: int,
    eval_every: int,
    retries: int,
    *,
    variants: tuple[str, ...] = ("momba",),
    buffer_size: int = 1_000,
    eval_prefs: int = 2,
) -> dict[str, Any]:
    """A sweep mapping of 2 seeds of ``variants`` on ``envs``, one seed per task.

    Tiny networks as in conftest.tiny_config; ``eval_prefs`` preferences and one episode per
    evaluation, a checkpoint every 100 steps (a kill loses little), learning from step 100.
    """
    return {
        "name": name,
        "envs": [envs] if isinstance(envs, str) else list(envs),
        "seeds": 2,
        "steps": steps,
        "variants": list(variants),
        "set": {
            "agent.actor": {"width": 16, "blocks": 1},
            "agent.critic": {"width": 32, "blocks": 1},
            "agent.num_atoms": 21,
            "agent.batch_size": 32,
            "buffer_size": buffer_size,
            "learning_starts": 100,
            "eval_every": eval_every,
            "eval_prefs": eval_prefs,
            "eval_episodes": 1,
            "checkpoint_every": 100,
        },
        "seeds_per_trial": 1,
        "retries": retries,
    }
