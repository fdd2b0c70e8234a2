"""GPI-LS from morl-baselines (``--algo gpi-ls``), evaluated with momba's protocol.

The agent is ``GPILSContinuousAction`` (GPI-PD's continuous-action agent with ``dyna=False``:
a preference-conditioned TD3 with DroQ-style critics) with its constructor defaults
(:data:`DEFAULTS`). Its outer loop (what ``GPIPDContinuousAction.train`` does with
``weight_selection_algo="gpi-ls"``) runs here, one iteration at a time, so that momba can
evaluate every ``eval_every`` steps:

1. GPI-LS picks the next weight ``w`` from the corner weights of the current CCS by GPI
   priority (``LinearSupport.next_weight(algo="gpi-ls")``, which evaluates the GPI policy at
   every corner weight for ``num_eval_episodes_for_front`` discounted episodes);
2. ``train_iteration`` trains for ``timesteps_per_iter`` steps on ``w`` and the support set
   ``M`` = CCS weights + 4 top corner weights + ``w`` (a new weight from ``M`` each episode);
3. every weight of ``M`` is evaluated (discounted, ``num_eval_episodes_for_front`` episodes)
   and added to the linear support.

The environment steps of steps 1 and 3 are not counted as training steps (as in the library and
the paper). When an evaluation point falls inside an iteration, ``train_iteration`` is called in
two pieces; the second piece restarts from an environment reset with the iteration's ``w``.
Unlike the library's ``train``, the last iteration is shortened so that exactly ``steps`` are
trained.
"""

from __future__ import annotations

from typing import Any

from momba.baselines.policies import gpi_policy
from momba.baselines.session import (
    BaselineRun,
    Trained,
    count_params,
    library_info,
    seeded_env,
    tick_on_update,
)

#: ``GPILSContinuousAction.__init__`` defaults of morl-baselines 1.3.0 (``dyna`` is fixed to
#: ``False`` by that class, so the model-based ``dynamics_*`` settings do not apply).
DEFAULTS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "tau": 0.005,
    "buffer_size": 400_000,
    "net_arch": [256, 256],
    "batch_size": 128,
    "num_q_nets": 2,
    "delay_policy_update": 2,
    "learning_starts": 100,
    "gradient_updates": 20,
    "use_gpi": False,
    "policy_noise": 0.2,
    "noise_clip": 0.5,
    "per": True,
    "min_priority": 0.1,
    "alpha": 0.6,
}

#: Settings of the GPI-LS outer loop: ``GPIPDContinuousAction.train`` defaults, plus
#: ``gpi_evaluation`` (momba's evaluation acts with GPI over the weight support instead of
#: ``π(s, ω)``; default ``False``, the library's ``use_gpi`` default for continuous actions).
TRAIN_DEFAULTS: dict[str, Any] = {
    "timesteps_per_iter": 10_000,
    "num_eval_episodes_for_front": 5,
    "gpi_evaluation": False,
}


def train(run: BaselineRun) -> Trained:
    """Train and evaluate GPI-LS; see :func:`momba.baselines.train_baseline`."""
    from morl_baselines.common.evaluation import policy_evaluation_mo
    from morl_baselines.multi_policy.gpi_pd.gpi_pd_continuous_action import (
        GPILSContinuousAction,
    )
    from morl_baselines.multi_policy.linear_support.linear_support import LinearSupport

    config = run.config
    ctor, loop = run.settings(DEFAULTS, TRAIN_DEFAULTS)
    gpi_eval = bool(loop["gpi_evaluation"])
    run.start(
        {
            **library_info(GPILSContinuousAction),
            "hyperparameters": {**ctor, "dyna": False},
            "train": {**loop, "weight_selection_algo": "gpi-ls"},
            "overrides": run.options,
            "evaluation": (
                "general policy: "
                + ("GPI over the weight support" if gpi_eval else "pi(s, w)")
                + " for eval_prefs x eval_episodes, undiscounted"
            ),
        }
    )
    env = run.closing(seeded_env(config.env_id, config.seed, config.env_kwargs))
    # GPI-LS' own evaluations
    eval_env = run.closing(seeded_env(config.env_id, config.seed + 1, config.env_kwargs))
    agent = GPILSContinuousAction(env, **ctor, log=False, seed=config.seed, device="cpu")
    recorder = run.make_recorder(agent.reward_dim, agent.gamma)
    tick_on_update(agent, recorder)
    act = gpi_policy(agent, gpi=gpi_eval)
    support = LinearSupport(num_objectives=agent.reward_dim, epsilon=None)
    rep = int(loop["num_eval_episodes_for_front"])
    points = recorder.evaluator.points()
    if config.eval_at_start:
        recorder.evaluate_general(0, 0, act)
    while agent.global_step < config.steps:
        # 1. next weight by GPI priority (the GPI policy evaluates the corner weights)
        agent.set_weight_support(support.get_weight_support())
        use_gpi, agent.use_gpi = agent.use_gpi, True
        w = support.next_weight(algo="gpi-ls", gpi_agent=agent, env=eval_env, rep_eval=rep)
        agent.use_gpi = use_gpi
        if w is None:  # no corner weight left: GPI-LS has converged
            print(f"GPI-LS ended at step {agent.global_step}: no corner weights left")
            break
        weights = support.get_weight_support() + support.get_corner_weights(top_k=4) + [w]
        # 2. train on w and the support set, split at evaluation points
        end = min(config.steps, agent.global_step + int(loop["timesteps_per_iter"]))
        while agent.global_step < end:
            stop = min([end] + [p for p in points if p > agent.global_step])
            agent.train_iteration(
                total_timesteps=stop - agent.global_step,
                weight=w,
                weight_support=weights,
                change_weight_every_episode=True,
                eval_env=None,
            )
            if agent.global_step in points:
                recorder.evaluate_general(agent.global_step, agent.num_episodes, act)
        if agent.global_step >= config.steps:
            break  # step 3 would only serve a next iteration
        # 3. add the support set's (discounted) values to the linear support
        for weight in weights:
            value = policy_evaluation_mo(agent, eval_env, weight, rep=rep)[3]
            support.add_solution(value, weight)
    actor, critics = count_params(agent.policy), count_params(*agent.q_nets)
    return Trained(
        agent.global_step,
        lambda: recorder.evaluate_general(agent.global_step, agent.num_episodes, act),
        {"actor": actor, "critics": critics, "total": actor + critics},
    )
