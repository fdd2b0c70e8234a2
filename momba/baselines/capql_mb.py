"""CAPQL from morl-baselines (``--algo capql-mb``), evaluated with momba's protocol.

``morl_baselines.multi_policy.capql.capql.CAPQL`` is trained with its constructor defaults
(:data:`DEFAULTS`) on a single environment, in pieces of ``eval_every`` steps
(``CAPQL.train(..., reset_num_timesteps=False)`` continues the step counter, replay buffer and
networks; each piece starts with an environment reset, so one episode is cut short at every
evaluation point). Each evaluation runs the deterministic action ``tanh(mean)`` for
``eval_prefs`` equally spaced preferences x ``eval_episodes`` episodes (undiscounted).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from momba.baselines.policies import capql_policy
from momba.baselines.session import (
    BaselineRun,
    Trained,
    count_params,
    library_info,
    seeded_env,
    tick_on_update,
)

#: ``CAPQL.__init__`` defaults of morl-baselines 1.3.0 (tests check they still match).
DEFAULTS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "tau": 0.005,
    "buffer_size": 1_000_000,
    "net_arch": [256, 256],
    "batch_size": 128,
    "num_q_nets": 2,
    "alpha": 0.2,
    "learning_starts": 1000,
    "gradient_updates": 1,
}

#: CAPQL's training loop has no further settings (its weight sampler is fixed: a new
#: preference every step, within 22.5 degrees of the simplex centre direction, L1-normalised).
TRAIN_DEFAULTS: dict[str, Any] = {}


def train(run: BaselineRun) -> Trained:
    """Train and evaluate CAPQL; see :func:`momba.baselines.train_baseline`."""
    from morl_baselines.multi_policy.capql.capql import CAPQL

    config = run.config
    ctor, _ = run.settings(DEFAULTS, TRAIN_DEFAULTS)
    run.start(
        {
            **library_info(CAPQL),
            "hyperparameters": ctor,
            "overrides": run.options,
            "evaluation": (
                "general policy: tanh(mean) for eval_prefs x eval_episodes, undiscounted"
            ),
        }
    )
    env = run.closing(seeded_env(config.env_id, config.seed, config.env_kwargs))
    agent = CAPQL(env, **ctor, log=False, seed=config.seed, device="cpu")
    recorder = run.make_recorder(agent.reward_dim, agent.gamma)
    tick_on_update(agent, recorder)
    act = capql_policy(agent)
    ref_point = np.zeros(agent.reward_dim)  # used by CAPQL.train only when logging to W&B
    if config.eval_at_start:
        recorder.evaluate_general(0, 0, act)
    for point in recorder.evaluator.points():
        agent.train(
            total_timesteps=point - agent.global_step,
            eval_env=None,
            ref_point=ref_point,
            reset_num_timesteps=False,
        )
        recorder.evaluate_general(agent.global_step, agent.num_episodes, act)
    actor, critics = count_params(agent.policy), count_params(*agent.q_nets)
    return Trained(
        agent.global_step,
        lambda: recorder.evaluate_general(agent.global_step, agent.num_episodes, act),
        {"actor": actor, "critics": critics, "total": actor + critics},
    )
