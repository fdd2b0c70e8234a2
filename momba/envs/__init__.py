"""The paper's MuJoCo tasks as multi-objective Gymnasium environments, single and batched.

Importing this package registers the ids of :data:`MOMBA_ENV_IDS` with Gymnasium
(``momba/Ant-v4``, ``momba/HalfCheetah-v4``, ``momba/Hopper-v4`` (2 objectives),
``momba/Hopper-v3`` (3 objectives), ``momba/Swimmer-v4``, ``momba/Walker2d-v4``,
``momba/Humanoid-v4``) and the alias ``momba/Hopper3-v4`` of ``momba/Hopper-v3`` (an id
Gymnasium does not read as an old version of ``momba/Hopper-v4``).
:class:`~momba.envs.interface.EnvInterface` is what a run records about its env.
"""

from momba.envs.batched import (
    BatchedEnv,
    GymnasiumBatchedEnv,
    MujocoBatchedEnv,
    make_batched_env,
)
from momba.envs.interface import EnvInterface
from momba.envs.mujoco_env import MOMujocoEnv
from momba.envs.objectives import num_objectives, objective_names
from momba.envs.registration import (
    ENV_ID_ALIASES,
    ENV_ID_TO_TASK,
    MOMBA_ENV_IDS,
    make_env,
    register_envs,
    validate_env_id,
)
from momba.envs.tasks import TASKS, TaskSpec, get_task

register_envs()

__all__ = [
    "ENV_ID_ALIASES",
    "ENV_ID_TO_TASK",
    "MOMBA_ENV_IDS",
    "TASKS",
    "BatchedEnv",
    "EnvInterface",
    "GymnasiumBatchedEnv",
    "MOMujocoEnv",
    "MujocoBatchedEnv",
    "TaskSpec",
    "get_task",
    "make_batched_env",
    "make_env",
    "num_objectives",
    "objective_names",
    "register_envs",
    "validate_env_id",
]
