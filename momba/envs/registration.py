"""Gymnasium registration of the paper's tasks, id validation and construction helpers."""

from __future__ import annotations

import re
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from momba.envs.tasks import TASKS

ENV_ID_TO_TASK: dict[str, str] = {
    "momba/Ant-v4": "Ant",
    "momba/HalfCheetah-v4": "HalfCheetah",
    "momba/Hopper-v4": "Hopper",
    "momba/Hopper-v3": "Hopper3",
    "momba/Swimmer-v4": "Swimmer",
    "momba/Walker2d-v4": "Walker2d",
    "momba/Humanoid-v4": "Humanoid",
}
"""Gymnasium id → task name.  ``momba/Hopper-v3`` is the 3-objective Hopper (not an older v4)."""

MOMBA_ENV_IDS: tuple[str, ...] = tuple(ENV_ID_TO_TASK)
"""The ids registered by ``import momba.envs``."""

_ENTRY_POINT = "momba.envs.mujoco_env:MOMujocoEnv"
# Gymnasium flags momba/Hopper-v3 as "out of date" because momba/Hopper-v4 exists; here the two
# versions are different tasks (3 vs 2 objectives), so make_env silences that one message.
_OUT_OF_DATE = re.compile(r".*momba/Hopper-v3 is out of date.*")


def register_envs() -> None:
    """Register every id of :data:`MOMBA_ENV_IDS` with Gymnasium (idempotent, no warnings).

    Each id uses ``MOMujocoEnv`` with its task, Gymnasium's ``TimeLimit`` at the task's
    ``max_episode_steps`` (500; Humanoid 1000), and the passive env checker disabled (it expects a
    scalar reward; MO-Gymnasium does the same).
    """
    for env_id, task in ENV_ID_TO_TASK.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=_ENTRY_POINT,
            kwargs={"task": task},
            max_episode_steps=TASKS[task].max_episode_steps,
            disable_env_checker=True,
        )


def _import_mo_gymnasium() -> None:
    """Import MO-Gymnasium so that its ``mo-*`` ids are registered."""
    import mo_gymnasium  # noqa: F401  (import registers the ids)


def _check_registered(env_id: str) -> None:
    _import_mo_gymnasium()
    register_envs()
    if env_id not in gym.registry:
        raise ValueError(
            f"Unknown environment id {env_id!r}: use one of momba's ids "
            f"({', '.join(MOMBA_ENV_IDS)}) or any registered MO-Gymnasium id with a continuous "
            "(Box) action space, e.g. mo-hopper-v5."
        )


def _check_env(env_id: str, env: gym.Env) -> None:
    space = env.action_space
    if not isinstance(space, spaces.Box) or not np.issubdtype(space.dtype, np.floating):
        raise ValueError(
            f"Environment {env_id!r} has action space {space}; momba needs a continuous "
            "(floating-point Box) action space."
        )
    reward_space = getattr(env.unwrapped, "reward_space", None)
    if not isinstance(reward_space, spaces.Box) or len(reward_space.shape) != 1:
        raise ValueError(
            f"Environment {env_id!r} declares no vector reward_space (reward_space="
            f"{reward_space}); momba needs a multi-objective (MO-Gymnasium style) environment."
        )


def _make(env_id: str, **kwargs: Any) -> gym.Env:
    kwargs.setdefault("disable_env_checker", True)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_OUT_OF_DATE.pattern)
        return gym.make(env_id, **kwargs)


def validate_env_id(env_id: str) -> None:
    """Check that ``env_id`` names an environment momba can train on.

    Accepted: the ids of :data:`MOMBA_ENV_IDS` and any registered MO-Gymnasium id (MO-Gymnasium
    is imported first so its ``mo-*`` ids exist) whose action space is a continuous ``Box`` and
    which declares a vector ``reward_space``.

    Args:
        env_id: A Gymnasium id, e.g. ``"momba/Hopper-v4"`` or ``"mo-hopper-v5"``.

    Raises:
        ValueError: One line, if the id is not registered, its action space is not a
            continuous Box, or it has no vector reward space.

    """
    _check_registered(env_id)
    if env_id in ENV_ID_TO_TASK:
        return
    with warnings.catch_warnings():  # probing a foreign env must not print its warnings
        warnings.simplefilter("ignore")
        env = _make(env_id)
    try:
        _check_env(env_id, env)
    finally:
        env.close()


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """Validate ``env_id`` and build it with ``gymnasium.make`` (env checker disabled).

    Args:
        env_id: A momba id or a continuous-action MO-Gymnasium id.
        **kwargs: Forwarded to ``gymnasium.make`` (e.g. ``render_mode``).

    Returns:
        The environment, wrapped in Gymnasium's ``TimeLimit`` as registered.

    Raises:
        ValueError: As :func:`validate_env_id`.

    """
    _check_registered(env_id)
    env = _make(env_id, **kwargs)
    try:
        _check_env(env_id, env)
    except ValueError:
        env.close()
        raise
    return env
