# How the entropy bonus meets the categorical support early in training (docs/agent.md,
# "Critic diagnostics and momba-fast"): the paper's agent against changes of the temperature
# alpha only, one seed, 3k steps (2.5k updates after the 500 random steps). metrics.csv
# carries target_mass_vmin/vmax, soft_term and reward_term at every evaluation.
#   momba sweep sweeps/entropy_probe.yaml     # ~4-6 min per variant on a quiet 2-core CPU
#   momba report runs/entropy_probe           # HV curves and the critic-diagnostics figure
name: entropy_probe
description: the paper's alpha against smaller, faster-learning and SimbaV2 temperatures (3k steps)
envs: [momba/Walker2d-v4]
seeds: 1
steps: 3000
variants:
  - preset: momba
    label: alpha0.01-lr1e-3
    set: {agent.alpha_init: 0.01, agent.alpha_lr: 0.001}
  - {preset: momba, label: alpha0.01, set: {agent.alpha_init: 0.01}}
  - preset: momba
    label: simbav2-alpha
    set: {agent.alpha_init: 0.01, agent.target_entropy_per_action: -0.5}
  - {preset: momba, label: alpha-lr1e-3, set: {agent.alpha_lr: 0.001}}
  - momba
set: {eval_every: 1000, eval_prefs: 20, eval_episodes: 2, checkpoint_every: 1000}
resources: {num_cpus: 2, num_gpus: 0}      # one trial at a time on a 2-core machine
scales:
  cpu: {}                                  # already CPU-sized
