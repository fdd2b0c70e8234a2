"""What the objectives of an env are called and how many there are, without training anything.

:func:`objective_names` is the one place figures, reports and messages get objective names
from: for momba's ids they are the task's :attr:`momba.envs.TaskSpec.objective_names` (the
same names the env's ``info`` uses), for other ids ``obj0``, ``obj1``, ...
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from momba.envs.registration import ENV_ID_TO_TASK, make_env
from momba.envs.tasks import TASKS


def num_objectives(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> int:
    """The number of objectives ``d`` of ``env_id``.

    A momba id is looked up in its task (nothing is built); any other id is built once as a
    single env (no batch, no JAX) to read its ``reward_space``.

    Args:
        env_id: a momba or MO-Gymnasium id.
        env_kwargs: keyword arguments of ``gymnasium.make`` (``Config.env_kwargs``).

    Raises:
        ValueError: as :func:`momba.envs.make_env`, for an unusable id.
    """
    task = ENV_ID_TO_TASK.get(env_id)
    if task is not None:
        return TASKS[task].reward_dim
    env = make_env(env_id, env_kwargs)
    try:
        return int(env.unwrapped.reward_space.shape[0])
    finally:
        env.close()


def objective_names(env_id: str | None, d: int | None = None) -> list[str]:
    """Short names of the objectives of ``env_id``, e.g. ``["forward", "jump", "energy"]``.

    Args:
        env_id: a momba id (its task's names), or any other id or ``None`` (fallback names).
        d: the number of objectives when known (e.g. from a front's shape); the fallback
            ``obj0 .. obj{d-1}`` needs it, and a momba task with another count falls back too.

    Returns:
        ``d`` names (the task's count when ``d`` is ``None``).
    """
    task = ENV_ID_TO_TASK.get(env_id) if env_id else None
    if task is not None:
        names = list(TASKS[task].objective_names)
        if d is None or d == len(names):
            return names
    if d is None:
        d = num_objectives(env_id) if env_id else 0
    return [f"obj{i}" for i in range(d)]
