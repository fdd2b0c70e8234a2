"""PGMORL from morl-baselines (``--algo pgmorl``), evaluated with momba's protocol.

``morl_baselines.multi_policy.pgmorl.pgmorl.PGMORL`` runs with its constructor defaults
(:data:`DEFAULTS`) and its own ``train``. PGMORL builds its vectorised training envs from the
env id (``mo_gymnasium.make``, which finds momba's ids because ``import momba`` registers them;
the envs are stepped in this process). One *iteration* trains each of the ``pop_size`` policies
for ``steps_per_iteration x num_envs`` steps (49,152 environment steps with the defaults);
``warmup_iterations`` come first, then generations of ``evolutionary_iterations`` iterations,
each preceded by the prediction-guided choice of (policy, weight) pairs.

momba hooks into the end of every iteration: it evaluates the *current population* (the
``pop_size`` policies being trained, each with its weight vector: the paper's "current
(policy, utility function) pairs") at the first iteration end at or after each multiple of
``eval_every``, and stops PGMORL at the first iteration end at or after ``steps`` (so a run
trains ``steps`` rounded up to whole iterations, and stops earlier than the library's own
schedule when ``steps`` is smaller). Each policy acts with its Gaussian mean on observations
normalised with the training envs' running statistics (pooled over the ``num_envs`` envs,
frozen during the evaluation, clipped to ±10 as in training) for ``eval_episodes`` episodes.
PGMORL's own population and predictor updates evaluate on an env that applies the same live
normalisation (morl-baselines' benchmark script passes a raw env there, which feeds
unnormalised observations to policies trained on normalised ones).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from momba.baselines.evaluation import Recorder
from momba.baselines.policies import population_policy
from momba.baselines.session import (
    count_params,
    create_folder,
    library_info,
    offline_session,
    prepare_config,
    seeded_env,
    split_options,
)
from momba.config import Config

#: ``PGMORL.__init__`` defaults of morl-baselines 1.3.0 (its required ``origin`` is in
#: :data:`TRAIN_DEFAULTS`).
DEFAULTS: dict[str, Any] = {
    "num_envs": 4,
    "pop_size": 6,
    "warmup_iterations": 80,
    "steps_per_iteration": 2048,
    "evolutionary_iterations": 20,
    "num_weight_candidates": 7,
    "num_performance_buffer": 100,
    "performance_buffer_size": 2,
    "min_weight": 0.0,
    "max_weight": 1.0,
    "delta_weight": 0.2,
    "sparsity_coef": -1.0,
    "gamma": 0.995,
    "net_arch": [64, 64],
    "num_minibatches": 32,
    "update_epochs": 10,
    "learning_rate": 3e-4,
    "anneal_lr": False,
    "clip_coef": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "clip_vloss": True,
    "max_grad_norm": 0.5,
    "norm_adv": True,
    "target_kl": None,
    "gae": True,
    "gae_lambda": 0.95,
}

#: ``origin``: PGMORL's performance-buffer origin and the reference point of its
#: hypervolume-based task selection (``None``: ``0_d``, SPEC §4's HV reference point; the
#: library's benchmark script passes its ``--ref-point`` for both).
TRAIN_DEFAULTS: dict[str, Any] = {"origin": None}

#: Observation clip of PGMORL's training envs (``make_env`` of ``mo_ppo``).
OBS_CLIP = 10.0


class _StopTrainingError(Exception):
    """Raised from the iteration hook once ``steps`` are trained."""


def _normalisers(vector_env: Any) -> list[Any]:
    """The ``NormalizeObservation`` wrapper of every sub-env of PGMORL's vector env."""
    found = []
    for env in vector_env.envs:
        while not isinstance(env, gym.wrappers.NormalizeObservation):
            if not hasattr(env, "env"):
                raise RuntimeError("PGMORL's training env has no NormalizeObservation wrapper")
            env = env.env
        found.append(env)
    return found


def pooled_stats(wrappers: list[Any]) -> tuple[np.ndarray, np.ndarray, float]:
    """Mean, variance and epsilon of the observations seen by all ``wrappers`` together.

    Args:
        wrappers: Gymnasium ``NormalizeObservation`` wrappers (each with ``obs_rms``).

    Returns:
        ``(mean (obs_dim,), var (obs_dim,), epsilon)``, the count-weighted pooled moments.
    """
    counts = np.array([w.obs_rms.count for w in wrappers], dtype=np.float64)
    means = np.stack([w.obs_rms.mean for w in wrappers]).astype(np.float64)
    vars_ = np.stack([w.obs_rms.var for w in wrappers]).astype(np.float64)
    p = counts[:, None] / counts.sum()
    mean = (p * means).sum(axis=0)
    var = (p * (vars_ + (means - mean) ** 2)).sum(axis=0)
    return mean, var, float(wrappers[0].epsilon)


