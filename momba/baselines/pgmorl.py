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

import functools
import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from momba.baselines.policies import population_policy
from momba.baselines.session import (
    BaselineRun,
    Trained,
    library_info,
    population_params,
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
#: library's benchmark script passes its ``--ref-point`` for both). ``original_settings``:
#: start from the task's :data:`ORIGINAL_SETTINGS` instead of the library's defaults (options
#: given beside it still win). ``policy_eval_episodes``: episodes per policy in PGMORL's own
#: population evaluation (``MOAgent.policy_eval``'s default, 5, which ``PGMORL`` does not
#: expose).
TRAIN_DEFAULTS: dict[str, Any] = {
    "origin": None,
    "original_settings": False,
    "policy_eval_episodes": 5,
}

#: The original PGMORL code's per-task settings (mit-gfx/PGMORL, ``scripts/<task>.py``, the
#: ``--pgmorl`` command; ``morl/run.py`` adds ``--use-linear-lr-decay`` for every task), in
#: morl-baselines' names: ``--warm-up-iterations`` → ``warmup_iterations``,
#: ``--rl-update-num`` → ``evolutionary_iterations``, ``--num-tasks`` → ``pop_size``,
#: ``--delta-weight`` → ``delta_weight``, ``--pbuffer-num`` → ``num_performance_buffer``,
#: ``--sparsity`` α → ``sparsity_coef = −α`` (the original maximises ``hv − α·sparsity``,
#: morl-baselines ``hv + sparsity_coef·sparsity``), ``--num-processes`` → ``num_envs``,
#: ``--eval-num`` → ``policy_eval_episodes``, ``--use-linear-lr-decay`` → ``anneal_lr``. The
#: scripts' other arguments (``--num-tasks 6``, ``--num-processes 4``, ``--pbuffer-size 2``,
#: ``--num-weight-candidates 7``, the weight range, ``--gamma 0.995``, 2048 steps, 10 epochs,
#: 32 minibatches) equal morl-baselines' defaults (:data:`DEFAULTS`). Step budgets:
#: :data:`ORIGINAL_STEPS`.
ORIGINAL_SETTINGS: dict[str, dict[str, Any]] = {
    # scripts/halfcheetah-v2.py, scripts/walker2d-v2.py
    "momba/HalfCheetah-v4": {"warmup_iterations": 80, "evolutionary_iterations": 20},
    "momba/Walker2d-v4": {"warmup_iterations": 80, "evolutionary_iterations": 20},
    # scripts/hopper-v2.py, scripts/ant-v2.py
    "momba/Hopper-v4": {"warmup_iterations": 200, "evolutionary_iterations": 40},
    "momba/Ant-v4": {"warmup_iterations": 200, "evolutionary_iterations": 40},
    # scripts/hopper-v3.py (3 objectives)
    "momba/Hopper-v3": {
        "warmup_iterations": 200,
        "evolutionary_iterations": 40,
        "pop_size": 15,
        "delta_weight": 0.25,
        "num_performance_buffer": 20,
        "sparsity_coef": -1e6,
    },
    # scripts/swimmer-v2.py
    "momba/Swimmer-v4": {"warmup_iterations": 40, "evolutionary_iterations": 10},
    # scripts/humanoid-v2.py
    "momba/Humanoid-v4": {
        "warmup_iterations": 200,
        "evolutionary_iterations": 40,
        "num_envs": 8,
        "gamma": 0.99,
        "policy_eval_episodes": 6,
    },
}
for _task in ORIGINAL_SETTINGS.values():
    _task["anneal_lr"] = True  # morl/run.py: --use-linear-lr-decay
    _task.setdefault("policy_eval_episodes", 1)  # --eval-num 1

#: The original scripts' step budgets, in morl-baselines' count (the steps of all policies
#: together): ``--num-env-steps`` per task times ``--num-tasks`` (the original trains each of
#: its tasks for ``--num-env-steps``). Pass it as ``--steps``.
ORIGINAL_STEPS: dict[str, int] = {
    "momba/HalfCheetah-v4": 5_000_000 * 6,
    "momba/Walker2d-v4": 5_000_000 * 6,
    "momba/Hopper-v4": 8_000_000 * 6,
    "momba/Ant-v4": 8_000_000 * 6,
    "momba/Hopper-v3": 8_000_000 * 15,
    "momba/Swimmer-v4": 2_000_000 * 6,
    "momba/Humanoid-v4": 20_000_000 * 6,
}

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


def settings(config: Config, options: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ``PGMORL`` constructor kwargs and momba's train-loop settings for a run.

    Args:
        config: the run (its ``env_id`` picks the :data:`ORIGINAL_SETTINGS` entry).
        options: the user's options; with ``original_settings=True`` they apply on top of the
            task's original settings, which apply on top of :data:`DEFAULTS`.

    Returns:
        ``(constructor kwargs, train settings)``.

    Raises:
        ValueError: one line, for an unknown option, or ``original_settings`` on an env the
            original code has no settings for.
    """
    ctor, loop = split_options(config.algo, options, DEFAULTS, TRAIN_DEFAULTS)
    if loop["original_settings"] is not True and loop["original_settings"] is not False:
        raise ValueError(
            f"pgmorl original_settings={loop['original_settings']!r} is invalid; "
            "allowed: true or false"
        )
    if loop["original_settings"]:
        if config.env_id not in ORIGINAL_SETTINGS:
            raise ValueError(
                f"pgmorl original_settings=True has no settings for {config.env_id!r}; "
                f"allowed: {', '.join(ORIGINAL_SETTINGS)}"
            )
        base = ORIGINAL_SETTINGS[config.env_id]
        ctor, loop = split_options(config.algo, {**base, **options}, DEFAULTS, TRAIN_DEFAULTS)
    episodes = loop["policy_eval_episodes"]
    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise ValueError(
            f"pgmorl policy_eval_episodes={episodes!r} is invalid; allowed: an integer >= 1"
        )
    return ctor, loop


def _set_policy_eval_episodes(agent: Any, episodes: int) -> None:
    """Make PGMORL's own population evaluation run ``episodes`` episodes per policy.

    ``PGMORL.__eval_all_agents`` calls each policy's ``policy_eval`` with its default of 5
    episodes; the policies are replaced by copies at every task selection, so each call
    first binds ``num_episodes`` on the current ones.
    """
    eval_all = agent._PGMORL__eval_all_agents

    def eval_all_agents(*args: Any, **kwargs: Any) -> Any:
        for policy in agent.agents:
            policy.policy_eval = functools.partial(
                type(policy).policy_eval, policy, num_episodes=episodes
            )
        return eval_all(*args, **kwargs)

    agent._PGMORL__eval_all_agents = eval_all_agents


def train(run: BaselineRun) -> Trained:
    """Train and evaluate PGMORL; see :func:`momba.baselines.train_baseline`."""
    from morl_baselines.multi_policy.pgmorl.pgmorl import PGMORL

    config, options = run.config, run.options
    ctor, loop = settings(config, options)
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
    run.start(
        {
            **library_info(PGMORL),
            "hyperparameters": ctor,
            "train": {
                "origin": origin.tolist(),
                "ref_point": origin.tolist(),
                "original_settings": loop["original_settings"],
                "policy_eval_episodes": loop["policy_eval_episodes"],
            },
            "overrides": options,
            "steps_per_iteration_all_policies": iteration_steps,
            "evaluation": (
                "current population: each policy's Gaussian mean on normalised observations, "
                "eval_episodes episodes, undiscounted; EUM over eval_prefs preferences"
            ),
        }
    )
    with warnings.catch_warnings():  # gymnasium calls momba/Hopper-v3 "out of date"
        warnings.filterwarnings("ignore", message=".*is out of date.*")
        agent = PGMORL(env_id=config.env_id, origin=origin, **ctor, log=False, seed=config.seed)
    if loop["policy_eval_episodes"] != TRAIN_DEFAULTS["policy_eval_episodes"]:
        _set_policy_eval_episodes(agent, loop["policy_eval_episodes"])
    run.closing(agent.env)
    wrappers = _normalisers(agent.env)
    eval_env = run.closing(
        _LiveNormalised(seeded_env(config.env_id, config.seed + 1, config.env_kwargs), wrappers)
    )
    recorder = run.make_recorder(agent.reward_dim, agent.gamma)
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

    def train_all_hooked(*args: Any, **kwargs: Any) -> None:
        train_all(*args, **kwargs)
        recorder.tick(agent.global_step)
        if recorder.evaluator.due(agent.global_step, last=recorder.last_step() or 0):
            evaluate()
        if agent.global_step >= config.steps:
            raise _StopTrainingError

    agent._PGMORL__train_all_agents = train_all_hooked
    if config.eval_at_start:
        evaluate()
    try:
        agent.train(total_timesteps=config.steps, eval_env=eval_env, ref_point=origin)
    except _StopTrainingError:
        pass
    params = population_params(*(member.networks for member in agent.agents))
    return Trained(agent.global_step, evaluate, params)
