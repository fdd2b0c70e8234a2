"""Single multi-objective MuJoCo environment for the paper's tasks (Gymnasium API).

The reward returned by :meth:`MOMujocoEnv.step` is the float32 reward *vector* of shape ``(d,)``
and the env declares ``reward_space`` (MO-Gymnasium convention).  All formulas come from
:mod:`momba.envs.tasks`, shared with the batched environment.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from momba.envs.tasks import Fields, TaskSpec, gather_fields, get_task


class MOMujocoEnv(gym.Env[np.ndarray, np.ndarray]):
    """One of the paper's tasks as a Gymnasium environment with a vector reward.

    Observations are float64 of shape ``(obs_dim,)``; actions are float32 of shape
    ``(act_dim,)`` in control units and are clipped to the task's bounds before simulation (the
    energy objectives use the clipped action); the reward is float32 of shape ``(reward_dim,)``.
    Time-limit truncation is added by ``gymnasium.make`` (``TimeLimit``), so :meth:`step` always
    returns ``truncated=False``.

    Observations read ``MjData`` as ``mj_step`` leaves it (Gymnasium's convention).  A task that
    observes ``cfrc_ext`` (Humanoid) runs ``mj_rnePostConstraint`` after every step *and* after
    the reset's ``mj_forward``, so the first observation's contact forces are filled in too
    (Gymnasium leaves them zero at reset).

    Args:
        task: Task name, one of :data:`momba.envs.tasks.TASKS`.
        render_mode: ``None`` or ``"rgb_array"`` (offscreen ``mujoco.Renderer`` through the
            model's ``track`` camera; headless machines need ``MUJOCO_GL=egl``).
        width: Rendered image width in pixels.
        height: Rendered image height in pixels.

    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        task: str,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        self.task: TaskSpec = get_task(task)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.model: mujoco.MjModel = self.task.build_model()
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        self.frame_skip: int = self.task.frame_skip
        self.dt: float = self.task.dt(self.model)
        self.init_qpos: np.ndarray = np.array(self.model.qpos0, dtype=np.float64)
        self.init_qvel: np.ndarray = np.zeros(self.model.nv, dtype=np.float64)
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}

        low, high = self.task.action_bounds(self.model)
        self.action_low: np.ndarray = low
        self.action_high: np.ndarray = high
        self.action_space = spaces.Box(
            low=low.astype(np.float32), high=high.astype(np.float32), dtype=np.float32
        )
        self.observation_space = spaces.Box(
            low=-np.inf, high=np.inf, shape=(self.task.obs_dim,), dtype=np.float64
        )
        self.reward_space = spaces.Box(
            low=-np.inf, high=np.inf, shape=(self.task.reward_dim,), dtype=np.float32
        )
        self.reward_dim: int = self.task.reward_dim
        self._width, self._height = width, height
        self._renderer: mujoco.Renderer | None = None
        self._fields: Fields | None = None

    # ------------------------------------------------------------------------------------------
    def _gather(self) -> Fields:
        return gather_fields(self.model, [self.data], self.task)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: ``mj_resetData``, SPEC's reset noise drawn from ``self.np_random``.

        Args:
            seed: Seed for ``self.np_random`` (standard Gymnasium seeding).
            options: Unused.

        Returns:
            ``(observation, info)``; observation float64 of shape ``(obs_dim,)``.

        """
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        qpos, qvel = self.task.reset_noise(self.np_random, self.init_qpos, self.init_qvel)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)
        if self.task.needs_rne_post_constraint:
            mujoco.mj_rnePostConstraint(self.model, self.data)
        self._fields = self._gather()
        return self.task.observation(self._fields)[0], {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, bool, dict[str, Any]]:
        """Advance ``frame_skip`` MuJoCo substeps with the clipped action.

        Args:
            action: Shape ``(act_dim,)``, control units; clipped to the task bounds.

        Returns:
            ``(observation (obs_dim,) float64, reward (d,) float32, terminated, truncated=False,
            info)``; ``info`` holds each objective as a float under ``"reward_<name>"``.

        """
        if self._fields is None:
            raise RuntimeError("call reset() before step()")
        clipped = np.clip(
            np.asarray(action, dtype=np.float64).reshape(self.task.act_dim),
            self.action_low,
            self.action_high,
        )
        before = self._fields
        self.data.ctrl[:] = clipped
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        if self.task.needs_rne_post_constraint:
            mujoco.mj_rnePostConstraint(self.model, self.data)
        after = self._gather()
        self._fields = after
        obs = self.task.observation(after)[0]
        reward = self.task.reward(before, after, clipped[None, :], self.dt)[0]
        terminated = bool(self.task.terminated(after)[0])
        info = {
            f"reward_{name}": float(value)
            for name, value in zip(self.task.objective_names, reward, strict=True)
        }
        return obs, reward, terminated, False, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """Render an RGB image, uint8 of shape ``(height, width, 3)`` (mode ``"rgb_array"``)."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            # MuJoCo's offscreen buffer is the model's visual/global offwidth x offheight
            # (640x480 unless the XML says more); a larger frame needs a larger buffer.
            vis = self.model.vis.global_
            vis.offwidth, vis.offheight = (
                max(vis.offwidth, self._width),
                max(vis.offheight, self._height),
            )
            self._renderer = mujoco.Renderer(self.model, height=self._height, width=self._width)
        camera = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, "track")
        self._renderer.update_scene(self.data, camera=camera)  # -1 (free camera) if absent
        return self._renderer.render()

    def close(self) -> None:
        """Release the renderer, if one was created (safe to call twice)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