def normalise(obs: np.ndarray, stats: tuple[np.ndarray, np.ndarray, float]) -> np.ndarray:
    """``clip((obs - mean) / sqrt(var + eps), ±10)`` as float32, as PGMORL's wrappers do."""
    mean, var, eps = stats
    return np.clip((obs - mean) / np.sqrt(var + eps), -OBS_CLIP, OBS_CLIP).astype(np.float32)


class _LiveNormalised(gym.ObservationWrapper):
    """An env whose observations are normalised with the training envs' current statistics."""

    def __init__(self, env: gym.Env, wrappers: list[Any]):
        super().__init__(env)
        self._wrappers = wrappers
        shape = env.observation_space.shape
        self.observation_space = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, shape, np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:  # noqa: D102
        return normalise(np.asarray(observation), pooled_stats(self._wrappers))


def _episodes(vector_env: Any) -> int | None:
    counts = [getattr(env, "episode_count", None) for env in vector_env.envs]
    return None if any(c is None for c in counts) else int(sum(counts))


def train(config: Config, out: str | Path | None, *, progress: bool, options: dict[str, Any]):
    """Train and evaluate PGMORL; see :func:`momba.baselines.train_baseline`."""
    from morl_baselines.multi_policy.pgmorl.pgmorl import PGMORL

    from momba.training.result import TrainResult

    config = prepare_config(config)
    ctor, loop = split_options(config.algo, options, DEFAULTS, TRAIN_DEFAULTS)
    probe = seeded_env(config.env_id, config.seed, config.env_kwargs)
    d = int(probe.unwrapped.reward_space.shape[0])
    probe.close()
    if d not in (2, 3):
        raise ValueError(
            f"pgmorl cannot train on {config.env_id} ({d} objectives); allowed: 2 or 3 objectives"
        )
    origin = np.zeros(d) if loop["origin"] is None else np.asarray(loop["origin"], np.float64)
    if origin.shape != (d,):
        raise ValueError(
            f"pgmorl option origin={loop['origin']!r} is invalid; allowed: {d} numbers"
        )
    iteration_steps = ctor["steps_per_iteration"] * ctor["num_envs"] * ctor["pop_size"]
    record = {
        **library_info(PGMORL),
        "hyperparameters": ctor,
        "train": {"origin": origin.tolist(), "ref_point": origin.tolist()},
        "overrides": options,
        "steps_per_iteration_all_policies": iteration_steps,
        "evaluation": (
            "current population: each policy's Gaussian mean on normalised observations, "
            "eval_episodes episodes, undiscounted; EUM over eval_prefs preferences"
        ),
    }
    folder = create_folder(config, out, record)
    with offline_session(folder, config.seed):
        with warnings.catch_warnings():  # gymnasium calls momba/Hopper-v3 "out of date"
            warnings.filterwarnings("ignore", message=".*is out of date.*")
            agent = PGMORL(env_id=config.env_id, origin=origin, **ctor, log=False, seed=config.seed)
        wrappers = _normalisers(agent.env)
        eval_env = _LiveNormalised(
            seeded_env(config.env_id, config.seed + 1, config.env_kwargs), wrappers
        )
        recorder = Recorder(config, folder, agent.reward_dim, agent.gamma, progress)
        k = config.eval_episodes

        def evaluate() -> None:
            policies = list(agent.agents)
            stats = pooled_stats(wrappers)
            act = population_policy(
                [p.networks for p in policies], k, lambda obs: normalise(obs, stats)
            )
            weights = np.stack([p.weights.detach().cpu().numpy() for p in policies])
            recorder.evaluate_population(agent.global_step, _episodes(agent.env), act, weights)

        train_all = agent._PGMORL__train_all_agents  # the library's per-iteration step
        next_eval = [config.eval_every]

        def train_all_hooked(*args: Any, **kwargs: Any) -> None:
            train_all(*args, **kwargs)
            recorder.tick(agent.global_step)
            if agent.global_step >= next_eval[0] or agent.global_step >= config.steps:
                evaluate()
                next_eval[0] = (agent.global_step // config.eval_every + 1) * config.eval_every
            if agent.global_step >= config.steps:
                raise _StopTrainingError

        agent._PGMORL__train_all_agents = train_all_hooked
        try:
            if config.eval_at_start:
                evaluate()
            try:
                agent.train(total_timesteps=config.steps, eval_env=eval_env, ref_point=origin)
            except _StopTrainingError:
                pass
            if recorder.last_step() != agent.global_step:
                evaluate()
        finally:
            recorder.close()
            agent.env.close()
            eval_env.close()
    per_policy = count_params(agent.agents[0].networks)
    return TrainResult(
        config,
        recorder.rows,
        recorder.front,
        {
            "per_policy": per_policy,
            "policies": len(agent.agents),
            "total": per_policy * len(agent.agents),
        },
        folder.path if folder else None,
    )
