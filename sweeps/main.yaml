# The main comparison (paper §5, Table "final HV", Fig. "training curves"):
# Momba against the in-repo CAPQL on the seven MuJoCo tasks, 10 seeds, 1M steps, and DPMORL
# (its paper budget, 1e7 steps).
#   momba sweep sweeps/main.yaml               # the paper's scale (a cluster: --address auto)
#   momba sweep sweeps/main.yaml --scale cpu   # a small version that finishes on a 2-core CPU
name: main
description: Momba vs CAPQL and DPMORL on the seven MuJoCo tasks (final HV table, training curves)
envs:
  - momba/Ant-v4
  - momba/HalfCheetah-v4
  - momba/Hopper-v4
  - momba/Hopper-v3        # Hopper with 3 objectives
  - momba/Swimmer-v4
  - momba/Walker2d-v4
  - momba/Humanoid-v4
seeds: 10
steps: 1000000
variants:
  - momba
  - capql
  # DPMORL at the paper's budget: 1e7 steps shared by its 10 PPO policies (momba[baselines]).
  # Its runs round steps up to whole rounds (10 policies x 2048 steps), so at --scale cpu a
  # trial trains 20,480 steps (docs/baselines.md).
  - {algo: dpmorl, steps: 10000000}
set:                       # SPEC §4: 100 preferences x 5 episodes, every 50k steps
  eval_every: 50000
  eval_prefs: 100
  eval_episodes: 5
resources: {num_cpus: 1, num_gpus: 0}
scales:
  cpu:
    envs: [momba/Hopper-v4, momba/Swimmer-v4]
    seeds: 2
    steps: 2000
    set: {eval_every: 1000, eval_prefs: 20, eval_episodes: 2, checkpoint_every: 500}
